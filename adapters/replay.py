"""Clocked sources (BVH replay at real time) and the BVH recorder sink.

A clocked source emits frame k at `start + k / (fps * speed)` on the runtime clock and
stamps it with that due time, so the timeline is regular even when the event loop wakes a
little late; a loop that falls more than `max_catch_up` frames behind skips ahead and counts
the skipped frames as dropped ("late") instead of replaying a burst.
"""
from __future__ import annotations

import asyncio
import os
from abc import abstractmethod

import numpy as np

from umsd_live.model.motion.bvh import read_bvh, write_bvh
from umsd_live.model.motion.skeleton import Motion, canonical_to_bvh
from umsd_live.model.retarget import any_to_canonical
from umsd_live.runtime.frames import PoseFrames

from .base import OutFrame, Sink, Source, SourceClosed, now


class ClockedSource(Source):
    clocked = True

    def __init__(self, fps: float, speed: float = 1.0, max_catch_up: int = 8) -> None:
        super().__init__()
        if not (fps > 0 and speed > 0):
            raise ValueError(f"fps ({fps}) and speed ({speed}) must be positive")
        self.fps_hint = fps * speed  # frames per second of runtime time
        self.dt = 1.0 / (fps * speed)
        self.max_catch_up = max_catch_up
        self._t0: float | None = None
        self._k = 0
        self._stopped = False
        self._wake = asyncio.Event()

    @abstractmethod
    def frame(self, k: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Frame k -> (rot (J, 4), root_pos (3,)), or None when the source is exhausted."""

    async def recv(self) -> PoseFrames:
        if self._stopped:
            raise SourceClosed(self.describe())
        if self._t0 is None:
            self._t0 = now()
        due = self._t0 + self._k * self.dt
        wait = due - now()
        if wait > 0:
            try:  # stop() sets the event, so a sleeping recv returns at once
                await asyncio.wait_for(self._wake.wait(), wait)
            except asyncio.TimeoutError:
                pass
            if self._stopped:
                raise SourceClosed(self.describe())
        t_now = now()
        last = int((t_now - self._t0) / self.dt)  # newest index already due
        if last - self._k >= self.max_catch_up:
            skip = last - self._k - self.max_catch_up + 1
            self.counters.drop("late", skip)
            self._k += skip
        ks = list(range(self._k, max(self._k, last) + 1))
        rots, roots, ts = [], [], []
        for k in ks:
            f = self.frame(k)
            if f is None:
                break
            rots.append(f[0])
            roots.append(f[1])
            ts.append(self._t0 + k * self.dt)
        if not ts:
            self._stopped = True
            raise SourceClosed(self.describe() + " (end of clip)")
        self._k += len(ts)
        self.counters.received += len(ts)
        self.counters.frames += len(ts)
        return PoseFrames.from_lists(ts, rots, roots)

    def stop(self) -> None:
        self._stopped = True
        self._wake.set()


def load_canonical(path: str) -> Motion:
    """Any BVH the foundation reads -> canonical Motion (Bandai directly, other rigs retargeted)."""
    return any_to_canonical(read_bvh(path))


class BvhReplaySource(ClockedSource):
    """A BVH file replayed at real time (x speed), looping with continuous root travel."""

    kind = "bvh"

    def __init__(self, path: str, speed: float = 1.0, loop: bool = True) -> None:
        self.path = path
        self.motion = load_canonical(path)
        if self.motion.num_frames < 1:
            raise SkeletonError(f"{path}: no frames")
        super().__init__(self.motion.fps, speed)
        self.loop = loop
        r = self.motion.root_pos
        # per loop the ground-plane travel continues instead of jumping back to the start
        self._loop_shift = np.array([r[-1, 0] - r[0, 0], 0.0, r[-1, 2] - r[0, 2]], np.float32)
        if self.motion.num_frames > 1:  # plus one frame's step so the seam is not a stop
            self._loop_shift += np.array([r[-1, 0] - r[-2, 0], 0.0, r[-1, 2] - r[-2, 2]], np.float32)

    def frame(self, k: int):
        T = self.motion.num_frames
        if k >= T and not self.loop:
            return None
        n, i = divmod(k, T)
        return self.motion.rot[i], self.motion.root_pos[i] + n * self._loop_shift

    def describe(self) -> str:
        return f"bvh {os.path.basename(self.path)} ({self.motion.num_frames} frames at " \
               f"{self.motion.fps:.0f} fps{', loop' if self.loop else ''})"


class BvhRecorderSink(Sink):
    """Records each avatar's styled (and input) frames; writes BVH files on close.

    Files: `<dir>/<avatar>_styled.bvh` and `<dir>/<avatar>_input.bvh`, at the avatar's
    nominal fps (the frames as published, no resampling). Held (stale) frames are skipped.
    """

    kind = "bvh-record"

    def __init__(self, directory: str, max_frames: int = 60 * 60 * 30) -> None:
        super().__init__()
        self.directory = directory
        self.max_frames = max_frames
        self._rec: dict[str, dict] = {}
        self.written: list[str] = []

    def send(self, frames: list[OutFrame]) -> None:
        for f in frames:
            if f.stale:
                continue
            r = self._rec.setdefault(f.avatar, {"fps": f.fps, "rot": [], "root": [], "irot": [], "iroot": []})
            if len(r["rot"]) >= self.max_frames:
                self.counters.drop("full")
                continue
            r["rot"].append(f.rot)
            r["root"].append(f.root_pos)
            r["irot"].append(f.in_rot)
            r["iroot"].append(f.in_root_pos)
            self.counters.frames += 1

    def close(self) -> None:
        if not self._rec:
            return
        os.makedirs(self.directory, exist_ok=True)
        for avatar, r in self._rec.items():
            if not r["rot"]:
                continue
            for tag, rk, pk in (("styled", "rot", "root"), ("input", "irot", "iroot")):
                mo = Motion(np.stack(r[rk]).astype(np.float64), np.stack(r[pk]).astype(np.float64),
                            float(r["fps"]), f"{avatar}_{tag}")
                path = os.path.join(self.directory, f"{avatar}_{tag}.bvh")
                write_bvh(path, canonical_to_bvh(mo))
                self.written.append(path)
        self._rec.clear()

    def describe(self) -> str:
        return f"BVH files in {self.directory}/"
