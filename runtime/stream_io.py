"""Stateful pieces around the model in a live stream, each with an explicit state object.

- `GridResampler`: input frames at any rate or with jittery timestamps -> frames on the
  model's fixed grid (slerp rotations, lerp positions). A regular input whose rate is a
  multiple of the model rate lands exactly on grid points, so it adds no waiting.
- `encode_frames`: canonical frames -> the model's per-frame feature vector:
  `features.encode` (its reference twin) continued across calls. Identical to encoding the whole clip for every
  frame but the first (which has no predecessor, so its velocity and yaw rate are 0 instead
  of copied from frame 1).
- `OffsetUpsampler`: styled grid frames -> output at the input's timestamps. The style is
  carried as a per-joint rotation offset (styled = offset * input) interpolated between grid
  frames and applied to every input frame, so the input's own detail between grid points
  survives and output leaves at the input's rate.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from umsd_live.model.motion import quat_np as qn
from umsd_live.model.motion.features import D_MOTION, HEMISPHERE
from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion.resample import MODEL_FPS

ON_GRID_TOL = 1e-3  # s; an input frame this close to a grid time is taken as on the grid


@dataclass(frozen=True)
class ResampleState:
    prev_t: float | None = None
    prev_rot: np.ndarray | None = None  # (J, 4)
    prev_root: np.ndarray | None = None  # (3,)
    next_t: float | None = None  # next grid time to emit
    dropped: int = 0  # non-increasing timestamps dropped
    resyncs: int = 0  # gaps after which the grid restarted


class GridResampler:
    """Input timestamps -> the model grid of period 1/fps (stateless object; state passed in)."""

    def __init__(self, fps: float, max_gap_s: float = 0.5):
        self.period = 1.0 / fps
        self.max_gap_s = max_gap_s  # longer silences restart the grid instead of interpolating

    def step(self, frames: PoseFrames, st: ResampleState) -> tuple[PoseFrames, ResampleState]:
        """-> the grid frames these inputs complete and a new state (st is not changed)."""
        prev_t, prev_rot, prev_root, next_t = st.prev_t, st.prev_rot, st.prev_root, st.next_t
        dropped, resyncs = st.dropped, st.resyncs
        out_t, out_r, out_p = [], [], []
        for i in range(len(frames)):
            t = float(frames.t[i])
            r = frames.rot[i].astype(np.float64)
            p = frames.root_pos[i].astype(np.float64)
            if prev_t is not None and t <= prev_t:
                dropped += 1
                continue
            if prev_t is None or t - prev_t > self.max_gap_s:
                if prev_t is not None:
                    resyncs += 1
                next_t = t
                prev_t, prev_rot, prev_root = t, r, p
            while next_t <= t + ON_GRID_TOL:
                g = next_t
                if abs(g - t) <= ON_GRID_TOL:
                    gr, gp = r, p
                else:
                    a = (g - prev_t) / (t - prev_t)
                    gr = qn.slerp(prev_rot, r, a)
                    gp = (1 - a) * prev_root + a * p
                out_t.append(g)
                out_r.append(gr)
                out_p.append(gp)
                next_t = g + self.period
            prev_t, prev_rot, prev_root = t, r, p
        return PoseFrames.from_lists(out_t, out_r, out_p), ResampleState(prev_t, prev_rot, prev_root, next_t,
                                                                          dropped, resyncs)


@dataclass(frozen=True)
class EncoderState:
    prev_rot: np.ndarray | None = None  # (J, 4) last grid frame as received (world Hips)
    prev_pos: np.ndarray | None = None  # (3,)
    prev_enc: np.ndarray | None = None  # (J, 4) its encoded (heading-free, sign-continuous) rotations
    prev_yaw: float = 0.0  # its heading (rad)


def encode_frames(frames: PoseFrames, st: EncoderState) -> tuple[np.ndarray, np.ndarray, EncoderState]:
    """Grid frames (N) -> features (N, D_MOTION) float32 and world yaw (N,) float64.

    `features.encode` (the reference; tests/test_stream_engine.py compares them) continued
    across calls, in NumPy (see model/motion/quat_np.py for why): backward differences and
    the quaternion signs continue from the previous call's last frame (the stream's first
    frame's go toward features.HEMISPHERE); the stream's first frame is its own predecessor
    (zero velocity and yaw rate).
    """
    n = len(frames)
    if n == 0:
        return np.zeros((0, D_MOTION), np.float32), np.zeros(0), st
    rot = frames.rot.astype(np.float64)  # (N, J, 4)
    pos = frames.root_pos.astype(np.float64)  # (N, 3)
    first = st.prev_rot is None
    prev_pos = pos[:1] if first else st.prev_pos[None]
    prev_yaw = None if first else st.prev_yaw
    yaw = qn.heading_angle(rot[:, 0])  # (N,)
    yq = qn.yaw_quat(yaw)  # (N, 4)
    enc = rot.copy()
    enc[:, 0] = qn.mul(qn.conj(yq), rot[:, 0])
    ref = HEMISPHERE if st.prev_enc is None else st.prev_enc  # the stream's first frame: the data's signs
    for k in range(n):  # sign chain: each frame in the hemisphere of the previous encoded frame
        enc[k] = qn.toward(enc[k], ref)
        ref = enc[k]
    yaws_prev = np.concatenate(([yaw[0] if first else prev_yaw], yaw[:-1]))  # (N,)
    d = pos - np.concatenate((prev_pos, pos[:-1]))  # (N, 3) backward differences
    # ground velocity in the previous frame's heading: the rotation by -yaw about +Y written out
    # (== quat_rotate(conj(yaw_quat(yaw_prev)), d) with d_y = 0; fewer NumPy calls per frame)
    c, s = np.cos(yaws_prev), np.sin(yaws_prev)
    root = np.empty((n, 4))  # [vx, vz, yaw rate, height]
    root[:, 0] = c * d[:, 0] - s * d[:, 2]
    root[:, 1] = s * d[:, 0] + c * d[:, 2]
    root[:, 2] = np.remainder(yaw - yaws_prev + np.pi, 2 * np.pi) - np.pi
    root[:, 3] = pos[:, 1]
    feats = np.concatenate([enc.reshape(n, -1), root], -1).astype(np.float32)
    return feats, yaw, EncoderState(rot[-1], pos[-1], enc[-1], float(yaw[-1]))


@dataclass(frozen=True)
class UpsampleState:
    pending: tuple = ()  # input frames waiting: (t, rot (J,4), root (3,))
    grid: tuple = ()  # styled grid frames kept: (t, offset (J,4), dh)


def styled_offsets(inp_rot: np.ndarray, out_rot: np.ndarray) -> np.ndarray:
    """Per-joint offset o with out = o * inp: (N, J, 4) x 2 -> (N, J, 4) float64."""
    return qn.mul(out_rot, qn.conj(inp_rot))  # conj promotes to float64; mul computes in float64


class OffsetUpsampler:
    """Styled grid frames back to the input's own timestamps.

    Input frames are queued; each is released once the styled grid frames around it exist
    (the one at or before it and the one after), with the offset slerped between them.
    `hold=True` releases each frame as soon as one styled grid frame at or before it exists
    (lower latency; the style lags by up to one grid step).
    """

    def __init__(self, hold: bool = False):
        self.hold = hold

    def step(self, inputs: PoseFrames, grid_t: np.ndarray, grid_off: np.ndarray, grid_dh: np.ndarray,
             st: UpsampleState, final: bool = False) -> tuple[PoseFrames, UpsampleState]:
        """final=True (end of stream): frames after the last styled grid frame keep its offset.
        -> the released frames and a new state (st is not changed)."""
        pending = list(st.pending)
        pending.extend((float(inputs.t[i]), inputs.rot[i], inputs.root_pos[i]) for i in range(len(inputs)))
        grid = list(st.grid)
        grid.extend((float(grid_t[k]), np.asarray(grid_off[k], np.float64), float(grid_dh[k]))
                    for k in range(len(grid_t)))
        out_t, out_r, out_p = [], [], []
        j = 0  # pending[:j] released
        while j < len(pending) and grid:
            t, r, p = pending[j]
            before, after = [], []
            for g in grid:  # grid times increase: split once
                (before if g[0] <= t + ON_GRID_TOL else after).append(g)
            if before and (abs(before[-1][0] - t) <= ON_GRID_TOL or self.hold or (final and not after)):
                off, dh = before[-1][1], before[-1][2]
            elif before and after:
                g0, g1 = before[-1], after[0]
                a = (t - g0[0]) / (g1[0] - g0[0])
                off = qn.slerp(g0[1], g1[1], a)
                dh = (1 - a) * g0[2] + a * g1[2]
            elif not before and after:
                off, dh = after[0][1], after[0][2]  # input older than any styled frame
            else:
                break  # wait for the next styled grid frame
            rr = qn.mul(off, r)
            pp = p.astype(np.float64)  # a copy
            pp[1] += dh
            out_t.append(t)
            out_r.append(rr)
            out_p.append(pp)
            j += 1
            if before:  # grid frames older than the left end are no longer needed
                grid = [g for g in grid if g[0] >= before[-1][0]]
        return PoseFrames.from_lists(out_t, out_r, out_p), UpsampleState(tuple(pending[j:]), tuple(grid))
