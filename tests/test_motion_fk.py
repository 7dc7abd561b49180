"""Forward kinematics: batched == per item, differentiable (gradcheck), agrees with an
independent per-joint matrix implementation and with the canonical skeleton's FK."""
from __future__ import annotations

import numpy as np
import torch

from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.fk import bvh_positions, forward_kinematics
from umsd_live.model.motion.quat import euler_to_quat, quat_normalize, quat_to_matrix
from umsd_live.model.motion.skeleton import JOINTS, OFFSETS, PARENTS, canonical_from_bvh


def _fk_matrices(rot: np.ndarray, offsets: np.ndarray, parents, root_pos=None) -> np.ndarray:
    """Reference twin: 4x4 homogeneous transforms chained joint by joint, numpy float64.

    rot (T, J, 4), offsets (J, 3) or (T, J, 3) -> world positions (T, J, 3).
    """
    T, J = rot.shape[:2]
    R = quat_to_matrix(torch.from_numpy(rot)).numpy()  # (T, J, 3, 3)
    off = np.broadcast_to(offsets, (T, J, 3))
    out = np.zeros((T, J, 3))
    for t in range(T):
        world = []
        for j in range(J):
            M = np.eye(4)
            M[:3, :3] = R[t, j]
            M[:3, 3] = off[t, j] if not (j == 0 and root_pos is not None) else root_pos[t]
            world.append(M if parents[j] < 0 else world[parents[j]] @ M)
            out[t, j] = world[j][:3, 3]
    return out


def _random_rot(*shape, dtype=torch.float64, seed=0):
    g = torch.Generator().manual_seed(seed)
    return quat_normalize(torch.randn(*shape, 4, dtype=dtype, generator=g))


def test_fk_matches_matrix_reference_on_real_file(bandai_d2):
    m = read_bvh(bandai_d2 / "dataset-2_run_active_007.bvh")
    ours = bvh_positions(m).numpy()
    ref = _fk_matrices(m.rotations[::5], m.positions[::5], m.skeleton.parents)
    assert np.abs(ours[::5] - ref).max() < 1e-9


def test_fk_batched_equals_per_item():
    B, T, J = 3, 5, len(JOINTS)
    rot = _random_rot(B, T, J, seed=1)
    root = torch.randn(B, T, 3, dtype=torch.float64)
    off = torch.from_numpy(OFFSETS)
    pos, grot = forward_kinematics(rot, off, PARENTS, root)  # (B, T, J, 3), (B, T, J, 4)
    assert pos.shape == (B, T, J, 3) and grot.shape == (B, T, J, 4)
    for b in range(B):
        pb, gb = forward_kinematics(rot[b], off, PARENTS, root[b])
        assert torch.allclose(pos[b], pb, atol=1e-12) and torch.allclose(grot[b], gb, atol=1e-12)
        ref = _fk_matrices(rot[b].numpy(), OFFSETS, PARENTS, root[b].numpy())
        assert np.abs(pb.numpy() - ref).max() < 1e-9
    # the root sits where root_pos puts it; bone lengths are the offsets' lengths
    assert torch.allclose(pos[..., 0, :], root)
    for j in range(1, J):
        length = (pos[..., j, :] - pos[..., PARENTS[j], :]).norm(dim=-1)
        assert torch.allclose(length, off[j].norm().expand_as(length), atol=1e-9)


def test_fk_float32_close_to_float64():
    rot = _random_rot(2, 4, len(JOINTS), seed=2)
    off = torch.from_numpy(OFFSETS)
    p64 = forward_kinematics(rot, off, PARENTS)[0]
    p32 = forward_kinematics(rot.float(), off.float(), PARENTS)[0]
    assert p32.dtype == torch.float32 and (p32.double() - p64).abs().max() < 1e-3


def test_fk_gradcheck():
    """Tiny float64 case: a 4-joint chain with a branch, batched (B, T, J, 4)."""
    parents = [-1, 0, 1, 0]
    offsets = torch.tensor([[0.0, 1.0, 0.0], [0.5, 0.2, 0.0], [0.0, 0.7, 0.1], [-0.4, 0.1, 0.3]],
                           dtype=torch.float64)
    rot = _random_rot(2, 2, 4, seed=3).requires_grad_(True)
    root = torch.randn(2, 2, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda r, p: forward_kinematics(r, offsets, parents, p)[0],
                                    (rot, root), eps=1e-6, atol=1e-6)
    assert torch.autograd.gradcheck(lambda r: forward_kinematics(r, offsets, parents)[1], (rot,),
                                    eps=1e-6, atol=1e-6)


def test_fk_gradient_flows_from_euler_angles():
    """Positions depend on every joint's angles: a loss on the end effector reaches them all."""
    ang = torch.zeros(1, 3, 3, dtype=torch.float64, requires_grad=True)  # (T, J, 3)
    parents = [-1, 0, 1]
    offsets = torch.tensor([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 0.0, 0.0]], dtype=torch.float64)
    ang2 = ang + torch.tensor([0.0, 0.0, 30.0], dtype=torch.float64)  # bend off the singular pose
    pos = forward_kinematics(euler_to_quat(ang2, "ZXY"), offsets, parents)[0]
    pos[0, 2, 1].backward()
    g = ang.grad[0]
    assert g[0].abs().max() > 0 and g[1].abs().max() > 0 and g[2].abs().max() == 0  # tip has no child


def test_canonical_fk_matches_file_fk(bandai_d1, bandai_d2):
    """Canonical Motion.positions (built-in offsets, joint_Root folded in) = the file's FK."""
    for path in (bandai_d1 / "dataset-1_walk-left_sad_001.bvh", bandai_d2 / "dataset-2_walk_youthful_002.bvh"):
        m = read_bvh(path)
        mo = canonical_from_bvh(m)
        idx = [m.skeleton.index(n) for n in JOINTS]
        file_pos = bvh_positions(m).numpy()[:, idx]
        assert np.abs(mo.positions() - file_pos).max() < 1e-3
        assert np.abs(file_pos).max() > 50.0

