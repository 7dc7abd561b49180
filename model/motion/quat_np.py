"""NumPy float64 twins of the quaternion helpers in quat.py / skeleton.py, for the stream's hot path.

Why: the live stream handles one or two frames per call; on arrays that small each torch op
costs ~5-10 us of dispatch while the same NumPy expression costs ~1 us, and the per-frame
code around the model (encode, offsets, smoothing, upsampling) is dozens of such ops.
Same conventions as quat.py (w, x, y, z; batched over leading dims); tests/test_motion_quat_np.py
checks each against its torch reference on random input.
"""
from __future__ import annotations

import numpy as np

from .skeleton import LEFT_HIP, OFFSETS, RIGHT_HIP

_ACROSS = (OFFSETS[LEFT_HIP] - OFFSETS[RIGHT_HIP]).astype(np.float64)  # (3,) hips' left axis at rest


# Hamilton product as a matrix: a*b = L(a) @ b with L(a)[i, j] = SIGN[i, j] * a[IDX[i, j]]
_MUL_IDX = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
_MUL_SIGN = np.array([[1.0, -1.0, -1.0, -1.0], [1.0, 1.0, -1.0, 1.0], [1.0, 1.0, 1.0, -1.0], [1.0, -1.0, 1.0, 1.0]])


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a*b: (..., 4) x (..., 4) -> (..., 4). Three NumPy calls (gather, sign,
    batched 4x4 matmul) instead of ~40 component-wise ones: ~4x faster on one frame."""
    return np.matmul(np.asarray(a, np.float64)[..., _MUL_IDX] * _MUL_SIGN, np.asarray(b, np.float64)[..., None])[..., 0]


def conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def normalize(q: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    # sqrt of the summed squares: np.linalg.norm costs ~4x more on one frame's (J, 4)
    return q / np.maximum(np.sqrt((q * q).sum(-1, keepdims=True)), eps)


# cross product as a matrix: u x v = [u]x @ v with [u]x[i, j] = SIGN[i, j] * u[IDX[i, j]] (zero diagonal)
_CROSS_IDX = np.array([[0, 2, 1], [2, 0, 0], [1, 0, 0]])
_CROSS_SIGN = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4): v + 2 (w (u x v) + u x (u x v))."""
    q = np.asarray(q, np.float64)
    ux = q[..., 1:][..., _CROSS_IDX] * _CROSS_SIGN  # (..., 3, 3)
    uv = np.matmul(ux, np.asarray(v, np.float64)[..., None])  # (..., 3, 1)
    return v + 2.0 * (q[..., :1] * uv[..., 0] + np.matmul(ux, uv)[..., 0])


def toward(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """q or -q (the same rotation), whichever lies in ref's hemisphere; broadcasts over (..., 4)."""
    return np.where((q * ref).sum(-1, keepdims=True) < 0, -q, q)


def slerp(a: np.ndarray, b: np.ndarray, t) -> np.ndarray:
    """Shorter-arc spherical interpolation a->b; t a scalar or broadcastable to (..., 1)."""
    t = np.asarray(t, np.float64)
    if t.ndim and t.shape[-1] != 1:
        t = t[..., None]
    d = (a * b).sum(-1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.minimum(np.abs(d), 1.0)
    theta = np.arccos(d)
    sin_t = np.sin(theta)
    small = sin_t < 1e-6
    safe = np.maximum(sin_t, 1e-12)
    wa = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    wb = np.where(small, t, np.sin(t * theta) / safe)
    return normalize(wa * a + wb * b)


def yaw_quat(angle: np.ndarray) -> np.ndarray:
    """Rotation about +Y by `angle` radians (...) -> (..., 4)."""
    h = 0.5 * np.asarray(angle, np.float64)
    out = np.zeros((*h.shape, 4))
    out[..., 0] = np.cos(h)
    out[..., 2] = np.sin(h)
    return out


def heading_angle(hips_rot: np.ndarray) -> np.ndarray:
    """skeleton.heading_angle: facing yaw of Hips world rotations (..., 4) -> (...)."""
    a = rotate(hips_rot, _ACROSS)
    return np.arctan2(-a[..., 2], a[..., 0])


__all__ = ["mul", "conj", "normalize", "rotate", "slerp", "yaw_quat", "heading_angle"]
