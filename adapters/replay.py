"""Clocked sources (BVH replay at real time) and the BVH recorder sink.

A clocked source emits frame k at `start + k / (fps * speed)` on the runtime clock and
stamps it with that due time, so the timeline is regular even when the event loop wakes a
little late; a loop that falls more than `max_catch_up` frames behind skips ahead and counts
the skipped frames as dropped ("late") instead of replaying a burst.
"""
from __future__ import annotations

import asyncio
import errno
import os
import tempfile
from abc import abstractmethod

import numpy as np

from umsd_live.model.motion.bvh import write_bvh
from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion.reader import read_canonical

from .pose_schema import MAX_ROOT_CM
from umsd_live.model.motion.skeleton import Motion, canonical_to_bvh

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


WRAP_CM = MAX_ROOT_CM / 2  # a looping replay's travel from its start stays under this


class BvhReplaySource(ClockedSource):
    """A BVH file replayed at real time (x speed), looping with continuous root travel (wrapped
    back to the start at a loop seam before it leaves WRAP_CM)."""

    kind = "bvh"

    def __init__(self, path: str, speed: float = 1.0, loop: bool = True, motion: Motion | None = None) -> None:
        """`motion`: the file already read (the live server reads a large one in another
        process, where its parse cannot hold this process's GIL)."""
        self.path = path
        # MotionReadError when missing, malformed or empty
        self.motion = motion if motion is not None else read_canonical(path)
        super().__init__(self.motion.fps, speed)
        self.loop = loop
        r = self.motion.root_pos
        # per loop the ground-plane travel continues instead of jumping back to the start
        self._loop_shift = np.array([r[-1, 0] - r[0, 0], 0.0, r[-1, 2] - r[0, 2]], np.float32)
        if self.motion.num_frames > 1:  # plus one frame's step so the seam is not a stop
            self._loop_shift += np.array([r[-1, 0] - r[-2, 0], 0.0, r[-1, 2] - r[-2, 2]], np.float32)
        # the travel wraps back after this many loops: a walk looped for 13 min passed the wire
        # schema's 1 km limit and every later frame was refused by the subscribers (the soak);
        # one jump back at a loop seam, within half that limit, keeps the stream readable forever
        step = float(np.linalg.norm(self._loop_shift))
        self._wrap = max(1, int(WRAP_CM // step)) if step > 0 else 1

    def frame(self, k: int):
        T = self.motion.num_frames
        if k >= T and not self.loop:
            return None
        n, i = divmod(k, T)
        return self.motion.rot[i], self.motion.root_pos[i] + (n % self._wrap) * self._loop_shift

    def describe(self) -> str:
        return f"bvh {os.path.basename(self.path)} ({self.motion.num_frames} frames at " \
               f"{self.motion.fps:.0f} fps{', loop' if self.loop else ''})"


def record_folder(target: str) -> str:
    """The folder a `--record` target writes into, created when missing and probed by writing
    a temporary file there, so that a path that cannot be written fails at start, not at exit.
    -> the folder; ValueError (one line) when it cannot be written."""
    to_file = target.lower().endswith(".bvh")
    if to_file and os.path.isdir(target):
        raise ValueError(f"--record {target}: is a folder; a path ending in .bvh names the file to write")
    folder = os.path.dirname(os.path.abspath(target)) if to_file else os.path.abspath(target)
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
        if to_file and os.path.exists(target) and not os.access(target, os.W_OK):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
    except OSError as e:
        raise ValueError(f"--record {target}: cannot write in {folder} ({e.strerror or e})") from None
    return folder


class BvhRecorderSink(Sink):
    """Records each avatar's styled (and input) frames; writes BVH files on close.

    The target (`--record PATH`, docs/LIVE.md) says where:
    - a path ending in `.bvh` is a file: the styled motion goes to that very file when one
      avatar is recorded, and with several to the path with the avatar's name inserted before
      the ending (`out.bvh` -> `out_a0.bvh`, `out_a1.bvh`); `avatars` is how many the server
      starts with (one avatar added later writes beside the first's file, named the same way);
    - any other path is a folder: `<dir>/<avatar>_styled.bvh` and `<dir>/<avatar>_input.bvh`.
    The folder is created and checked at construction (`record_folder`). Frames are
    written at the avatar's nominal fps as published (no resampling); held (stale) frames are
    skipped.
    """

    kind = "bvh-record"

    def __init__(self, target: str, avatars: int = 1, max_frames: int = 60 * 60 * 30) -> None:
        super().__init__()
        self.folder = record_folder(target)
        self.target = os.path.abspath(target)
        self.to_file = target.lower().endswith(".bvh")
        self.single = avatars == 1
        self.max_frames = max_frames
        self._rec: dict[str, dict] = {}
        self._paths: dict[str, dict[str, str]] = {}  # avatar -> {tag: path}, fixed once named
        self.written: list[tuple[str, int]] = []  # (path, frames)

    def paths(self, avatar: str) -> dict[str, str]:
        """{"styled": path[, "input": path]} of one avatar, fixed the first time it is asked
        (the first of a single-avatar recording takes the target file itself)."""
        if avatar not in self._paths:
            if not self.to_file:
                p = {tag: os.path.join(self.folder, f"{avatar}_{tag}.bvh") for tag in ("styled", "input")}
            elif self.single and not self._paths:
                p = {"styled": self.target}
            else:
                p = {"styled": f"{self.target[:-4]}_{avatar}{self.target[-4:]}"}
            self._paths[avatar] = p
        return self._paths[avatar]

    def send(self, frames: list[OutFrame]) -> None:
        for f in frames:
            if f.stale:
                continue
            r = self._rec.get(f.avatar)
            if r is None:
                self.paths(f.avatar)
                r = self._rec[f.avatar] = {"fps": f.fps, "rot": [], "root": [], "irot": [], "iroot": []}
            if len(r["rot"]) >= self.max_frames:
                self.counters.drop("full")
                continue
            r["rot"].append(f.rot)
            r["root"].append(f.root_pos)
            r["irot"].append(f.in_rot)
            r["iroot"].append(f.in_root_pos)
            self.counters.frames += 1

    def close(self) -> None:
        for avatar, r in self._rec.items():
            if not r["rot"]:
                continue
            for tag, path in self.paths(avatar).items():
                rk, pk = ("rot", "root") if tag == "styled" else ("irot", "iroot")
                mo = Motion(np.stack(r[rk]).astype(np.float64), np.stack(r[pk]).astype(np.float64),
                            float(r["fps"]), f"{avatar}_{tag}")
                write_bvh(path, canonical_to_bvh(mo))
                self.written.append((path, len(r[rk])))
        self._rec.clear()

    def describe(self) -> str:
        named = [f"[{a}] {', '.join(p.values())}" for a, p in self._paths.items()]
        where = "; ".join(named) if named else (self.target if self.to_file else f"{self.folder}/")
        return f"BVH recording, written on exit: {where}"
