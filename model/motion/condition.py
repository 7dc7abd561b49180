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

    rot_c, n = condition(rot, limits, margin)      # (N, J, 4) -> the same, and the joints moved
    rot_c, n = condition_ref(rot, limits, margin)  # its NumPy reference twin (whole clips)

The Hips' rotation (the body's orientation in the world) is never changed. `condition` runs on
the stream's one or two grid frames a call in plain Python floats, with the inscribed ball and
the inner box of model/motion/ground_fast.py in front of the log map: in the stream the NumPy
twin's twenty-odd calls cost 64 us a frame (cold caches after the window), the test alone a few.
"""
from __future__ import annotations

import math

import numpy as np

from . import quat_np as qn
from .ground import BodyLimits, qexp, qlog
from .ground_fast import _lim_consts, _mul, _qexp

MARGIN_DEG = 5.0  # beyond the data's box before a joint is moved: real motion stays bit for bit
def condition(rot: np.ndarray, lim: BodyLimits, margin_deg: float = MARGIN_DEG) -> tuple[np.ndarray, int]:
    """`condition_ref`, frame by frame in floats: the same joints moved, the same rotations to
    1e-12 (tests/test_stream_condition.py). Returns `rot` itself when nothing moves."""
    joints, _ = _lim_consts(lim, math.radians(margin_deg))  # the body limits' constants, widened
    out, n = rot, 0
    for f in range(rot.shape[0]):
        q = rot[f].tolist()
        # the test of ground_fast._limits, written out for the same reason (calls cost more than
        # the arithmetic); only the clip differs (no widening to the input's own pose here)
        for j, (aw, ax, ay, az), ball, (l0, l1, l2), (h0, h1, h2), (w_in, L0, L1, L2, H0, H1, H2) in joints:
            bw, bx, by, bz = q[j]
            w = aw * bw + ax * bx + ay * by + az * bz  # mean . q, the w of conj(mean) * q
            if w > ball or -w > ball:
                continue  # inside the inscribed ball, so inside the box
            x, y, z = aw * bx - ax * bw - ay * bz + az * by, aw * by + ax * bz - ay * bw - az * bx, \
                aw * bz - ax * by + ay * bx - az * bw
            if w < 0:
                w, x, y, z = -w, -x, -y, -z
            if w >= w_in and L0 <= x <= H0 and L1 <= y <= H1 and L2 <= z <= H2:
                continue  # inside the inner box, so inside the box
            sv = math.sqrt(x * x + y * y + z * z)
            k = 2.0 * math.atan2(sv, w) / sv if sv > 1e-12 else 2.0
            r0, r1, r2 = x * k, y * k, z * k
            c0, c1, c2 = min(max(r0, l0), h0), min(max(r1, l1), h1), min(max(r2, l2), h2)
            if c0 == r0 and c1 == r1 and c2 == r2:
                continue
            cw, cx, cy, cz = _mul((aw, ax, ay, az), _qexp((c0, c1, c2)))
            if cw * bw + cx * bx + cy * by + cz * bz < 0:  # the hemisphere the joint came in
                cw, cx, cy, cz = -cw, -cx, -cy, -cz
            if out is rot:
                out = np.array(rot, np.float64)
            out[f, j] = (cw, cx, cy, cz)
            n += 1
    return out, n


def condition_ref(rot: np.ndarray, lim: BodyLimits, margin_deg: float = MARGIN_DEG) -> tuple[np.ndarray, int]:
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
    q = qn.mul(lim.mean[1:][np.nonzero(moved)[1]], qexp(clipped[moved]))  # (n, 4) the moved joints only
    # in the hemisphere of the joint as it came, so the stream's sign chain does not see a jump
    out[:, 1:][moved] = qn.toward(q, rot[:, 1:][moved])
    return out, n


__all__ = ["MARGIN_DEG", "condition", "condition_ref"]
