"""Retargeting on real files: canonical -> CMU -> canonical keeps world bone directions, every
target bone points where the source's does, feet stay on the ground, joints the target lacks
fold into their parents, joints it has in addition keep the rest pose, and a 19-joint capture
comes out as a canonical clip the feature code takes."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from umsd_live.model.motion.bvh import read_bvh, write_bvh
from umsd_live.model.motion.features import decode, encode, style_positions
from umsd_live.model.motion.fk import bvh_positions
from umsd_live.model.motion.quat import euler_to_quat
from umsd_live.model.motion.skeleton import JOINTS, canonical_from_bvh
from umsd_live.model.retarget import make_plan, profile_rig, retarget_bvh, retarget_to_canonical
from umsd_live.model.retarget.api import source_rig

WALK = "dataset-1/dataset-1_walk_normal_001.bvh"
# the limbs compared (bone = joint -> next joint); CMU's Chest -> Neck has zero length
LIMBS = [("UpperArm_L", "LowerArm_L"), ("LowerArm_L", "Hand_L"), ("UpperArm_R", "LowerArm_R"),
         ("LowerArm_R", "Hand_R"), ("Shoulder_L", "UpperArm_L"), ("Shoulder_R", "UpperArm_R"),
         ("UpperLeg_L", "LowerLeg_L"), ("LowerLeg_L", "Foot_L"), ("Foot_L", "Toes_L"),
         ("UpperLeg_R", "LowerLeg_R"), ("LowerLeg_R", "Foot_R"), ("Foot_R", "Toes_R"),
         ("Hips", "Spine"), ("Spine", "Chest"), ("Neck", "Head")]


def _dirs(pos: np.ndarray, roles: dict[str, int], limbs) -> np.ndarray:
    v = np.stack([pos[:, roles[b]] - pos[:, roles[a]] for a, b in limbs], 1)  # (T, L, 3)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _max_angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((a * b).sum(-1), -1, 1))).max())


@pytest.fixture(scope="module")
def walk(data_dir):
    return read_bvh(data_dir / "bandai" / WALK)


def test_general_path_reproduces_canonical_from_bvh(walk):
    """Reference twin: a Bandai file through the whole retargeting machinery equals the plain
    joint pick of model.motion.skeleton."""
    ref = canonical_from_bvh(walk)
    mo = retarget_to_canonical(walk)
    assert np.abs(np.abs((mo.rot * ref.rot).sum(-1)) - 1).max() < 1e-9
    np.testing.assert_allclose(mo.root_pos, ref.root_pos, atol=1e-6)


def test_canonical_to_cmu_to_canonical_keeps_world_directions(walk, tmp_path):
    src = bvh_positions(walk).numpy()
    sroles = {n: walk.skeleton.index(n) for n in JOINTS}
    res = retarget_bvh(walk, "cmu31")
    write_bvh(tmp_path / "walk_cmu.bvh", res.motion)
    cmu = read_bvh(tmp_path / "walk_cmu.bvh")
    assert cmu.skeleton.num_joints == 31 and cmu.num_frames == walk.num_frames
    # on the CMU rig itself: every mapped limb points where the Bandai one does
    tr = res.plan.tgt.roles
    on_cmu = _max_angle(_dirs(src, sroles, LIMBS), _dirs(bvh_positions(cmu).numpy(), tr, LIMBS))
    # and back: the canonical clip from the CMU file has the source's world directions
    back = retarget_to_canonical(cmu)
    assert back.rot.shape == (walk.num_frames, 21, 4)
    croles = {n: i for i, n in enumerate(JOINTS)}
    round_trip = _max_angle(_dirs(src, sroles, LIMBS), _dirs(back.positions(), croles, LIMBS))
    print(f"\nmax limb direction error: on cmu31 {on_cmu:.2e} deg, round trip {round_trip:.2e} deg")
    assert on_cmu < 2.0 and round_trip < 2.0
    assert on_cmu < 1e-3 and round_trip < 1e-3  # it is exact up to the 10-digit BVH text
    np.testing.assert_allclose(back.root_pos, canonical_from_bvh(walk).root_pos, atol=1e-3)


@pytest.mark.parametrize("to", ["cmu31", "mt19", "vrm"])
def test_feet_stay_on_the_ground(walk, to):
    """Lowest toe (or ankle, for rigs without toes) height within 2 cm of the source's, in the
    source's units (CMU units are about 5 cm)."""
    src = bvh_positions(walk).numpy()
    res = retarget_bvh(walk, to)
    tgt = bvh_positions(res.motion).numpy()
    feet = [r for r in ("Toes_L", "Toes_R") if r in res.plan.tgt.roles] or ["Foot_L", "Foot_R"]
    s_low = src[:, [walk.skeleton.index(r) for r in feet], 1].min()
    t_low = tgt[:, [res.plan.tgt.roles[r] for r in feet], 1].min() / res.plan.scale
    print(f"\n{to}: lowest {feet[0][:-2]} {s_low:.3f} cm source, {t_low:.3f} cm target (scale {res.plan.scale:.4f})")
    assert abs(t_low - s_low) < 2.0
    assert abs(t_low - s_low) < 1e-3  # the per-frame ground term makes it exact
    # the root still travels like the source's, scaled by leg length
    travel_s = np.linalg.norm(src[-1, 1, [0, 2]] - src[0, 1, [0, 2]])
    travel_t = np.linalg.norm(tgt[-1, 0, [0, 2]] - tgt[0, 0, [0, 2]]) / res.plan.scale
    assert abs(travel_t - travel_s) < 1e-6 * max(travel_s, 1.0) + 1e-6


def test_same_proportions_need_no_ground_term(walk):
    src, tgt = source_rig(walk)[0], profile_rig("vrm")
    plan = make_plan(src, tgt)
    with_g = plan.apply(walk.rotations, walk.positions)[1]
    without = plan.apply(walk.rotations, walk.positions, ground=False)[1]
    assert np.abs(with_g - without).max() < 1e-4  # cm
    # on CMU it matters: plain leg-length scaling puts the lowest foot up to ~2 cm (source units) off
    plan = make_plan(src, profile_rig("cmu31"))
    dy = (plan.apply(walk.rotations, walk.positions)[1] - plan.apply(walk.rotations, walk.positions,
                                                                     ground=False)[1])[:, 1] / plan.scale
    assert 1.0 < np.abs(dy).max() < 5.0


def test_target_extra_joints_keep_rest_and_source_extra_joints_fold(walk):
    res = retarget_bvh(walk, "cmu31")
    m = res.motion
    names = m.skeleton.names
    # CMU joints the canonical rig lacks: identity local rotation (the CMU rest is its T-pose)
    for n in ("LHipJoint", "RHipJoint", "LowerBack", "Neck1", "LeftFingerBase", "RThumb"):
        assert np.abs(np.abs(m.rotations[:, names.index(n), 0]) - 1).max() < 1e-9, n
    # bend two of them (a mocap rig whose lower back and upper neck move on their own)
    rot = m.rotations.copy()
    T = m.num_frames
    wobble = np.linspace(-25, 25, T)
    for n in ("LowerBack", "Neck1"):
        eul = torch.from_numpy(np.stack([wobble, 0.5 * wobble, np.zeros(T)], -1))
        rot[:, names.index(n)] = euler_to_quat(eul, "ZXY").numpy()
    m.rotations = rot
    pos = bvh_positions(m).numpy()
    back = retarget_to_canonical(m)
    cp = back.positions()
    croles = {n: i for i, n in enumerate(JOINTS)}
    # the folded rotation shows on the parent: canonical Hips->Spine and Neck->Head follow the
    # CMU bones through LowerBack and Neck1
    r = res.plan.tgt.roles
    for a, b in (("Hips", "Spine"), ("Neck", "Head")):
        want = _dirs(pos, r, [(a, b)])
        assert _max_angle(want, _dirs(cp, croles, [(a, b)])) < 1e-4, (a, b)
    # without the per-frame swing the bend would be lost
    plan = make_plan(source_rig(m)[0], profile_rig("canonical"))
    rot_nofix, root_nofix = plan.apply(m.rotations, m.positions, fix_directions=False)
    from umsd_live.model.motion.skeleton import Motion

    cp2 = Motion(rot_nofix, root_nofix, 30.0).positions()
    assert _max_angle(_dirs(pos, r, [("Neck", "Head")]), _dirs(cp2, croles, [("Neck", "Head")])) > 5.0


@pytest.mark.parametrize("f", ["mt19_walk_angry.bvh", "mt19_run_fast.bvh"])
def test_mt19_capture_to_canonical_feeds_the_features(other_skeletons, f):
    m = read_bvh(other_skeletons / f)
    mo = retarget_to_canonical(m)
    T = m.num_frames
    assert mo.rot.shape == (T, 21, 4) and mo.root_pos.shape == (T, 3) and mo.fps == pytest.approx(100.0)
    src = bvh_positions(m).numpy()
    sroles = {r: m.skeleton.index(n) for r, n in {
        "Hips": "Hips", "Spine": "Ab", "Chest": "Chest", "Neck": "Neck", "Head": "Head",
        "Shoulder_L": "LeftCollar", "UpperArm_L": "LeftShoulder", "LowerArm_L": "LeftElbow",
        "Hand_L": "LeftWrist", "Shoulder_R": "RightCollar", "UpperArm_R": "RightShoulder",
        "LowerArm_R": "RightElbow", "Hand_R": "RightWrist", "UpperLeg_L": "LeftHip",
        "LowerLeg_L": "LeftKnee", "Foot_L": "LeftAnkle", "UpperLeg_R": "RightHip",
        "LowerLeg_R": "RightKnee", "Foot_R": "RightAnkle"}.items()}
    limbs = [l for l in LIMBS if "Toes_L" not in l and "Toes_R" not in l]
    croles = {n: i for i, n in enumerate(JOINTS)}
    cpos = mo.positions()
    assert _max_angle(_dirs(src, sroles, limbs), _dirs(cpos, croles, limbs)) < 2.0
    # toes the capture lacks keep the rest pose under the foot: a constant local rotation
    toes = mo.rot[:, JOINTS.index("Toes_L")]
    assert np.abs(np.abs((toes * toes[:1]).sum(-1)) - 1).max() < 1e-9
    # the feature code takes it: encode/decode round trip, finite style positions
    feats = encode(mo)
    np.testing.assert_allclose(decode(feats).positions(), cpos, atol=1e-6)
    sp = style_positions(feats)
    assert sp.shape == (T, 21, 3) and np.isfinite(sp).all()
    # a walk/run travels and its feet touch the ground (canonical ankles stand 11.7 cm high)
    speed = np.linalg.norm(feats.root[:, :2], axis=-1).mean() * mo.fps
    assert speed > 50.0, speed  # cm/s
    low = cpos[:, [JOINTS.index("Foot_L"), JOINTS.index("Foot_R")], 1].min()
    assert -5.0 < low < 15.0, low


@pytest.mark.parametrize("f", ["mt19_walk_angry.bvh", "mt19_run_fast.bvh"])
def test_a_hand_long_wrist_end_site_gives_the_hand_its_direction(other_skeletons, f):
    """mt19's wrists have no fingers and a 14.7 cm End Site, pointing down in the rig's zero pose
    and along the forearm in its captures: the canonical hands point where those End Sites do
    (within 1 deg), so they bend at the wrist as little as the capture's (10-25 deg), not by the
    85 deg its zero pose would give them."""
    from umsd_live.model.motion import quat_np as qn
    from umsd_live.model.motion.fk import forward_kinematics
    from umsd_live.model.motion.skeleton import OFFSETS, PARENTS

    m = read_bvh(other_skeletons / f)
    sk = m.skeleton
    _, ws = forward_kinematics(torch.from_numpy(m.rotations), torch.from_numpy(m.positions), sk.parents)
    mo = retarget_to_canonical(m)
    _, wc = forward_kinematics(torch.from_numpy(mo.rot), torch.from_numpy(OFFSETS), PARENTS)
    for side, name in (("L", "LeftWrist"), ("R", "RightWrist")):
        w = sk.index(name)
        src = qn.rotate(ws[:, w].numpy(), sk.end_sites[w])
        h = JOINTS.index(f"Hand_{side}")
        bone = OFFSETS[h] / np.linalg.norm(OFFSETS[h])  # the canonical hand lies along its forearm at rest
        out = qn.rotate(wc[:, h].numpy(), bone)
        fore = qn.rotate(wc[:, h - 1].numpy(), bone)
        assert _max_angle(src / np.linalg.norm(src, axis=-1, keepdims=True), out) < 1.0, side
        bend = np.degrees(np.arccos(np.clip((out * fore).sum(-1), -1, 1)))
        assert bend.mean() < 30.0, (side, bend.mean())


def test_rest_frame_for_a_rig_whose_zero_pose_is_not_a_pose(walk):
    """The Bandai rig under game-engine names: the guesser maps it, but its zero pose is a heap of
    bones, so the result is told to need --rest-frame; with a standing frame as the rest the
    twist matches the canonical path (bone directions match either way)."""
    import copy

    from umsd_live.model.retarget import canonical_to_vrm
    from umsd_live.model.retarget.vrm import rh_to_unity_quat

    ren = {"joint_Root": "root", "Hips": "pelvis", "Spine": "spine_01", "Chest": "spine_02",
           "Neck": "neck_01", "Head": "head"}
    for s in ("L", "R"):
        ren.update({f"Shoulder_{s}": f"clavicle_{s.lower()}", f"UpperArm_{s}": f"upperarm_{s.lower()}",
                    f"LowerArm_{s}": f"lowerarm_{s.lower()}", f"Hand_{s}": f"hand_{s.lower()}",
                    f"UpperLeg_{s}": f"thigh_{s.lower()}", f"LowerLeg_{s}": f"calf_{s.lower()}",
                    f"Foot_{s}": f"foot_{s.lower()}", f"Toes_{s}": f"ball_{s.lower()}"})
    m = copy.deepcopy(walk)
    m.skeleton.names = [ren[n] for n in walk.skeleton.names]
    mo = canonical_from_bvh(walk)
    ref = canonical_to_vrm(mo.rot, mo.root_pos).rot
    src = bvh_positions(walk).numpy()
    sroles = {n: walk.skeleton.index(n) for n in JOINTS}
    spine = [1, 2]  # Spine, Chest
    for rest_frame, want_note in ((None, True), (0, False)):
        res = retarget_bvh(m, "vrm", rest_frame=rest_frame)
        assert res.role_map.source == "guessed from names and hierarchy"
        assert any("--rest-frame" in n for n in res.notes) == want_note
        tp = bvh_positions(res.motion).numpy()
        assert _max_angle(_dirs(src, sroles, LIMBS), _dirs(tp, res.plan.tgt.roles, LIMBS)) < 1e-3
        q = rh_to_unity_quat(res.motion.rotations)
        diff = np.degrees(2 * np.arccos(np.clip(np.abs((q * ref).sum(-1)), 0, 1)))[:, spine].max()
        assert (diff > 80.0) if want_note else (diff < 10.0), (rest_frame, diff)
