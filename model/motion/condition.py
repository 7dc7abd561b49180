"""The pose the model sees: each joint inside the range the training data reaches.

A rig or tracker the data never had brings joint rotations no Bandai clip reaches: another
rig's bone axes leave a twist in the retargeted wrists, knees and collars (the mt19 files: the
hands 30-56 deg outside the data's box in every frame, the knees 9-41 deg), and a webcam
tracker's wrists spin. The model's output is the content plus a learned delta, and far from the
data the delta is anyone's guess: an mt19 walk came out with one hand swinging up to the chest.

So the stream feeds the model each joint's local rotation projected into the body limits' box
(model/motion/ground.py: the log map about the data's mean rotation, 0.5-99.5th percentile per
component, here widened by a margin so that real motion is left alone), and keeps the
projected pose as the reference its style offset is taken against. The offset is then applied
to the performer's own joint (runtime/stream.py: out = offset * input), so what the performer
did stays, twist and all, and the style moves it as it moves a pose the model knows.

    rot_c, n = condition(rot, limits, margin)   # (N, J, 4) -> the same, and the joints moved

The Hips' rotation (the body's orientation in the world) is never changed.
"""
from __future__ import annotations

import numpy as np

from . import quat_np as qn
from .ground import BodyLimits, qexp, qlog

MARGIN_DEG = 5.0  # beyond the data's box before a joint is moved: real motion stays bit for bit


def condition(rot: np.ndarray, lim: BodyLimits, margin_deg: float = MARGIN_DEG) -> tuple[np.ndarray, int]:
    """Local rotations (N, J, 4) -> (the same with every joint but the Hips inside the data's box
    widened by `margin_deg`, the number of joint rotations moved). Joints inside are returned
    bit for bit (the common case costs the test alone)."""
    rot = np.asarray(rot, np.float64)
    m = np.radians(margin_deg)
    r = qlog(qn.mul(qn.conj(lim.mean)[None, 1:], rot[:, 1:]))  # (N, J-1, 3)
    clipped = np.clip(r, lim.lo[None, 1:] - m, lim.hi[None, 1:] + m)
    moved = (clipped != r).any(-1)  # (N, J-1)
    n = int(moved.sum())
    if not n:
        return rot, 0
    out = rot.copy()
    q = qn.mul(lim.mean[None, 1:], qexp(clipped))
    # in the hemisphere of the joint as it came, so the stream's sign chain does not see a jump
    out[:, 1:][moved] = qn.toward(q, rot[:, 1:])[moved]
    return out, n


__all__ = ["MARGIN_DEG", "condition"]
