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
from dataclasses import dataclass, field

import numpy as np
import torch

from umsd_live.adapters.base import OutFrame, Source, now, wall
from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion.quat import quat_slerp

HISTORY_S = 4.0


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
    def __init__(self, name: str, source: Source, spec: str, state, style: str, strength: float = 1.0,
                 stale_after_s: float = 0.5, resume_s: float = 0.2, max_inbox_s: float = 1.0) -> None:
        self.name, self.source, self.spec = name, source, spec
        self.state = state
        self.style, self.strength = style, strength
        self.stale_after_s, self.resume_s, self.max_inbox_s = stale_after_s, resume_s, max_inbox_s
        self.inbox: list[tuple[PoseFrames, float]] = []  # (frames, ingest time)
        self.stats = StreamStats()
        self.seq = 0
        self.fps = float(source.fps_hint)
        self.shift = 0.0
        self.last_in_t: float | None = None  # runtime clock of the newest input frame (unshifted)
        self.last_in_shifted: float | None = None
        self.stale = False
        self.last_hold_pub = 0.0
        self.held: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None  # rot, root, in_rot, in_root
        self._resume_from: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._resume_left = 0
        self._resume_total = 0
        self._hist_t: deque = deque()  # shifted t
        self._hist: deque = deque()  # (ingest time, rot, root)
        self.task = None  # the source reader task (owned by the server)
        self.closed = False
        self.last_error = ""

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
        # ingest = the frame's arrival (live sources) or due time (clocked ones: when a live source
        # would have delivered it), so a late loop shows as latency (issue 19, 12: stamping the
        # hand-over instead hid the time a frame waited for a late tick)
        ingest = fr.t
        self.inbox = []
        if len(fr) == 0:
            return None
        if len(fr) > 1:
            dts = np.diff(fr.t)
            dts = dts[dts > 0]
            if dts.size:
                self.fps = 0.8 * self.fps + 0.2 * float(np.clip(1.0 / np.median(dts), 1.0, 240.0))
        elif self.last_in_t is not None and not self.stale:
            dt = fr.t[0] - self.last_in_t
            if dt > 0:
                self.fps = 0.9 * self.fps + 0.1 * float(np.clip(1.0 / dt, 1.0, 240.0))
        if self.last_in_shifted is None:  # the stylizer's timeline starts at 0 (float32-safe)
            self.shift = float(fr.t[0])
        if self.stale and self.last_in_shifted is not None:
            # continue the stylizer's timeline one frame after the last frame it saw
            self.shift = fr.t[0] - (self.last_in_shifted + 1.0 / max(self.fps, 1.0))
            self.stale = False
            if self.held is not None:
                self._resume_from = self.held
                self._resume_total = self._resume_left = max(2, int(round(self.resume_s * self.fps)))
        ts = fr.t - self.shift
        if self.last_in_shifted is not None:  # never let the stylizer's timeline go backwards
            ts = np.maximum(ts, self.last_in_shifted + 1e-6 * np.arange(1, len(ts) + 1))
        for k in range(len(fr)):
            self._hist_t.append(float(ts[k]))
            self._hist.append((float(ingest[k]), fr.rot[k], fr.root_pos[k]))
        while self._hist_t and self._hist_t[0] < ts[-1] - HISTORY_S:
            self._hist_t.popleft()
            self._hist.popleft()
        self.last_in_t = float(fr.t[-1])
        self.last_in_shifted = float(ts[-1])
        return PoseFrames(ts, fr.rot, fr.root_pos)

    def _match(self, t_shifted: float):
        if not self._hist_t:
            return None
        i = int(np.searchsorted(np.fromiter(self._hist_t, float, len(self._hist_t)), t_shifted - 1e-9))
        i = min(i, len(self._hist) - 1)
        return self._hist[i]

    # -- output ---------------------------------------------------------------------------
    def finish(self, out: PoseFrames, t_pub: float) -> list[OutFrame]:
        """Stylizer output (stylizer timeline) -> published frames, with the resume crossfade."""
        res = []
        for k in range(len(out)):
            m = self._match(float(out.t[k]))
            if m is None:
                continue
            t_in, in_rot, in_root = m
            rot, root = out.rot[k].astype(np.float32), out.root_pos[k].astype(np.float32)
            if self._resume_left > 0 and self._resume_from is not None:
                w = 1.0 - (self._resume_left - 1) / self._resume_total  # reaches 1 on the last one
                hr, hp, hir, hip = self._resume_from
                rot, root = _blend(hr, hp, rot, root, w)
                in_rot, in_root = _blend(hir, hip, in_rot, in_root, w)
                self._resume_left -= 1
            self.seq += 1
            c = None if out.contacts is None else tuple(bool(x) for x in out.contacts[k])
            f = OutFrame(self.name, self.seq, t_in, wall(t_in), wall(t_pub), self.fps, self.style, self.strength,
                         False, rot, root, np.asarray(in_rot, np.float32), np.asarray(in_root, np.float32), c)
            lat = (t_pub - t_in) * 1e3
            self.stats.latencies_ms.append(lat)
            self.stats.period_ms.append(lat)
            res.append(f)
        if res:
            last = res[-1]
            self.held = (last.rot, last.root_pos, last.in_rot, last.in_root_pos)
            self.stats.frames_out += len(res)
            self.stats.period_out += len(res)
        return res

    def check_stale(self, t_now: float, hold_hz: float) -> OutFrame | None:
        """Mark the stream stale after `stale_after_s` without input; publish the held pose
        at `hold_hz` so receivers keep their avatar posed (and see `stale: true`)."""
        if self.last_in_t is None or self.held is None or self.inbox:
            return None
        timeout = max(self.stale_after_s, 3.0 / max(self.fps, 1.0))
        if not self.stale and t_now - self.last_in_t > timeout:
            self.stale = True
            self.stats.stale_events += 1
        if not self.stale or t_now - self.last_hold_pub < 1.0 / hold_hz:
            return None
        self.last_hold_pub = t_now
        self.seq += 1
        self.stats.held_out += 1
        r, p, ir, ip = self.held
        return OutFrame(self.name, self.seq, t_now, wall(t_now), wall(t_now), self.fps, self.style, self.strength,
                        True, r, p, ir, ip)

    def stats_line(self, period_s: float) -> str:
        s = self.stats
        lat = s.summary(s.period_ms)
        dropped = s.dropped + self.source.counters.dropped
        lat_txt = "-" if lat["n"] == 0 else f"{lat['median_ms']:.1f}/{lat['p99_ms']:.1f} ms"
        line = (f"  [{self.name}] {self.source.kind:<4} in {s.period_in / period_s:5.1f} fps  out "
                f"{s.period_out / period_s:5.1f} fps  latency med/p99 {lat_txt}  dropped {dropped}"
                f"{'  STALE (holding last pose)' if self.stale else ''}  style {self.style}")
        s.period_ms, s.period_in, s.period_out = [], 0, 0
        return line

    def stats_dict(self) -> dict:
        s = self.stats
        return {"avatar": self.name, "source": self.source.describe(), "test_signal": self.source.test_signal,
                "fps": round(self.fps, 2), "frames_in": s.frames_in, "frames_out": s.frames_out,
                "held_out": s.held_out, "stale": self.stale, "stale_events": s.stale_events,
                "dropped_inbox": s.dropped, "source_counters": self.source.counters.as_dict(),
                "latency": s.summary(s.latencies_ms), "style": self.style, "strength": self.strength}


def _blend(r0, p0, r1, p1, w: float):
    """Slerp rotations and lerp root from (r0, p0) to (r1, p1); w in [0, 1]."""
    a = torch.from_numpy(np.asarray(r0, np.float32))
    b = torch.from_numpy(np.asarray(r1, np.float32))
    r = quat_slerp(a, b, torch.full(a.shape[:-1], float(w))).numpy().astype(np.float32)
    p = ((1.0 - w) * np.asarray(p0, np.float32) + w * np.asarray(p1, np.float32)).astype(np.float32)
    return r, p
