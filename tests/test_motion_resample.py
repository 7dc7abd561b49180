"""Resampling: exact integer-ratio round trips, other rates against a per-frame reference twin,
irregular timestamps, and slerp itself."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.quat import quat_angle, quat_from_axis_angle, quat_mul, quat_normalize, quat_slerp
from umsd_live.model.motion.resample import (grid_times, interpolate, nominal_fps, num_output_frames,
                                   resample_arrays, resample_bvh, resample_motion, resample_timestamps)
from umsd_live.model.motion.skeleton import canonical_from_bvh

from floats import assert_close_ulps, assert_same_bits


def _slerp_ref(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Reference twin, one quaternion at a time: q(s) = a * exp(s * log(a^-1 b)), shorter arc."""
    if np.dot(a, b) < 0:
        b = -b
    aw, av = a[0], -a[1:]
    rel = np.array([aw * b[0] - av @ b[1:], *(aw * b[1:] + b[0] * av + np.cross(av, b[1:]))])
    ang = 2 * math.atan2(np.linalg.norm(rel[1:]), rel[0])
    if ang < 1e-12:
        return a.copy()
    axis = rel[1:] / np.linalg.norm(rel[1:])
    h = 0.5 * s * ang
    step = np.array([math.cos(h), *(math.sin(h) * axis)])
    w, v = a[0], a[1:]
    return np.array([w * step[0] - v @ step[1:], *(w * step[1:] + step[0] * v + np.cross(v, step[1:]))])


def _resample_ref(rot, pos, t_src, t_dst):
    """Reference twin of `interpolate`: a plain loop, scalar slerp, np.interp for positions."""
    out_r = np.zeros((len(t_dst),) + rot.shape[1:])
    for k, t in enumerate(t_dst):
        t = min(max(t, t_src[0]), t_src[-1])
        i = min(int(np.searchsorted(t_src, t, side="right")) - 1, len(t_src) - 2)
        s = (t - t_src[i]) / (t_src[i + 1] - t_src[i])
        for j in range(rot.shape[1]):
            out_r[k, j] = _slerp_ref(rot[i, j], rot[i + 1, j], s)
    out_p = np.stack([np.interp(t_dst, t_src, pos[:, d]) for d in range(pos.shape[1])], -1)
    return out_r, out_p


def _qdiff(a, b) -> float:
    return float(np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1)).max())


@pytest.fixture(scope="module")
def walk(bandai_d1):
    return canonical_from_bvh(read_bvh(bandai_d1 / "dataset-1_walk_happy_001.bvh"))


def test_nominal_fps():
    assert nominal_fps(1 / 0.0333333) == 30.0 and nominal_fps(1 / 0.01) == 100.0
    assert nominal_fps(29.97) == 29.97 and nominal_fps(1 / 0.041667) == 24.0


def test_30_60_30_is_exact(walk):
    m60 = resample_motion(walk, 60)
    assert m60.num_frames == 2 * walk.num_frames - 1 and m60.fps == 60.0
    # rotations: copied bits (alpha 0 or 1 copies the source frame); positions: exact values,
    # since p * (1 - 0) + q * 0 is p in IEEE arithmetic on every CPU (0 ulps of tolerance)
    assert_same_bits(m60.rot[::2], walk.rot)
    assert_close_ulps(m60.root_pos[::2], walk.root_pos, 0)
    back = resample_motion(m60, 30)
    assert back.num_frames == walk.num_frames
    assert_same_bits(back.rot, walk.rot)
    assert_close_ulps(back.root_pos, walk.root_pos, 0)
    # the in-between frames are the slerp / lerp midpoints
    mid = np.array([[_slerp_ref(walk.rot[t, j], walk.rot[t + 1, j], 0.5) for j in range(21)]
                    for t in range(0, walk.num_frames - 1, 17)])
    assert _qdiff(m60.rot[1::34], mid) < 1e-12
    assert np.allclose(m60.root_pos[1::2], 0.5 * (walk.root_pos[:-1] + walk.root_pos[1:]), atol=1e-12)


def test_30_to_120_and_bvh(bandai_d2):
    b = read_bvh(bandai_d2 / "dataset-2_wave-left-hand_elderly_002.bvh")
    b120 = resample_bvh(b, 120)
    assert b120.num_frames == 4 * (b.num_frames - 1) + 1 and abs(b120.fps - 120) < 1e-9
    assert_same_bits(b120.rotations[::4], b.rotations)  # as above: copied rotations, exact positions
    assert_close_ulps(b120.positions[::4], b.positions, 0)
    back = resample_bvh(b120, 30)
    assert_same_bits(back.rotations, b.rotations)
    assert_close_ulps(back.positions, b.positions, 0)
    t30 = np.arange(b.num_frames) / 30.0
    t120 = np.arange(b120.num_frames) / 120.0
    sel = slice(1, None, 7)
    ref_r, ref_p = _resample_ref(b.rotations, b.positions[:, 0], t30, t120[sel])
    assert _qdiff(b120.rotations[sel], ref_r) < 1e-9
    assert np.abs(b120.positions[sel, 0] - ref_p).max() < 1e-9


def test_100hz_file_to_30_and_back(other_skeletons):
    """A real 100 Hz 19-joint clip: 100 -> 30 keeps every 10th source frame exactly."""
    b = read_bvh(other_skeletons / "mt19_run_fast.bvh")
    assert b.fps == 100.0
    b30 = resample_bvh(b, 30)
    assert b30.num_frames == num_output_frames(b.num_frames, 100, 30) == (b.num_frames - 1) * 3 // 10 + 1
    assert_same_bits(b30.rotations[::3], b.rotations[::10][: len(b30.rotations[::3])])  # copied frames
    t100 = np.arange(b.num_frames) / 100.0
    t30 = np.arange(b30.num_frames) / 30.0
    ref_r, ref_p = _resample_ref(b.rotations, b.positions[:, 0], t100, t30)
    assert _qdiff(b30.rotations, ref_r) < 1e-9 and np.abs(b30.positions[:, 0] - ref_p).max() < 1e-9
    b100 = resample_bvh(b30, 100)  # not lossless, but close on a 100 Hz capture
    n = min(b100.num_frames, b.num_frames)
    err = quat_angle(torch.from_numpy(b100.rotations[:n]), torch.from_numpy(b.rotations[:n]))
    assert float(err.mean()) < math.radians(1.0)


def test_float32_in_float32_out(walk):
    r, p = resample_arrays(walk.rot.astype(np.float32), walk.root_pos.astype(np.float32), 30, 60)
    assert r.dtype == np.float32 and p.dtype == np.float32
    assert_same_bits(r[::2], walk.rot.astype(np.float32))  # copied bits: the source frames


def test_irregular_timestamps(walk):
    rng = np.random.default_rng(0)
    n = 60
    t = np.cumsum(rng.uniform(0.004, 0.03, n))  # jittery live input, 33-250 Hz
    rot, pos = walk.rot[:n], walk.root_pos[:n]
    td, r, p = resample_timestamps(t, rot, pos, 30.0)
    assert np.allclose(np.diff(td), 1 / 30) and td[0] == t[0] and td[-1] <= t[-1] + 1e-9
    ref_r, ref_p = _resample_ref(rot, pos, t, td)
    assert _qdiff(r, ref_r) < 1e-9 and np.abs(p - ref_p).max() < 1e-9
    # sampling at the source times returns the source frames exactly
    r2, p2 = interpolate(t, rot, pos, t)
    assert_same_bits(r2, rot)  # copied
    assert_close_ulps(p2, pos, 0)  # exact: p * (1 - 0) + q * 0
    # outside the span: hold the end frames
    r3, p3 = interpolate(t, rot, pos, np.array([t[0] - 1.0, t[-1] + 1.0]))
    assert_same_bits(r3[0], rot[0])
    assert_same_bits(r3[1], rot[-1])
    assert_close_ulps(p3[1], pos[-1], 0)


def test_interpolate_edge_cases(walk):
    rot, pos = walk.rot[:4], walk.root_pos[:4]
    t = np.array([0.0, 0.1, 0.1, 0.2])  # a repeated timestamp takes the later frame
    r, p = interpolate(t, rot, pos, np.array([0.1, 0.15]))
    assert_same_bits(r[0], rot[2])  # copied
    assert np.allclose(p[1], 0.5 * (pos[2] + pos[3]))
    r1, p1 = interpolate(np.array([5.0]), rot[:1], pos[:1], np.array([0.0, 5.0, 9.0]))
    assert_same_bits(r1, np.repeat(rot[:1], 3, 0))  # copied: one frame, held
    r0, p0 = interpolate(t, rot, None, np.array([0.05]))
    assert p0 is None and r0.shape == (1, 21, 4)
    with pytest.raises(ValueError, match=r"must not decrease; t\[2\]"):
        interpolate(np.array([0.0, 0.2, 0.1]), rot[:3], pos[:3], np.array([0.0]))
    with pytest.raises(ValueError, match="timestamp 1 is nan"):
        interpolate(np.array([0.0, np.nan]), rot[:2], pos[:2], np.array([0.0]))
    with pytest.raises(ValueError, match="3 timestamps, 4 rotation frames"):
        interpolate(t[:3], rot, pos, np.array([0.0]))
    assert len(grid_times(0.0, 1.0, 30)) == 31 and len(grid_times(1.0, 0.0, 30)) == 0


def test_slerp_properties():
    g = torch.Generator().manual_seed(0)
    a = quat_normalize(torch.randn(50, 4, dtype=torch.float64, generator=g))
    axis = torch.nn.functional.normalize(torch.randn(50, 3, dtype=torch.float64, generator=g), dim=-1)
    ang = torch.rand(50, dtype=torch.float64, generator=g) * 3.0  # up to ~172 degrees
    b = quat_mul(a, quat_from_axis_angle(axis, ang))
    for s in (0.0, 0.25, 0.5, 0.9, 1.0):
        q = quat_slerp(a, b, torch.full((50,), s, dtype=torch.float64))
        # constant angular speed along one great arc
        assert torch.allclose(quat_angle(a, q), s * ang, atol=1e-7)
        assert torch.allclose(quat_angle(q, b), (1 - s) * ang, atol=1e-7)
        ref = np.array([_slerp_ref(a[i].numpy(), b[i].numpy(), s) for i in range(50)])
        assert _qdiff(q.numpy(), ref) < 1e-9
    # the shorter arc: -b is the same rotation, the path must not go the long way round
    q = quat_slerp(a, -b, torch.full((50,), 0.5, dtype=torch.float64))
    assert torch.allclose(quat_angle(a, q), 0.5 * ang, atol=1e-7)
    # nearly identical quaternions (the small-angle branch) stay unit and in between
    c = quat_normalize(a + 1e-9)
    q = quat_slerp(a, c, torch.full((50,), 0.5, dtype=torch.float64))
    assert torch.allclose(q.norm(dim=-1), torch.ones(50, dtype=torch.float64))
