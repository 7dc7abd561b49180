"""Built-in profiles agree with the data files they describe, the canonical rest axes agree with
how the Bandai performers actually stand, and the VRM T-pose is the T-pose."""
from __future__ import annotations

import numpy as np
import pytest

from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.skeleton import JOINTS, OFFSETS, UNITY_NAMES, canonical_from_bvh
from umsd_live.model.retarget import canonical_to_vrm, get_profile, profile_rig, vrm_rest_offsets
from umsd_live.model.retarget.align import initial_misalignment, rest_axes_local
from umsd_live.model.retarget.profiles import FLAT_ROLES, STANDARD_DIR


def _angle(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = (a * b).sum(-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


@pytest.mark.parametrize("profile,files", [
    ("cmu31", ["cmu31_rest.bvh"]),
    ("mt19", ["mt19_walk_angry.bvh", "mt19_walk_sad.bvh"]),
])
def test_builtin_hierarchies_match_the_data_files(other_skeletons, profile, files):
    p = get_profile(profile)
    for f in files:
        s = read_bvh(other_skeletons / f).skeleton
        assert s.names == p.names and s.parents == p.parents
        np.testing.assert_allclose(s.offsets, p.offsets, atol=1e-9)
        assert [s.rot_order(j) for j in range(s.num_joints)] == ["".join(c[0] for c in ch if "rotation" in c)
                                                                  for ch in p.channels]
    # the run file of the 19-joint set has other bone lengths: same names and tree, own offsets
    if profile == "mt19":
        s = read_bvh(other_skeletons / "mt19_run_fast.bvh").skeleton
        assert s.names == p.names and not np.allclose(s.offsets, p.offsets)


def test_canonical_rest_axes_pose_the_bandai_bones_on_the_tpose():
    p = get_profile("canonical")
    roles = {r: j for j, r in enumerate(JOINTS)}
    init = rest_axes_local(p.parents, roles, p.rest_axes)
    # the zero pose of the Bandai rig is no pose at all; its rest axes are a T-pose within 3 degrees
    assert initial_misalignment(p.names, p.parents, OFFSETS, roles) > 45.0
    assert initial_misalignment(p.names, p.parents, OFFSETS, roles, init) < 1.0
    rig = profile_rig("canonical")
    assert max(rig.corrections.values()) < 3.0
    for role, j in roles.items():
        end = rig.bone_end(role, rig.ref_pos, rig.ref_world, 1e-6)
        if end is None or role in FLAT_ROLES:
            continue
        assert _angle(end - rig.ref_pos[j], STANDARD_DIR[role]) < 1e-6, role
    # flat feet: ankle above the ball of the foot by the measured 39.6 degrees, heading forward
    foot = rig.ref_pos[JOINTS.index("Toes_L")] - rig.ref_pos[JOINTS.index("Foot_L")]
    assert abs(np.degrees(np.arctan2(-foot[1], foot[2])) - 39.6) < 1e-6 and abs(foot[0]) < 1e-9


STANDING = ["dataset-1/dataset-1_bow_normal_001.bvh", "dataset-1/dataset-1_guide_sad_001.bvh",
            "dataset-2/dataset-2_raise-up-both-hands_normal_001.bvh", "dataset-2/dataset-2_walk_normal_001.bvh"]


def test_rest_axes_agree_with_how_the_performers_stand(data_dir):
    """A standing Bandai frame on a VRM T-pose avatar: the torso, legs and flat feet are near
    their rest (the twist of the Bandai spine frames sits where the data puts it), only the
    hanging arms are far from the T-pose."""
    idx = {n: i for i, n in enumerate(UNITY_NAMES)}
    limits = {("Spine", "Chest", "Neck"): 12.0,  # a spine twist put in the wrong joint would read 90
              ("Head", "LeftUpperLeg", "RightUpperLeg", "LeftLowerLeg", "RightLowerLeg"): 25.0,
              ("LeftFoot", "RightFoot", "LeftToes", "RightToes"): 45.0,
              ("LeftHand", "RightHand"): 60.0}  # a bent wrist in the bow
    feet = []
    for f in STANDING:
        mo = canonical_from_bvh(read_bvh(data_dir / "bandai" / f))
        pose = canonical_to_vrm(mo.rot[:1], mo.root_pos[:1])
        ang = np.degrees(2 * np.arccos(np.clip(np.abs(pose.rot[0, :, 0]), 0, 1)))  # (21,) from w
        for names, lim in limits.items():
            for n in names:
                assert ang[idx[n]] < lim, (f, n, ang[idx[n]])
        for n in ("LeftUpperArm", "RightUpperArm"):  # arms hang down: 60-90 degrees from the T-pose
            assert 50.0 < ang[idx[n]] < 100.0, (f, n, ang[idx[n]])
        feet += [ang[idx[n]] for n in ("LeftFoot", "RightFoot", "LeftToes", "RightToes")]
    # flat feet stay flat: a horizontal foot bone in the reference would read about 40 here
    assert np.mean(feet) < 15.0, np.mean(feet)


def test_vrm_rest_offsets_are_the_tpose_in_unity_coordinates():
    off = vrm_rest_offsets()
    assert off.shape == (21, 3) and off.dtype == np.float32
    i = {n: k for k, n in enumerate(UNITY_NAMES)}
    unit = off / np.maximum(np.linalg.norm(off, axis=1, keepdims=True), 1e-12)
    # Unity avatars face +Z with their left at -X
    for n in ("LeftUpperArm", "LeftLowerArm", "LeftHand"):
        np.testing.assert_allclose(unit[i[n]], [-1, 0, 0], atol=1e-6)
        np.testing.assert_allclose(unit[i[n.replace("Left", "Right")]], [1, 0, 0], atol=1e-6)
    for n in ("Spine", "Chest", "Neck", "Head"):
        np.testing.assert_allclose(unit[i[n]], [0, 1, 0], atol=1e-6)
    for n in ("LeftLowerLeg", "LeftFoot", "RightLowerLeg", "RightFoot"):
        np.testing.assert_allclose(unit[i[n]], [0, -1, 0], atol=1e-6)
    for n in ("LeftToes", "RightToes"):  # forward (+Z) and down to the ball of the foot
        assert unit[i[n], 2] > 0.7 and unit[i[n], 1] < -0.5 and abs(unit[i[n], 0]) < 1e-6
    assert off[i["LeftUpperLeg"], 0] < 0 < off[i["RightUpperLeg"], 0]
    # canonical bone lengths, metres; the Hips at their rest height
    np.testing.assert_allclose(np.linalg.norm(off[1:], axis=1), np.linalg.norm(OFFSETS[1:], axis=1) / 100, atol=1e-6)
    np.testing.assert_allclose(off[0], [0, OFFSETS[0, 1] / 100, 0], atol=1e-6)


def test_unknown_profile_names_the_known_ones():
    with pytest.raises(KeyError, match="cmu31"):
        get_profile("mixamo")
    assert get_profile("Bandai").name == "canonical" and get_profile("unity").name == "vrm"
