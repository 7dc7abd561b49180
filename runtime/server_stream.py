"""One avatar inside `umsd live`: its source, stylizer state, staleness and statistics.

Timeline: the stylizer sees `t' = t - shift`, starting at 0 for the stream's first frame (the
runtime clock is seconds since boot; a model that works in float32 would lose milliseconds
there). While the input flows, shift is constant; when
an input stops, the stream holds its last pose and is marked stale; when it resumes, shift
grows by the gap so the stylizer's timeline continues one frame after its last frame (a
resampler never sees a multi-second hole), and the first `resume_frames` published frames
crossfade from the held pose to the new one, so there is no jump on the wire.

Output -> input matching: a stylizer may delay frames (lookahead) and returns frames at the
input's timestamps, so each output frame is matched to the input frame with the same t'
(kept in a short history) for its ingest time and for the viewer's input skeleton.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch

from umsd_live.adapters.base import OutFrame, Source, now, wall
from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion.quat import quat_slerp
from umsd_live.model.motion.skeleton import NUM_JOINTS

HISTORY_S = 4.0
_NO_T = np.zeros(0)  # shared, read-only: an empty history


@dataclass(frozen=True)
class TimelineState:
    """One avatar's timeline (frozen; the stage functions below return new ones): the shift onto
    the stylizer's clock, the input-rate estimate, the history that matches output frames to
    their inputs, the held pose and the resume crossfade."""

    fps: float  # estimated input rate
    shift: float = 0.0  # stylizer time t' = t - shift
    last_in_t: float | None = None  # runtime clock of the newest input frame (unshifted)
    last_in_shifted: float | None = None
    stale: bool = False
    last_hold_pub: float = 0.0  # runtime clock of the last held frame published
    held: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None  # rot, root, in_rot, in_root
    resume_from: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
    resume_left: int = 0
    resume_total: int = 0
    hist_t: np.ndarray = field(default_factory=lambda: _NO_T)  # (H,) shifted t, never written in place
    hist: tuple = ()  # (H,) of (ingest time, rot (J, 4), root (3,))


@dataclass(frozen=True)
class AvatarState:
    """Everything one avatar carries from tick to tick: the stylizer's stream state (its own
    type: StreamState, the pool's RemoteState handle, PassThroughState) and the timeline."""

    stream: Any
    timeline: TimelineState


def timeline_take(tl: TimelineState, fr: PoseFrames, resume_s: float) -> tuple[PoseFrames, TimelineState]:
    """The waiting input (runtime clock) -> the same frames on the stylizer's timeline (handles
    resume after a gap), and the new timeline."""
    # ingest = the frame's arrival (live sources) or due time (clocked ones: when a live source
    # would have delivered it), so a late loop shows as latency (issue 19, 12: stamping the
    # hand-over instead hid the time a frame waited for a late tick)
    ingest = fr.t
    fps, shift, stale = tl.fps, tl.shift, tl.stale
    resume_from, resume_left, resume_total = tl.resume_from, tl.resume_left, tl.resume_total
    if len(fr) > 1:
        dts = np.diff(fr.t)
        dts = dts[dts > 0]
        if dts.size:
            fps = 0.8 * fps + 0.2 * float(np.clip(1.0 / np.median(dts), 1.0, 240.0))
    elif tl.last_in_t is not None and not stale:
        dt = fr.t[0] - tl.last_in_t
        if dt > 0:
            fps = 0.9 * fps + 0.1 * float(np.clip(1.0 / dt, 1.0, 240.0))
    if tl.last_in_shifted is None:  # the stylizer's timeline starts at 0 (float32-safe)
        shift = float(fr.t[0])
    if stale and tl.last_in_shifted is not None:
        # continue the stylizer's timeline one frame after the last frame it saw
        shift = fr.t[0] - (tl.last_in_shifted + 1.0 / max(fps, 1.0))
        stale = False
        if tl.held is not None:
            resume_from = tl.held
            resume_total = resume_left = max(2, int(round(resume_s * fps)))
    ts = fr.t - shift
    if tl.last_in_shifted is not None:  # never let the stylizer's timeline go backwards
        ts = np.maximum(ts, tl.last_in_shifted + 1e-6 * np.arange(1, len(ts) + 1))
    hist_t = np.concatenate((tl.hist_t, np.asarray(ts, np.float64)))
    hist = tl.hist + tuple((float(ingest[k]), fr.rot[k], fr.root_pos[k]) for k in range(len(fr)))
    old = hist_t < ts[-1] - HISTORY_S  # drop the leading entries older than HISTORY_S
    if old[0]:
        i = int(np.argmin(old)) if not old.all() else len(old)
        hist_t, hist = hist_t[i:], hist[i:]
    return PoseFrames(ts, fr.rot, fr.root_pos), replace(
        tl, fps=fps, shift=shift, stale=stale, resume_from=resume_from, resume_left=resume_left,
        resume_total=resume_total, hist_t=hist_t, hist=hist, last_in_t=float(fr.t[-1]),
        last_in_shifted=float(ts[-1]))


def _match(tl: TimelineState, t_shifted: float):
    if not len(tl.hist_t):
        return None
    i = int(np.searchsorted(tl.hist_t, t_shifted - 1e-9))
    return tl.hist[min(i, len(tl.hist) - 1)]


def timeline_finish(tl: TimelineState, out: PoseFrames) -> tuple[list, TimelineState]:
    """Stylizer output (stylizer timeline) -> per published frame (k, ingest time, rot, root,
    in_rot, in_root), the resume crossfade applied, and the new timeline (its held pose the last)."""
    res = []
    left = tl.resume_left
    for k in range(len(out)):
        m = _match(tl, float(out.t[k]))
        if m is None:
            continue
        t_in, in_rot, in_root = m
        rot, root = out.rot[k].astype(np.float32), out.root_pos[k].astype(np.float32)
        if left > 0 and tl.resume_from is not None:
            w = 1.0 - (left - 1) / tl.resume_total  # reaches 1 on the last one
            hr, hp, hir, hip = tl.resume_from
            rot, root = _blend(hr, hp, rot, root, w)
            in_rot, in_root = _blend(hir, hip, in_rot, in_root, w)
            left -= 1
        res.append((k, t_in, rot, root, np.asarray(in_rot, np.float32), np.asarray(in_root, np.float32)))
    if not res:
        return res, (tl if left == tl.resume_left else replace(tl, resume_left=left))
    return res, replace(tl, resume_left=left, held=res[-1][2:])


def timeline_check_stale(tl: TimelineState, t_now: float, stale_after_s: float, hold_hz: float,
                         waiting: bool) -> tuple[bool, bool, TimelineState]:
    """-> (went stale now, publish the held pose now, new timeline). Stale after
    `stale_after_s` without input (at least 3 frame periods); then the held pose every 1/hold_hz s."""
    if tl.last_in_t is None or tl.held is None or waiting:
        return False, False, tl
    timeout = max(stale_after_s, 3.0 / max(tl.fps, 1.0))
    went = not tl.stale and t_now - tl.last_in_t > timeout
    if went:
        tl = replace(tl, stale=True)
    if not tl.stale or t_now - tl.last_hold_pub < 1.0 / hold_hz:
        return went, False, tl
    return went, True, replace(tl, last_hold_pub=t_now)


def timeline_skip(tl: TimelineState, gap: float) -> TimelineState:
    """The stylizer's timeline skips `gap` seconds of input (frames superseded by newer ones)."""
    return replace(tl, shift=tl.shift + gap)


@dataclass
class StreamStats:
    frames_in: int = 0
    frames_out: int = 0
    held_out: int = 0
    dropped: int = 0  # inbox overflow (the stylizer fell behind)
    stale_events: int = 0
    latencies_ms: deque = field(default_factory=lambda: deque(maxlen=20000))  # whole run (bounded)
    period_ms: list = field(default_factory=list)  # since the last stats print
    period_in: int = 0
    period_out: int = 0

    def summary(self, values) -> dict:
        if len(values) == 0:
            return {"median_ms": None, "p99_ms": None, "n": 0}
        a = np.asarray(values, np.float64)
        return {"median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)), "n": int(a.size)}


class AvatarStream:
    """The I/O side of one avatar: its source, its inbox, sequence number and statistics, and the
    one reference to its `AvatarState` (replaced by each stage, never changed in place)."""

    def __init__(self, name: str, source: Source, spec: str, state, style: str, strength: float = 1.0,
                 stale_after_s: float = 0.5, resume_s: float = 0.2, max_inbox_s: float = 1.0) -> None:
        self.name, self.source, self.spec = name, source, spec
        self.avatar = AvatarState(state, TimelineState(fps=float(source.fps_hint)))
        self.style, self.strength = style, strength
        self.stale_after_s, self.resume_s, self.max_inbox_s = stale_after_s, resume_s, max_inbox_s
        self.inbox: list[tuple[PoseFrames, float]] = []  # (frames, ingest time)
        self.stats = StreamStats()
        self.seq = 0
        self.task = None  # the source reader task (owned by the server)
        self.closed = False
        self.last_error = ""

    # -- the state, read-only views of the timeline ------------------------------------------
    @property
    def state(self):
        """The stylizer's stream state."""
        return self.avatar.stream

    @state.setter
    def state(self, st) -> None:
        self.avatar = replace(self.avatar, stream=st)

    @property
    def timeline(self) -> TimelineState:
        return self.avatar.timeline

    def _set_timeline(self, tl: TimelineState) -> None:
        if tl is not self.avatar.timeline:
            self.avatar = replace(self.avatar, timeline=tl)

    fps = property(lambda self: self.avatar.timeline.fps)
    stale = property(lambda self: self.avatar.timeline.stale)
    shift = property(lambda self: self.avatar.timeline.shift)
    held = property(lambda self: self.avatar.timeline.held)
    last_in_t = property(lambda self: self.avatar.timeline.last_in_t)
    last_in_shifted = property(lambda self: self.avatar.timeline.last_in_shifted)

    def skip(self, gap: float) -> None:
        """The stylizer's timeline skips `gap` seconds (runtime/server.py `_supersede`)."""
        self._set_timeline(timeline_skip(self.timeline, gap))

    # -- input ----------------------------------------------------------------------------
    def push(self, frames: PoseFrames) -> None:
        """Called by the source task; bounded so a stalled stylizer sheds the oldest frames."""
        self.inbox.append((frames, now()))
        self.stats.frames_in += len(frames)
        self.stats.period_in += len(frames)
        total = sum(len(p) for p, _ in self.inbox)
        cap = max(8, int(self.max_inbox_s * max(self.fps, 1.0)))
        while total > cap and len(self.inbox) > 1:
            old, _ = self.inbox.pop(0)
            total -= len(old)
            self.stats.dropped += len(old)

    def take(self) -> PoseFrames | None:
        """The waiting input on the stylizer's timeline (handles resume after a gap)."""
        if not self.inbox:
            return None
        fr = PoseFrames.concat([p for p, _ in self.inbox])
        self.inbox = []
        if len(fr) == 0:
            return None
        out, tl = timeline_take(self.timeline, fr, self.resume_s)
        self._set_timeline(tl)
        return out

    # -- output ---------------------------------------------------------------------------
    def finish(self, out: PoseFrames, t_pub: float) -> list[OutFrame]:
        """Stylizer output (stylizer timeline) -> published frames, with the resume crossfade."""
        poses, tl = timeline_finish(self.timeline, out)
        self._set_timeline(tl)
        res = []
        for k, t_in, rot, root, in_rot, in_root in poses:
            self.seq += 1
            c = None if out.contacts is None else tuple(bool(x) for x in out.contacts[k])
            res.append(OutFrame(self.name, self.seq, t_in, wall(t_in), wall(t_pub), tl.fps, self.style,
                                self.strength, False, rot, root, in_rot, in_root, c))
            lat = (t_pub - t_in) * 1e3
            self.stats.latencies_ms.append(lat)
            self.stats.period_ms.append(lat)
        if res:
            self.stats.frames_out += len(res)
            self.stats.period_out += len(res)
        return res

    def check_stale(self, t_now: float, hold_hz: float) -> OutFrame | None:
        """Mark the stream stale after `stale_after_s` without input; publish the held pose
        at `hold_hz` so receivers keep their avatar posed (and see `stale: true`)."""
        went, publish, tl = timeline_check_stale(self.timeline, t_now, self.stale_after_s, hold_hz,
                                                 bool(self.inbox))
        self._set_timeline(tl)
        if went:
            self.stats.stale_events += 1
        if not publish:
            return None
        self.seq += 1
        self.stats.held_out += 1
        r, p, ir, ip = tl.held
        return OutFrame(self.name, self.seq, t_now, wall(t_now), wall(t_now), tl.fps, self.style, self.strength,
                        True, r, p, ir, ip)

    def stats_line(self, period_s: float) -> str:
        s = self.stats
        lat = s.summary(s.period_ms)
        dropped = s.dropped + self.source.counters.dropped
        lat_txt = "-" if lat["n"] == 0 else f"{lat['median_ms']:.1f}/{lat['p99_ms']:.1f} ms"
        off = self.conditioned_share()
        line = (f"  [{self.name}] {self.source.kind:<4} in {s.period_in / period_s:5.1f} fps  out "
                f"{s.period_out / period_s:5.1f} fps  latency med/p99 {lat_txt}  dropped {dropped}"
                f"{'  STALE (holding last pose)' if self.stale else ''}  style {self.style}"
                # a rig or tracker the data never had: say so (docs/unseen_rigs.md)
                f"{f'  joints off the data range {100 * off:.0f} %' if off is not None and off >= 0.05 else ''}")
        s.period_ms, s.period_in, s.period_out = [], 0, 0
        return line

    def conditioned_share(self) -> float | None:
        """Of the joint rotations the model has seen, the share that lay outside the training
        data's range and were moved into it (model/motion/condition.py); None without a model."""
        st = self.state
        c, done = getattr(st, "conditioned", None), getattr(st, "frames_done", 0)
        return None if c is None else c / max(1, done * (NUM_JOINTS - 1))  # every joint but the Hips

    def stats_dict(self) -> dict:
        s = self.stats
        return {"avatar": self.name, "source": self.source.describe(), "test_signal": self.source.test_signal,
                "fps": round(self.fps, 2), "frames_in": s.frames_in, "frames_out": s.frames_out,
                "held_out": s.held_out, "stale": self.stale, "stale_events": s.stale_events,
                "dropped_inbox": s.dropped, "source_counters": self.source.counters.as_dict(),
                "latency": s.summary(s.latencies_ms), "style": self.style, "strength": self.strength,
                "conditioned_share": None if (c := self.conditioned_share()) is None else round(c, 4)}


def _blend(r0, p0, r1, p1, w: float):
    """Slerp rotations and lerp root from (r0, p0) to (r1, p1); w in [0, 1]."""
    a = torch.from_numpy(np.asarray(r0, np.float32))
    b = torch.from_numpy(np.asarray(r1, np.float32))
    r = quat_slerp(a, b, torch.full(a.shape[:-1], float(w))).numpy().astype(np.float32)
    p = ((1.0 - w) * np.asarray(p0, np.float32) + w * np.asarray(p1, np.float32)).astype(np.float32)
    return r, p
