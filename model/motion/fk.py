"""Forward kinematics in torch: batched, differentiable, any hierarchy."""
from __future__ import annotations

from typing import Sequence

import torch

from .quat import quat_mul, quat_rotate


def forward_kinematics(
    rot: torch.Tensor, offsets: torch.Tensor, parents: Sequence[int], root_pos: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Local rotations -> world joint positions and rotations.

    rot: (..., J, 4) local unit quaternions (w, x, y, z); parents[j] < j, root has -1.
    offsets: (J, 3) or (..., J, 3) local translations (per-frame ones allowed, as BVH files
      with position channels on every joint need).
    root_pos: optional (..., 3) world position of joint 0 (overrides offsets[..., 0, :]).
    returns: positions (..., J, 3), world rotations (..., J, 4).
    """
    J = rot.shape[-2]
    offsets = offsets.to(rot.dtype)
    if offsets.dim() == 2:
        offsets = offsets.expand(*rot.shape[:-2], J, 3)
    g_rot: list[torch.Tensor] = []
    g_pos: list[torch.Tensor] = []
    for j in range(J):
        p = parents[j]
        if p < 0:
            g_rot.append(rot[..., j, :])
            g_pos.append(root_pos.to(rot.dtype) if root_pos is not None else offsets[..., j, :])
        else:
            g_rot.append(quat_mul(g_rot[p], rot[..., j, :]))
            g_pos.append(g_pos[p] + quat_rotate(g_rot[p], offsets[..., j, :]))
    return torch.stack(g_pos, -2), torch.stack(g_rot, -2)


def bvh_positions(motion) -> torch.Tensor:
    """World joint positions (T, J, 3) float64 of a parsed `BvhMotion`."""
    rot = torch.from_numpy(motion.rotations)
    pos = torch.from_numpy(motion.positions)
    return forward_kinematics(rot, pos, motion.skeleton.parents)[0]
