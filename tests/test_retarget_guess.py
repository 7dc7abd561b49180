"""Role maps: profile detection, the guesser on real hierarchies (named, renamed to other
conventions, and with meaningless names), user map files, and clear errors for rigs that are
not humanoid enough to place."""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from umsd_live.model.motion.bvh import BvhMotion, BvhSkeleton, format_bvh, parse_bvh, read_bvh
from umsd_live.model.retarget import MappingError, get_profile, guess_roles, load_map_file, resolve_map, retarget_bvh
from umsd_live.model.retarget.guess import detect_profile, split_name

FILES = {"cmu31": "other-skeletons/cmu31_rest.bvh", "mt19": "other-skeletons/mt19_walk_angry.bvh",
         "canonical": "bandai/dataset-1/dataset-1_walk_normal_001.bvh"}


def _named(skel: BvhSkeleton, roles: dict[str, int]) -> dict[str, str]:
    return {r: skel.names[j] for r, j in roles.items()}


def _renamed(skel: BvhSkeleton, mapping) -> BvhSkeleton:
    s = copy.deepcopy(skel)
    s.names = [mapping(i, n) for i, n in enumerate(s.names)]
    return s


@pytest.mark.parametrize("profile", list(FILES))
def test_profiles_detected_and_guesser_agrees_with_them(data_dir, profile):
    skel = read_bvh(data_dir / FILES[profile]).skeleton
    assert detect_profile(skel).name == profile
    assert _named(skel, guess_roles(skel)) == get_profile(profile).roles


@pytest.mark.parametrize("profile", list(FILES))
def test_guesser_places_meaningless_names_by_hierarchy(data_dir, profile):
    """Joints named b00, b01, ...: the mirror-image limbs, chain order and +X = left still place
    every role the profile maps (CMU's Neck may land on Neck1, its zero-length twin)."""
    skel = read_bvh(data_dir / FILES[profile]).skeleton
    anon = _renamed(skel, lambda i, n: f"b{i:02d}")
    assert detect_profile(anon) is None
    got = _named(skel, guess_roles(anon))
    want = dict(get_profile(profile).roles)
    if profile == "cmu31":
        assert got.pop("Neck") in ("Neck", "Neck1")
        want.pop("Neck")
    assert got == want


# other naming conventions on the same real hierarchies
RIGIFY = {"Hips": "pelvis", "Ab": "spine", "Chest": "chest", "Neck": "neck", "Head": "head",
          "LeftCollar": "clavicle.L", "LeftShoulder": "upper_arm.L", "LeftElbow": "forearm.L",
          "LeftWrist": "hand.L", "LeftHip": "thigh.L", "LeftKnee": "shin.L", "LeftAnkle": "foot.L"}
BIP = {"Hips": "Bip01 Pelvis", "LHipJoint": "Bip01 L HipHelper", "LeftUpLeg": "Bip01 L Thigh",
       "LeftLeg": "Bip01 L Calf", "LeftFoot": "Bip01 L Foot", "LeftToeBase": "Bip01 L Toe0",
       "LowerBack": "Bip01 Spine", "Spine": "Bip01 Spine1", "Spine1": "Bip01 Spine2",
       "Neck": "Bip01 Neck", "Neck1": "Bip01 Neck1", "Head": "Bip01 Head",
       "LeftShoulder": "Bip01 L Clavicle", "LeftArm": "Bip01 L UpperArm",
       "LeftForeArm": "Bip01 L Forearm", "LeftHand": "Bip01 L Hand", "LeftFingerBase": "Bip01 L Finger0",
       "LeftHandIndex1": "Bip01 L Finger01", "LThumb": "Bip01 L Finger1"}


def _mirror(table: dict[str, str], left="L", right="R") -> dict[str, str]:
    out = dict(table)
    for k, v in table.items():
        if k.startswith(("Left", "L")) and k not in ("LowerBack",):
            rk = "Right" + k[4:] if k.startswith("Left") else "R" + k[1:]
            out[rk] = v.replace(f".{left}", f".{right}").replace(f" {left} ", f" {right} ")
    return out


@pytest.mark.parametrize("profile,table", [("mt19", _mirror(RIGIFY)), ("cmu31", _mirror(BIP))])
def test_guesser_reads_other_naming_conventions(data_dir, profile, table):
    skel = read_bvh(data_dir / FILES[profile]).skeleton
    assert set(table) == set(skel.names)
    ren = _renamed(skel, lambda i, n: table[n])
    got = guess_roles(ren)
    want = {r: table[n] for r, n in get_profile(profile).roles.items()}
    if profile == "cmu31":  # 3ds Max's Spine/Spine1/Spine2: the arms branch off Spine2
        want.update(Spine="Bip01 Spine1", Chest="Bip01 Spine2")
    assert _named(ren, got) == want


def test_split_name_conventions():
    assert split_name("mixamorig:LeftUpLeg") == ("L", "upleg")
    assert split_name("LHipJoint") == ("L", "hip")  # "joint" is noise
    assert split_name("J_Bip_R_UpperArm") == ("R", "upperarm")
    assert split_name("thigh.L") == ("L", "thigh")
    assert split_name("Bip01 Pelvis") == (None, "pelvis")


def _anon_cmu(data_dir) -> BvhMotion:
    m = read_bvh(data_dir / FILES["cmu31"])
    return parse_bvh(format_bvh(BvhMotion(_renamed(m.skeleton, lambda i, n: f"b{i:02d}"), m.rotations,
                                          m.positions, m.frame_time)), "anon.bvh")


def test_map_file_overrides_the_guess_toml_and_json(data_dir, tmp_path):
    m = _anon_cmu(data_dir)
    guessed = resolve_map(m.skeleton).roles
    # a TOML map (canonical role names) moves Neck and drops the toes
    (tmp_path / "fix.toml").write_text('[map]\nNeck = "b14"\nToes_L = ""\nToes_R = ""\n')
    rm = resolve_map(m.skeleton, map_file=tmp_path / "fix.toml")
    assert rm.roles["Neck"] == "b14" and "Toes_L" not in rm.roles and "map file fix.toml" in rm.source
    assert {k: v for k, v in rm.roles.items() if k not in ("Neck", "Toes_L", "Toes_R")} == \
        {k: v for k, v in guessed.items() if k not in ("Neck", "Toes_L", "Toes_R")}
    # JSON with Unity HumanBodyBones keys, flat
    (tmp_path / "fix.json").write_text(json.dumps({"Neck": "b14", "LeftToes": None}))
    rm = resolve_map(m.skeleton, map_file=tmp_path / "fix.json")
    assert rm.roles["Neck"] == "b14" and "Toes_L" not in rm.roles and rm.roles["Toes_R"] == guessed["Toes_R"]
    # the map is used by the retargeting (CMU's Neck1 is then folded into the neck)
    res = retarget_bvh(m, "canonical", map_file=tmp_path / "fix.toml")
    assert res.plan.src.names[res.plan.src_joint[3]] == "b14"
    # a guessed map written with --print-map reads back as the same map
    (tmp_path / "printed.toml").write_text(rm.as_toml())
    assert load_map_file(tmp_path / "printed.toml") == rm.roles


def test_bad_map_files_name_the_problem(data_dir, tmp_path):
    m = _anon_cmu(data_dir)
    cases = {
        "role.toml": ('Elbow_L = "b19"\n', r"role.toml: unknown role 'Elbow_L'"),
        "joint.toml": ('Neck = "neck"\n', r"joint.toml: Neck = 'neck' is not a joint of anon.bvh"),
        "syntax.toml": ('Neck = b14\n', r"syntax.toml: not valid TOML"),
        "syntax.json": ('{"Neck": }', r"syntax.json: not valid JSON"),
        "tree.toml": ('Hand_L = "b06"\n', r"Hand_L=b06 is not below LowerArm_L=b19"),
    }
    for name, (text, msg) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(MappingError, match=msg):
            resolve_map(m.skeleton, map_file=tmp_path / name, where="anon.bvh")
    with pytest.raises(MappingError, match="cannot read map file"):
        load_map_file(tmp_path / "missing.toml")


SNAKE = "HIERARCHY\nROOT seg0\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n" + \
    "".join(f"{'  ' * i}JOINT seg{i}\n{'  ' * i}{{\n{'  ' * i}  OFFSET 0 0 10\n{'  ' * i}  CHANNELS 3 Zrotation Xrotation Yrotation\n"
            for i in range(1, 8)) + "  End Site\n  {\n    OFFSET 0 0 5\n  }\n" + "}\n" * 8 + \
    "MOTION\nFrames: 1\nFrame Time: 0.033333\n" + " ".join(["0"] * 27) + "\n"


def test_unknown_skeleton_lists_the_joints_it_could_not_place(data_dir):
    snake = parse_bvh(SNAKE, "snake.bvh")
    with pytest.raises(MappingError) as e:
        resolve_map(snake.skeleton, where="snake.bvh")
    assert set(e.value.unplaced) >= {"Hips", "Head", "UpperLeg_L", "Hand_R"}
    assert "snake.bvh: no plausible humanoid map" in str(e.value)
    assert "could not place: Hips, Head, UpperArm_L" in str(e.value) and "seg3" in str(e.value)
    # an upper body only (the CMU rig with its legs cut off): exactly the leg roles are missing
    m = read_bvh(data_dir / FILES["cmu31"])
    s = m.skeleton
    keep = [j for j, n in enumerate(s.names) if not any(k in n for k in ("Leg", "Foot", "Toe", "HipJoint"))]
    remap = {j: k for k, j in enumerate(keep)}
    upper = BvhSkeleton([s.names[j] for j in keep], [remap.get(s.parents[j], -1) for j in keep],
                        s.offsets[keep], [s.channels[j] for j in keep],
                        {remap[j]: v for j, v in s.end_sites.items() if j in remap})
    cut = parse_bvh(format_bvh(BvhMotion(upper, m.rotations[:, keep], m.positions[:, keep], m.frame_time)), "upper.bvh")
    with pytest.raises(MappingError) as e:
        resolve_map(cut.skeleton, where="upper.bvh")
    assert e.value.unplaced == ["UpperLeg_L", "LowerLeg_L", "Foot_L", "UpperLeg_R", "LowerLeg_R", "Foot_R"]
    # --from a profile the file is not
    with pytest.raises(MappingError, match="not a mt19 skeleton; missing joints Ab"):
        resolve_map(m.skeleton, source_profile="mt19", where="cmu")
    assert np.isfinite(m.rotations).all()
