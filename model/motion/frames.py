"""The pose-frame batch that flows from sources through the stylizer to sinks.

Everything between adapters and the model speaks canonical-skeleton frames (see
model/motion/skeleton.py): local joint rotations (Hips = world rotation), Hips world
position, timestamps in seconds. Adapters convert from/to their wire formats and rigs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .skeleton import NUM_JOINTS


@dataclass
class PoseFrames:
    t: np.ndarray  # (N,) float64 source timestamps, seconds, increasing
    rot: np.ndarray  # (N, J, 4) float32 local unit quaternions (w, x, y, z), canonical joints
    root_pos: np.ndarray  # (N, 3) float32 Hips world position, cm, right-handed Y-up
    # (N, 4) bool, the performer's foot contacts (Foot_L, Toes_L, Foot_R, Toes_R) when the
    # grounding stage made these frames; None elsewhere
    contacts: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        if self.rot.shape != (n, NUM_JOINTS, 4) or self.root_pos.shape != (n, 3):
            raise ValueError(f"PoseFrames: expected t (N,), rot (N,{NUM_JOINTS},4), root_pos (N,3); "
                             f"got {self.t.shape}, {self.rot.shape}, {self.root_pos.shape}")
        if self.contacts is not None and self.contacts.shape != (n, 4):
            raise ValueError(f"PoseFrames: expected contacts (N, 4), got {self.contacts.shape}")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @staticmethod
    def empty() -> "PoseFrames":
        return PoseFrames(np.zeros(0), np.zeros((0, NUM_JOINTS, 4), np.float32), np.zeros((0, 3), np.float32))

    def slice(self, a: int, b: int) -> "PoseFrames":
        c = None if self.contacts is None else self.contacts[a:b]
        return PoseFrames(self.t[a:b], self.rot[a:b], self.root_pos[a:b], c)

    @staticmethod
    def from_lists(t: list[float], rot: list[np.ndarray], root_pos: list[np.ndarray]) -> "PoseFrames":
        """Frames collected one at a time (any float dtype) -> PoseFrames (float32 poses)."""
        if not t:
            return PoseFrames.empty()
        return PoseFrames(np.array(t), np.stack(rot).astype(np.float32), np.stack(root_pos).astype(np.float32))

    @staticmethod
    def concat(parts: list["PoseFrames"]) -> "PoseFrames":
        parts = [p for p in parts if len(p)]
        if not parts:
            return PoseFrames.empty()
        c = None
        if all(p.contacts is not None for p in parts):  # kept only when every part has them
            c = np.concatenate([p.contacts for p in parts])
        return PoseFrames(np.concatenate([p.t for p in parts]), np.concatenate([p.rot for p in parts]),
                          np.concatenate([p.root_pos for p in parts]), c)
