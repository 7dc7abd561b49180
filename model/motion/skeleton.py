"""The canonical 21-joint skeleton the model runs on, and conversion from/to BVH.

The canonical skeleton is the Bandai Namco rig from `Hips` down (the paper's J = 21). Its
rest offsets are the Bandai dataset-1 offsets, built in so that the runtime works on a fresh
machine without the data. Bone axes are Bandai's (bones point along local +-X), which is
*not* the VRM T-pose: VMC output goes through retargeting (model/retarget) first.

World frame: right-handed, Y up, centimetres.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .bvh import BvhMotion, BvhSkeleton
from .fk import forward_kinematics
from .quat import quat_continuous, quat_mul, quat_rotate

JOINTS: list[str] = [
    "Hips", "Spine", "Chest", "Neck", "Head",
    "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
    "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R",
    "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L",
    "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R",
]
PARENTS: list[int] = [-1, 0, 1, 2, 3, 2, 5, 6, 7, 2, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19]
NUM_JOINTS = len(JOINTS)

# Unity HumanBodyBones names, used by VMC (one-to-one with JOINTS)
UNITY_NAMES: list[str] = [
    "Hips", "Spine", "Chest", "Neck", "Head",
    "LeftShoulder", "LeftUpperArm", "LeftLowerArm", "LeftHand",
    "RightShoulder", "RightUpperArm", "RightLowerArm", "RightHand",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToes",
    "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToes",
]
TO_UNITY = dict(zip(JOINTS, UNITY_NAMES))

# Bandai dataset-1 rest offsets (cm); Hips' offset is its rest position above the ground.
OFFSETS = np.array([
    [0.0, 93.9241, -3.0], [15.7357, 0.0, 0.0], [8.98455, -0.406207, 0.0],
    [16.3773, 0.0, 0.0], [6.45672, 0.0, 0.0],
    [12.9942, -0.242716, 4.98039], [5.34809, 0.0, 0.0], [24.3286, 1.87007e-05, 0.0], [22.2916, 0.0, 0.0],
    [12.9945, -0.242716, -4.98039], [-5.34813, 0.0, 0.0], [-24.3289, 0.000322201, 0.0], [-22.2915, -0.000108084, 0.0],
    [-2.19248, -6.46944, 0.0], [39.0811, 0.0, -1.23785e-05], [40.9854, 0.0, -1.26872e-05], [11.7543, 0.0, 0.0],
    [-2.19251, 6.46944, 0.0], [-39.0811, -0.00228153, -0.0401928], [-40.9854, 0.0, 0.0], [-11.7543, 0.0, 0.0],
], dtype=np.float64)

FOOT_JOINTS = [JOINTS.index(n) for n in ("Foot_L", "Toes_L", "Foot_R", "Toes_R")]
LEFT_HIP, RIGHT_HIP = JOINTS.index("UpperLeg_L"), JOINTS.index("UpperLeg_R")


@dataclass
class Motion:
    """A clip on the canonical skeleton.

    rot: (T, J, 4) local rotations; rot[:, 0] is the Hips' world rotation.
    root_pos: (T, 3) Hips world position (cm).
    """

    rot: np.ndarray
    root_pos: np.ndarray
    fps: float
    name: str = ""

    @property
    def num_frames(self) -> int:
        return self.rot.shape[0]

    def positions(self) -> np.ndarray:
        """World joint positions (T, J, 3) by forward kinematics."""
        return forward_kinematics(torch.from_numpy(self.rot), torch.from_numpy(OFFSETS), PARENTS,
                                  torch.from_numpy(self.root_pos))[0].numpy()


class SkeletonError(ValueError):
    pass


def canonical_from_bvh(m: BvhMotion, name_map: dict[str, str] | None = None) -> Motion:
    """Pick the 21 canonical joints out of a BVH whose joint names match (Bandai files).

    Joints above Hips (Bandai's `joint_Root` ground projection) are folded into the Hips'
    world transform. `name_map` maps canonical names to the file's names where they differ;
    other rigs go through model.retarget instead.
    """
    name_map = name_map or {}
    skel = m.skeleton
    idx = []
    missing = []
    for n in JOINTS:
        src = name_map.get(n, n)
        if src in skel.names:
            idx.append(skel.index(src))
        else:
            missing.append(src)
    if missing:
        raise SkeletonError(f"{m.path or 'motion'}: not on the canonical skeleton; missing joints "
                            f"{', '.join(missing)} (retarget it first: umsd retarget)")
    for k, j in enumerate(idx[1:], start=1):
        if skel.parents[j] != idx[PARENTS[k]]:
            raise SkeletonError(f"{m.path}: joint {skel.names[j]} has parent "
                                f"{skel.names[skel.parents[j]]}, expected {JOINTS[PARENTS[k]]}")
    rot = torch.from_numpy(m.rotations)
    pos = torch.from_numpy(m.positions)
    gpos, grot = forward_kinematics(rot, pos, skel.parents)
    out_rot = rot[:, idx].clone()
    out_rot[:, 0] = grot[:, idx[0]]
    out_rot = quat_continuous(out_rot, dim=0)
    return Motion(out_rot.numpy(), gpos[:, idx[0]].numpy().copy(), m.fps, m.path)


def canonical_skeleton() -> BvhSkeleton:
    chans = [["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"]]
    chans += [["Zrotation", "Xrotation", "Yrotation"] for _ in JOINTS[1:]]
    ends = {JOINTS.index(n): np.zeros(3) for n in ("Head", "Hand_L", "Hand_R", "Toes_L", "Toes_R")}
    return BvhSkeleton(list(JOINTS), list(PARENTS), OFFSETS.copy(), chans, ends)


def canonical_to_bvh(mo: Motion) -> BvhMotion:
    """A canonical clip as a BVH (ZXY Euler channels like the Bandai files, Hips with position)."""
    skel = canonical_skeleton()
    pos = np.broadcast_to(OFFSETS, (mo.num_frames, NUM_JOINTS, 3)).copy()
    pos[:, 0] = mo.root_pos
    return BvhMotion(skel, mo.rot.copy(), pos, 1.0 / mo.fps, mo.name)


def heading_angle(hips_rot: torch.Tensor) -> torch.Tensor:
    """Facing yaw (radians about +Y, 0 = facing +Z) of Hips world rotations (..., 4) -> (...).

    Facing is the ground projection of up x (left hip - right hip); it depends on the Hips
    rotation only, so removing it from the Hips rotation is exactly invertible.
    """
    across = torch.from_numpy(OFFSETS[LEFT_HIP] - OFFSETS[RIGHT_HIP]).to(hips_rot.dtype)
    a = quat_rotate(hips_rot, across)  # (..., 3) left-pointing
    # forward = up x left  with up = +Y: (lz, 0, -lx)... right-handed: Y x X = -Z, so
    # forward = left x up? For a body facing +Z in a right-handed Y-up frame, left is +X.
    # up x left = (0,1,0) x (1,0,0) = (0,0,-1): wrong sign, so forward = left x up.
    fx, fz = -a[..., 2], a[..., 0]
    return torch.atan2(fx, fz)


def yaw_quat(angle: torch.Tensor) -> torch.Tensor:
    """Rotation about +Y by `angle` radians (...) -> (..., 4)."""
    h = 0.5 * angle
    z = torch.zeros_like(h)
    return torch.stack((torch.cos(h), z, torch.sin(h), z), -1)


__all__ = [
    "JOINTS", "PARENTS", "NUM_JOINTS", "UNITY_NAMES", "TO_UNITY", "OFFSETS", "FOOT_JOINTS",
    "Motion", "SkeletonError", "canonical_from_bvh", "canonical_to_bvh", "canonical_skeleton",
    "heading_angle", "yaw_quat", "quat_mul",
]
