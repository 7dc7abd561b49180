"""The motion representation the UMSD model sees (paper 3, "Pose Representation").

Content / denoised variable, per frame (D_MOTION = 4J + 4 = 88):
  - local joint rotations as unit quaternions (J x 4), the Hips' with its heading (yaw)
    removed, signs continuous along time from a first frame put in each joint's HEMISPHERE;
  - a root track (4): ground-plane velocity in the previous frame's heading frame (vx, vz,
    cm/frame, backward difference), yaw rate (rad/frame, backward) and Hips height (cm). Integrating it from a start pose
    rebuilds the world trajectory exactly, so a walk still travels.
Style input, per frame: root-relative joint positions (J x 3), heading removed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .fk import forward_kinematics
from .quat import quat_conj, quat_continuous, quat_mul, quat_rotate
from .skeleton import NUM_JOINTS, OFFSETS, PARENTS, Motion, heading_angle, yaw_quat

D_ROT = 4 * NUM_JOINTS
D_ROOT = 4
D_MOTION = D_ROT + D_ROOT
D_STYLE = 3 * NUM_JOINTS


# (J, 4) each joint's sign reference: the principal axis of its heading-free local rotations
# over the training clips (every second clip of both Bandai datasets), rounded. q and -q are
# one rotation, but the network reads the four numbers, and its residual output (content +
# delta) adds the delta in the content's sign: a joint fed in the other hemisphere moves the
# wrong way (a retargeted rig, whose quaternions come out of a change of basis with any sign,
# raised the avatar's arms to the shoulders). Every training frame lies within 65 deg of its
# joint's axis (|dot| >= 0.43), so the hemisphere is unambiguous there; Bandai's own Euler
# angles put most joints in it already, all but UpperLeg_L/R (15 / 36 % of frames) and the
# Hips (5 %), which went either way by each clip's first frame.
# tests/test_motion_features.py recomputes the axes from the data.
HEMISPHERE = np.array([
    (0.716, -0.017, 0.018, 0.698),   # Hips (heading-free)
    (0.707, 0.705, -0.035, 0.040),   # Spine
    (0.999, -0.003, 0.006, 0.039),   # Chest
    (0.999, -0.011, 0.002, 0.031),   # Neck
    (1.000, -0.013, 0.008, -0.011),  # Head
    (0.556, -0.432, -0.437, -0.560),  # Shoulder_L
    (0.856, -0.039, -0.176, -0.485),  # UpperArm_L
    (0.912, 0.128, -0.385, 0.062),   # LowerArm_L
    (0.988, 0.043, 0.008, 0.146),    # Hand_L
    (0.562, 0.460, -0.436, 0.532),   # Shoulder_R
    (0.866, -0.025, -0.194, -0.460),  # UpperArm_R
    (0.925, 0.024, -0.379, 0.021),   # LowerArm_R
    (0.981, 0.057, -0.031, 0.182),   # Hand_R
    (0.047, -0.077, 0.070, -0.993),  # UpperLeg_L
    (0.963, 0.000, 0.268, 0.000),    # LowerLeg_L
    (0.852, 0.026, -0.523, -0.023),  # Foot_L
    (0.988, -0.001, -0.152, 0.000),  # Toes_L
    (0.120, 0.991, -0.011, -0.063),  # UpperLeg_R
    (0.967, 0.000, 0.254, 0.000),    # LowerLeg_R
    (0.852, 0.032, -0.522, -0.001),  # Foot_R
    (0.988, -0.001, -0.154, 0.000),  # Toes_R
])


@dataclass
class MotionFeatures:
    rot: np.ndarray  # (T, J, 4) local quats, Hips heading-free
    root: np.ndarray  # (T, 4) vx, vz, yaw rate, height
    init_yaw: float  # heading of frame 0 (rad)
    init_xz: np.ndarray  # (2,) ground position of frame 0
    fps: float

    def vector(self) -> np.ndarray:
        """(T, D_MOTION) float32 for the network."""
        T = self.rot.shape[0]
        return np.concatenate([self.rot.reshape(T, -1), self.root], -1).astype(np.float32)


def _wrap(a: torch.Tensor) -> torch.Tensor:
    return torch.remainder(a + np.pi, 2 * np.pi) - np.pi


def encode(m: Motion) -> MotionFeatures:
    rot = torch.from_numpy(m.rot).double()
    pos = torch.from_numpy(m.root_pos).double()
    yaw = heading_angle(rot[:, 0])  # (T,)
    yq = yaw_quat(yaw)  # (T, 4)
    hips = quat_mul(quat_conj(yq), rot[:, 0])
    rot = rot.clone()
    rot[:, 0] = hips
    rot = quat_continuous(rot, dim=0)
    # the first frame's signs toward HEMISPHERE; the rest follow it by continuity (a flip per
    # frame would jump where a joint strays far from its axis)
    rot = rot * torch.where((rot[:1] * torch.from_numpy(HEMISPHERE)).sum(-1, keepdim=True) < 0, -1.0, 1.0).double()
    T = rot.shape[0]
    vel = torch.zeros(T, 3, dtype=torch.float64)
    yaw_rate = torch.zeros(T, dtype=torch.float64)
    if T > 1:
        # backward differences: frame t's root features depend on frames <= t only, so a live
        # stream can encode a frame the moment it arrives (no one-frame delay)
        d = pos[1:] - pos[:-1]
        d[:, 1] = 0.0
        vel[1:] = quat_rotate(quat_conj(yq[:-1]), d)
        vel[0] = vel[1]
        yaw_rate[1:] = _wrap(yaw[1:] - yaw[:-1])
        yaw_rate[0] = yaw_rate[1]
    root = torch.stack((vel[:, 0], vel[:, 2], yaw_rate, pos[:, 1]), -1)
    return MotionFeatures(rot.numpy(), root.numpy(), float(yaw[0]), pos[0, [0, 2]].numpy().copy(), m.fps)


def integrate_root(root: torch.Tensor, init_yaw: float = 0.0, init_xz=(0.0, 0.0)) -> tuple[torch.Tensor, torch.Tensor]:
    """Root track (..., T, 4) -> world yaw (..., T) and Hips position (..., T, 3)."""
    vx, vz, rate, h = root.unbind(-1)
    # frame 0's rate/velocity are copies (padding) and ignored: yaw[t] = init + sum_{1<=s<=t} rate[s]
    rate = torch.cat((torch.zeros_like(rate[..., :1]), rate[..., 1:]), -1)
    yaw = init_yaw + torch.cumsum(rate, -1)
    yaw_prev = torch.cat((yaw[..., :1], yaw[..., :-1]), -1)
    v = torch.stack((vx, torch.zeros_like(vx), vz), -1)
    step = quat_rotate(yaw_quat(yaw_prev), v)  # (..., T, 3) world displacement from t-1 to t
    step = torch.cat((torch.zeros_like(step[..., :1, :]), step[..., 1:, :]), -2)
    xz0 = torch.tensor([init_xz[0], 0.0, init_xz[1]], dtype=root.dtype)
    pos = xz0 + torch.cumsum(step, -2)
    pos = torch.cat((pos[..., :1], h[..., None], pos[..., 2:]), -1)
    return yaw, pos


def decode_tensor(rot: torch.Tensor, root: torch.Tensor, init_yaw: float = 0.0, init_xz=(0.0, 0.0)):
    """(..., T, J, 4), (..., T, 4) -> world rotations with Hips heading restored, Hips positions."""
    yaw, pos = integrate_root(root, init_yaw, init_xz)
    hips = quat_mul(yaw_quat(yaw), rot[..., 0, :])
    rot = torch.cat((hips[..., None, :], rot[..., 1:, :]), -2)
    return rot, pos


def decode(f: MotionFeatures, name: str = "") -> Motion:
    rot, pos = decode_tensor(torch.from_numpy(f.rot).double(), torch.from_numpy(f.root).double(),
                             f.init_yaw, tuple(f.init_xz))
    return Motion(rot.numpy(), pos.numpy(), f.fps, name)


def from_vector(x: np.ndarray | torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., T, D_MOTION) -> normalised quats (..., T, J, 4), root (..., T, 4)."""
    x = torch.as_tensor(x)
    rot = x[..., :D_ROT].reshape(*x.shape[:-1], NUM_JOINTS, 4)
    rot = rot / rot.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    return rot, x[..., D_ROT:]


def local_positions(rot: torch.Tensor, height: torch.Tensor) -> torch.Tensor:
    """Root-relative joint positions: heading-free rotations (..., J, 4), Hips height (...) -> (..., J, 3).

    The Hips sit at (0, height, 0) facing +Z; this is the style input and what the position
    losses compare (paper eq. 12), computed by differentiable FK.
    """
    root = torch.stack((torch.zeros_like(height), height, torch.zeros_like(height)), -1)
    return forward_kinematics(rot, torch.from_numpy(OFFSETS).to(rot.dtype), PARENTS, root)[0]


def style_positions(f: MotionFeatures) -> np.ndarray:
    """(T, J, 3) float32 root-relative joint positions of a clip."""
    return local_positions(torch.from_numpy(f.rot), torch.from_numpy(f.root[:, 3])).float().numpy()
