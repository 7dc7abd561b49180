"""Canonical <-> VRM/Unity poses for VMC: a Bandai walk on the VRM T-pose avatar has the same bone
directions (right-handed through the BVH path, and in Unity coordinates through VrmPose), the
inverse is exact, the per-joint fast path equals the general retargeting, Unity's conventions
(avatar facing +Z, left at -X) hold, and a sender with another avatar is read correctly."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.fk import bvh_positions
from umsd_live.model.motion.quat import quat_conj, quat_from_axis_angle, quat_mul
from umsd_live.model.motion.skeleton import JOINTS, PARENTS, UNITY_NAMES, canonical_from_bvh
from umsd_live.model.retarget import (VrmPose, canonical_to_vrm, make_plan, profile_rig, retarget_bvh,
                            vrm_positions, vrm_rest_offsets, vrm_to_canonical)
from umsd_live.model.retarget.vrm import rh_to_unity_quat, unity_to_rh_pos

from floats import assert_same_bits

WALK = "dataset-2/dataset-2_walk_normal_001.bvh"


def _bone_dirs(pos: np.ndarray) -> np.ndarray:
    """(T, J, 3) -> unit parent->child vectors (T, 20, 3) of the canonical hierarchy."""
    v = pos[:, 1:] - pos[:, PARENTS[1:]]
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _max_angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip((a * b).sum(-1), -1, 1))).max())


@pytest.fixture(scope="module")
def walk(data_dir):
    m = read_bvh(data_dir / "bandai" / WALK)
    return m, canonical_from_bvh(m)


def test_bandai_walk_on_the_vrm_tpose_has_the_same_bone_directions(walk):
    m, mo = walk
    src = _bone_dirs(mo.positions())
    # right-handed: the `vrm` BVH profile rebuilt by FK from identity-rest offsets
    res = retarget_bvh(m, "vrm")
    assert res.motion.skeleton.names == UNITY_NAMES
    rh = _bone_dirs(bvh_positions(res.motion).numpy())
    # Unity coordinates: VrmPose rest offsets + local rotations, as a receiver poses its avatar
    pose = canonical_to_vrm(mo.rot, mo.root_pos)
    unity = vrm_positions(pose)  # (T, 21, 3) metres, Unity
    u = _bone_dirs(unity_to_rh_pos(unity))
    a_rh, a_u = _max_angle(src, rh), _max_angle(src, u)
    print(f"\nmax bone direction error on the VRM T-pose: BVH {a_rh:.2e} deg, Unity {a_u:.2e} deg")
    assert a_rh < 2.0 and a_u < 2.0
    assert a_rh < 1e-3 and a_u < 1e-3  # exact up to float32
    # positions too: same bone lengths, Hips where the source's are (m vs cm)
    np.testing.assert_allclose(unity_to_rh_pos(unity), mo.positions(), atol=0.01)
    # feet on the ground: lowest toe height of the avatar within 2 cm of the source's
    toes = [JOINTS.index("Toes_L"), JOINTS.index("Toes_R")]
    assert abs(unity[:, toes, 1].min() * 100 - mo.positions()[:, toes, 1].min()) < 2.0


def test_vrm_pose_layout(walk):
    _, mo = walk
    pose = canonical_to_vrm(mo.rot[:5], mo.root_pos[:5])
    assert pose.rot.shape == (5, 21, 4) and pose.rot.dtype == np.float32
    assert pose.root_pos.shape == (5, 3) and pose.root_pos.dtype == np.float32
    assert pose.rest_offsets.shape == (21, 3) and pose.rest_offsets.dtype == np.float32
    assert_same_bits(pose.rest_offsets, vrm_rest_offsets())  # copied bits: a copy of the module's table
    pose.rest_offsets[0] = 0  # a copy: the module's own offsets are not touched
    assert vrm_rest_offsets()[0, 1] > 0.9
    np.testing.assert_allclose(np.linalg.norm(pose.rot, axis=-1), 1.0, atol=1e-6)
    # metres, Unity: x flipped, y up
    np.testing.assert_allclose(pose.root_pos, mo.root_pos[:5] * np.array([-1, 1, 1]) / 100, atol=1e-5)
    with pytest.raises(ValueError, match=r"rot must be \(N, 21, 4\)"):
        canonical_to_vrm(mo.rot[:, :20], mo.root_pos)
    with pytest.raises(ValueError, match="root_pos must be"):
        canonical_to_vrm(mo.rot, mo.root_pos[:3])


def test_vrm_to_canonical_inverts_canonical_to_vrm(walk):
    _, mo = walk
    rot, root = vrm_to_canonical(canonical_to_vrm(mo.rot, mo.root_pos))
    assert rot.dtype == np.float32 and root.dtype == np.float32
    assert np.abs(np.abs((rot * mo.rot).sum(-1)) - 1).max() < 1e-6
    np.testing.assert_allclose(root, mo.root_pos, atol=1e-3)


def test_fast_path_equals_general_retargeting(walk):
    """Reference twin: the per-joint sandwich of vrm.py equals align.py's FK-based map."""
    m, mo = walk
    plan = make_plan(profile_rig("canonical"), profile_rig("vrm"))
    from umsd_live.model.motion.skeleton import canonical_to_bvh

    b = canonical_to_bvh(mo)
    rot, root = plan.apply(b.rotations, b.positions)
    pose = canonical_to_vrm(mo.rot, mo.root_pos)
    ref = rh_to_unity_quat(rot)
    assert np.abs(np.abs((ref * pose.rot).sum(-1)) - 1).max() < 1e-6
    np.testing.assert_allclose(pose.root_pos, root * np.array([-1, 1, 1]) / 100, atol=1e-5)


def test_unity_conventions_tpose_and_a_raised_arm():
    can = profile_rig("canonical")
    # the canonical rig in its T-pose reference -> all identity on the avatar
    tpose = can.ref_local[None]
    pose = canonical_to_vrm(tpose, can.ref_pos[None, 0])
    np.testing.assert_allclose(np.abs(pose.rot[0, :, 0]), 1.0, atol=1e-6)  # w
    p = vrm_positions(pose)[0]
    i = {n: k for k, n in enumerate(UNITY_NAMES)}
    assert p[i["LeftHand"], 0] < p[i["LeftUpperArm"], 0] < 0 < p[i["RightHand"], 0]  # left at -X
    assert p[i["LeftToes"], 2] > p[i["LeftFoot"], 2]  # toes forward: +Z, the way Unity avatars face
    # raise the left arm sideways (canonical world: about +Z, +X -> +Y): on a Unity avatar the
    # left hand must go up, which a plain Z flip gets wrong
    up = quat_from_axis_angle(torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64), torch.tensor(np.pi / 2))
    world = torch.from_numpy(can.ref_world)
    k = JOINTS.index("UpperArm_L")
    local = tpose.copy()
    local[0, k] = quat_mul(quat_conj(world[PARENTS[k]]), quat_mul(up, world[k])).numpy()
    q = canonical_to_vrm(local, can.ref_pos[None, 0]).rot[0, i["LeftUpperArm"]]  # Unity (w, x, y, z)
    np.testing.assert_allclose(np.abs(q), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-6)
    assert q[3] * q[0] < 0  # Unity Euler z = -90: rotates -X (the left arm) up to +Y
    p = vrm_positions(canonical_to_vrm(local, can.ref_pos[None, 0]))[0]
    assert p[i["LeftHand"], 1] - p[i["LeftUpperArm"], 1] > 0.4  # metres above the shoulder


def test_vmc_input_from_another_avatar(walk):
    """A sender whose avatar is 10% smaller and stands with slightly splayed legs in its T-pose:
    its bone directions come through, root motion is scaled back to the canonical legs."""
    _, mo = walk
    pose = canonical_to_vrm(mo.rot, mo.root_pos)
    small = VrmPose(pose.rot, pose.root_pos * 0.9, pose.rest_offsets * 0.9)
    rot, root = vrm_to_canonical(small)
    assert np.abs(np.abs((rot * mo.rot).sum(-1)) - 1).max() < 1e-5
    np.testing.assert_allclose(root, mo.root_pos, atol=1e-3)
    # splay the avatar's lower legs by 5 degrees (about the forward axis)
    off = pose.rest_offsets.astype(np.float64).copy()
    c, s = np.cos(np.radians(5)), np.sin(np.radians(5))
    for n, sign in (("LeftLowerLeg", -1), ("RightLowerLeg", 1)):
        j = UNITY_NAMES.index(n)
        x, y = off[j, 0], off[j, 1]
        off[j, 0], off[j, 1] = c * x - sign * s * y, sign * s * x + c * y
    splayed = VrmPose(pose.rot, pose.root_pos, off.astype(np.float32))
    rot, root = vrm_to_canonical(splayed)
    want = _bone_dirs(unity_to_rh_pos(vrm_positions(splayed)))
    from umsd_live.model.motion.skeleton import Motion

    got = _bone_dirs(Motion(rot.astype(np.float64), root.astype(np.float64), 30.0).positions())
    assert _max_angle(want, got) < 1e-3
    assert _max_angle(_bone_dirs(mo.positions()), got) > 4.0  # the splay is really there
