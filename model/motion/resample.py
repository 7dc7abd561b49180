"""Frame-rate conversion: slerp for rotations, linear for positions.

The model runs at one fixed rate (MODEL_FPS); clips and live streams arrive at 24, 30, 60,
100, 120 Hz or with jittery timestamps. Everything here is pure (arrays in, arrays out) so
the streaming runtime can keep its own phase in an explicit state and call `interpolate`
on whatever window of input it holds.

Shapes: N source frames, M output frames, J joints (any trailing layout works: rotations are
(N, ..., 4), positions (N, ..., 3)).

Exactness: output frame k sits at source fractional index u_k = k * src_fps / dst_fps,
computed as (k * src) / dst so that integer ratios (60 -> 30, 120 -> 30) give exact integer
indices. A fractional part within 1e-9 of 0 copies the source frame bit for bit, so
30 -> 60 -> 30 returns the original frames exactly.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import torch

from .quat import quat_slerp

MODEL_FPS = 30.0  # the Bandai data's rate; the model runs at this rate
_SNAP = 1e-9  # fractional index this close to an integer is that integer


def nominal_fps(fps: float, rel_tol: float = 1e-4) -> float:
    """Snap a rate read from a rounded BVH Frame Time to the integer it means.

    Bandai files write `Frame Time: 0.0333333`, i.e. 30.00003 fps; treating that as 30
    keeps resampling exact and makes "is this already at the model rate" a plain compare.
    """
    r = round(fps)
    return float(r) if r > 0 and abs(fps - r) <= rel_tol * r else float(fps)


def num_output_frames(n_src: int, src_fps: float, dst_fps: float) -> int:
    """Output frames that fit within the source clip's span (no extrapolation)."""
    if n_src < 1:
        raise ValueError("resample: need at least one source frame")
    if src_fps <= 0 or dst_fps <= 0:
        raise ValueError(f"resample: rates must be > 0, got {src_fps} -> {dst_fps}")
    return int(math.floor((n_src - 1) * dst_fps / src_fps + _SNAP)) + 1


def _segments(u: np.ndarray, n_src: int) -> tuple[np.ndarray, np.ndarray]:
    """Fractional source indices (M,) -> left index i (M,) in [0, N-2] and weight alpha in [0, 1]."""
    u = np.clip(u, 0.0, n_src - 1.0)
    i = np.floor(u + _SNAP).astype(np.int64)
    alpha = u - i
    alpha[np.abs(alpha) < _SNAP] = 0.0
    # the last frame is reached as segment N-2 with alpha 1 so that i + 1 stays in range
    last = i >= n_src - 1
    i = np.minimum(i, max(n_src - 2, 0))
    alpha[last] = 1.0 if n_src > 1 else 0.0
    return i, alpha


def _blend(rot: np.ndarray, pos: np.ndarray | None, i: np.ndarray, alpha: np.ndarray):
    """Slerp rotations (N, ..., 4) and lerp positions (N, ..., 3) at segments (i, alpha) (M,)."""
    n = rot.shape[0]
    j = np.minimum(i + 1, n - 1)
    a = torch.from_numpy(np.ascontiguousarray(rot[i], dtype=np.float64))  # (M, ..., 4)
    b = torch.from_numpy(np.ascontiguousarray(rot[j], dtype=np.float64))
    w = torch.from_numpy(alpha).reshape(-1, *([1] * (a.dim() - 1)))  # (M, 1, ..., 1)
    q = quat_slerp(a, b, w).numpy()
    # alpha exactly 0 or 1 copies the source frame (slerp would renormalise it by ~1 ulp)
    at_a = (alpha == 0.0).reshape(-1, *([1] * (a.dim() - 1)))
    at_b = (alpha == 1.0).reshape(at_a.shape)
    q = np.where(at_a, rot[i], np.where(at_b, rot[j], q)).astype(rot.dtype, copy=False)
    p = None
    if pos is not None:
        wp = alpha.reshape(-1, *([1] * (pos.ndim - 1)))
        p64 = pos.astype(np.float64, copy=False)
        p = (p64[i] * (1.0 - wp) + p64[j] * wp).astype(pos.dtype, copy=False)
    return q, p


def resample_arrays(rot: np.ndarray, pos: np.ndarray | None, src_fps: float, dst_fps: float):
    """Uniform-rate rotations (N, ..., 4) and positions (N, ..., 3) -> the same at dst_fps.

    Output frame k is at time k / dst_fps; the output covers the source span (frames past the
    last source frame are not invented). Returns (rot (M, ..., 4), pos (M, ..., 3) or None).
    """
    n = rot.shape[0]
    m = num_output_frames(n, src_fps, dst_fps)
    if pos is not None and pos.shape[0] != n:
        raise ValueError(f"resample: {n} rotation frames but {pos.shape[0]} position frames")
    u = (np.arange(m, dtype=np.float64) * src_fps) / dst_fps  # (M,) source fractional index
    i, alpha = _segments(u, n)
    return _blend(rot, pos, i, alpha)


def resample_motion(m, fps: float):
    """A canonical `Motion` (rot (T, J, 4), root_pos (T, 3)) at a new rate.

    The source rate goes through `nominal_fps` (a file's rounded Frame Time means 30, not
    30.00003), so 30 -> 60 -> 30 is exact on real files.
    """
    rot, pos = resample_arrays(m.rot, m.root_pos, nominal_fps(m.fps), fps)
    return replace(m, rot=rot, root_pos=pos, fps=float(fps))


def resample_bvh(m, fps: float):
    """A `BvhMotion` (rotations (T, J, 4), positions (T, J, 3)) at a new rate, same skeleton.

    The source rate goes through `nominal_fps`, as in `resample_motion`.
    """
    rot, pos = resample_arrays(m.rotations, m.positions, nominal_fps(m.fps), fps)
    return replace(m, rotations=rot, positions=pos, frame_time=1.0 / float(fps))


def _check_times(t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] < 1:
        raise ValueError(f"interpolate: timestamps must be a non-empty 1-D array, got shape {t.shape}")
    if not np.isfinite(t).all():
        k = int(np.argmin(np.isfinite(t)))
        raise ValueError(f"interpolate: timestamp {k} is {t[k]} (must be finite)")
    dec = np.nonzero(np.diff(t) < 0)[0]
    if dec.size:
        k = int(dec[0]) + 1
        raise ValueError(f"interpolate: timestamps must not decrease; t[{k}] = {t[k]:.6f} < "
                         f"t[{k - 1}] = {t[k - 1]:.6f}")
    return t


def interpolate(t_src: np.ndarray, rot: np.ndarray, pos: np.ndarray | None, t_dst: np.ndarray):
    """Sample a pose track with timestamps t_src (N,) at times t_dst (M,).

    rot (N, ..., 4) unit quaternions (slerp), pos (N, ..., 3) or None (linear). t_src must not
    decrease; repeated timestamps (a live source sending two frames with one clock tick) take
    the later frame. Times before t_src[0] / after t_src[-1] hold the end frames: the caller
    (the stream's resampler state) decides how far ahead it may sample.
    Returns (rot (M, ..., 4), pos (M, ..., 3) or None) in the input dtypes.
    """
    t = _check_times(t_src)
    td = np.asarray(t_dst, dtype=np.float64).reshape(-1)
    n = t.shape[0]
    if rot.shape[0] != n or (pos is not None and pos.shape[0] != n):
        raise ValueError(f"interpolate: {n} timestamps, {rot.shape[0]} rotation frames, "
                         f"{None if pos is None else pos.shape[0]} position frames")
    if n == 1:
        zero = np.zeros(td.shape[0], np.int64)
        return _blend(rot, pos, zero, np.zeros(td.shape[0]))
    # left index: the last source sample at or before the target (side="right" makes a
    # repeated timestamp resolve to its later frame)
    i = np.clip(np.searchsorted(t, td, side="right") - 1, 0, n - 2)
    dt = t[i + 1] - t[i]
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.where(dt > 0, (td - t[i]) / np.where(dt > 0, dt, 1.0), 1.0)
    alpha = np.clip(alpha, 0.0, 1.0)
    alpha[np.abs(alpha) < _SNAP] = 0.0
    alpha[np.abs(alpha - 1.0) < _SNAP] = 1.0
    return _blend(rot, pos, i, alpha)


def grid_times(t_start: float, t_end: float, fps: float) -> np.ndarray:
    """Fixed-rate times t_start + k / fps that do not pass t_end (+1e-9 s slack). (M,)"""
    if fps <= 0:
        raise ValueError(f"grid_times: fps must be > 0, got {fps}")
    m = int(math.floor((t_end - t_start) * fps + 1e-9)) + 1 if t_end >= t_start else 0
    return t_start + np.arange(m, dtype=np.float64) / fps


def resample_timestamps(t_src: np.ndarray, rot: np.ndarray, pos: np.ndarray | None, fps: float,
                        t_start: float | None = None):
    """Irregular timestamps (N,) -> a fixed-rate track from t_start (default t_src[0]).

    Returns (t (M,), rot (M, ..., 4), pos (M, ..., 3) or None).
    """
    t = _check_times(t_src)
    t0 = float(t[0]) if t_start is None else float(t_start)
    td = grid_times(t0, float(t[-1]), fps)
    r, p = interpolate(t, rot, pos, td)
    return td, r, p


__all__ = [
    "MODEL_FPS", "nominal_fps", "num_output_frames", "resample_arrays", "resample_motion",
    "resample_bvh", "interpolate", "grid_times", "resample_timestamps",
]
