"""Foot contact labels per frame for Foot_L, Toes_L, Foot_R, Toes_R (skeleton.FOOT_JOINTS).

They feed the foot-contact loss (paper eq. 12, L_foot) and the foot-skating metric. A joint
is in contact on a frame when both hold:

- its speed is below CONTACT_SPEED (30 cm/s = 1 cm per frame at 30 fps). On the Bandai
  walks a planted foot moves 0-15 cm/s and a swinging one 100-350 cm/s, so 30 cm/s keeps
  the plant and drops the lift-off / touch-down frames;
- its height is within CONTACT_HEIGHT (4 cm) of that joint's own ground level in the clip,
  the GROUND_PERCENTILE (5th) percentile of its heights. Each joint gets its own ground
  because the ankle (Foot) rests about 11.7 cm and the toe joint about 4.3 cm above the
  floor on this rig; a percentile rather than the minimum ignores single-frame dips.
  The floor height is not assumed (a user's clip may stand at y != 0).

Speed is the central difference of world positions (one-sided at the clip ends) times fps.
"""
from __future__ import annotations

import numpy as np

from .skeleton import FOOT_JOINTS

CONTACT_SPEED = 30.0  # cm/s
CONTACT_HEIGHT = 4.0  # cm above the joint's ground level
GROUND_PERCENTILE = 5.0
CONTACT_JOINTS = ("Foot_L", "Toes_L", "Foot_R", "Toes_R")


def joint_speed(positions: np.ndarray, fps: float) -> np.ndarray:
    """World positions (T, K, 3) -> speed (T, K) in cm/s."""
    T = positions.shape[0]
    if T < 2:
        return np.zeros(positions.shape[:-1])
    vel = np.gradient(positions.astype(np.float64), axis=0) * fps  # (T, K, 3)
    return np.linalg.norm(vel, axis=-1)


def foot_contacts(positions: np.ndarray, fps: float, speed: float = CONTACT_SPEED,
                  height: float = CONTACT_HEIGHT, percentile: float = GROUND_PERCENTILE) -> np.ndarray:
    """World joint positions (T, 21, 3) on the canonical skeleton (Y up, cm) -> (T, 4) bool."""
    if positions.ndim != 3 or positions.shape[-1] != 3:
        raise ValueError(f"foot_contacts: expected positions (T, J, 3), got {positions.shape}")
    feet = positions[:, FOOT_JOINTS]  # (T, 4, 3)
    h = feet[..., 1]  # (T, 4)
    ground = np.percentile(h, percentile, axis=0)  # (4,)
    slow = joint_speed(feet, fps) < speed
    low = h < ground[None] + height
    return slow & low


__all__ = ["CONTACT_SPEED", "CONTACT_HEIGHT", "GROUND_PERCENTILE", "CONTACT_JOINTS",
           "joint_speed", "foot_contacts"]
