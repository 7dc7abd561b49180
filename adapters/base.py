"""The one small interface every source and sink implements, and the frame a sink receives.

Sources (aiortc-style tracks): `await recv()` returns the next `PoseFrames` (one or more
frames on the canonical skeleton, timestamped on the runtime clock `now()`), raises
`SourceClosed` once the source is stopped or exhausted; `stop()` releases its sockets.
Every source keeps `Counters` so the server can print what it received and dropped.

Sinks: `send(frames)` takes the frames published this tick (any avatars, in order) and must
never block the tick: a sink that cannot keep up drops and counts. `close()` releases its
sockets and flushes files. A `NullSink` exists for tests and benchmarks.

Clocks: `PoseFrames.t` and `OutFrame.t` are seconds on `time.monotonic()` (the runtime clock);
the wire carries wall-clock seconds (`wall(t)`) so that a subscriber on the same machine can
compute ingest-to-publish latency as `t_pub - t_src`.
"""
from __future__ import annotations

import asyncio
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from umsd_live.model.motion.frames import PoseFrames

# wall = monotonic + offset, fixed once per process so both clocks agree to the microsecond
_WALL_OFFSET = time.time() - time.monotonic()


def now() -> float:
    """The runtime clock (monotonic seconds)."""
    return time.monotonic()


def wall(t: float) -> float:
    """Runtime-clock seconds -> wall-clock seconds (what goes on the wire as t_src/t_pub)."""
    return t + _WALL_OFFSET


def from_wall(w: float) -> float:
    return w - _WALL_OFFSET


LOOPBACK = ("127.0.0.1", "localhost", "::1", "[::1]")


def check_bind_host(host: str, bind_all: bool, what: str) -> str:
    """`host` when it is a loopback name or the user passed --bind-all, else ValueError naming `what`
    (DESIGN.md section 5: bind everything to 127.0.0.1 unless the user asks for more)."""
    if host not in LOOPBACK and not bind_all:
        raise ValueError(f"{what} on {host} binds beyond loopback; pass --bind-all to allow it")
    return host


class SourceClosed(Exception):
    """Raised by `Source.recv()` once the source is stopped or has no more frames."""


@dataclass
class Counters:
    """What an adapter received, accepted and dropped (and why), for stats and tests."""

    received: int = 0  # messages/datagrams seen
    frames: int = 0  # pose frames accepted
    dropped: int = 0  # messages or frames thrown away (sum of the reasons below)
    reasons: dict[str, int] = field(default_factory=dict)
    ignored: dict[str, int] = field(default_factory=dict)  # well-formed but not for us (not drops)

    def drop(self, reason: str, n: int = 1) -> None:
        self.dropped += n
        self.reasons[reason] = self.reasons.get(reason, 0) + n

    def ignore(self, what: str, n: int = 1) -> None:
        self.ignored[what] = self.ignored.get(what, 0) + n

    def as_dict(self) -> dict:
        return {"received": self.received, "frames": self.frames, "dropped": self.dropped,
                "reasons": dict(self.reasons), "ignored": dict(self.ignored)}


class Budget:
    """A token bucket: at most `rate` items per second on average and `burst` at once.

    One per source, so a source flooded with messages (garbage or not) parses a bounded number
    per second and cannot starve the other avatars on the shared event loop (issue 19, 6).
    """

    def __init__(self, rate: float, burst: int, clock: Callable[[], float] = now) -> None:
        if not (rate > 0 and burst >= 1):
            raise ValueError(f"budget rate ({rate}) and burst ({burst}) must be positive")
        self.rate, self.burst = float(rate), int(burst)
        self._clock = clock  # the runtime clock; a test gives a fake one (its grants are then exact)
        self._tokens = float(burst)
        self._t = clock()

    def _refill(self) -> None:
        t = self._clock()
        self._tokens = min(float(self.burst), self._tokens + (t - self._t) * self.rate)
        self._t = t

    def take(self, n: int) -> int:
        """Take up to n tokens -> how many were granted (0 when the bucket is empty)."""
        self._refill()
        k = min(int(n), int(self._tokens))
        self._tokens -= k
        return k

    def wait_s(self, n: int = 1) -> float:
        """Seconds until n tokens are there (0 when they are now)."""
        self._refill()
        n = min(int(n), self.burst)
        return max(0.0, (n - self._tokens) / self.rate)


class Source(ABC):
    """A timestamped pose stream on the canonical skeleton."""

    kind: str = "source"
    test_signal: bool = False  # True for the procedural demo walk (labelled as such everywhere)
    # live sources stamp frames with their arrival time (= ingest); clocked ones (replay, demo)
    # stamp the due time of a regular timeline (their ingest: when a live source would have
    # delivered the frame, so a loop that wakes late shows as latency, not as nothing)
    clocked: bool = False

    def __init__(self) -> None:
        self.counters = Counters()
        self.fps_hint: float = 60.0  # nominal rate, for the stale timeout and held-pose rate

    async def start(self) -> None:
        """Open sockets (called by the server inside its event loop)."""

    @abstractmethod
    async def recv(self) -> PoseFrames:
        """Wait for and return the next frames (N >= 1); raise SourceClosed when done."""

    @abstractmethod
    def stop(self) -> None:
        """Release sockets; a pending or later recv() raises SourceClosed."""

    def describe(self) -> str:
        return self.kind


class QueueSource(Source):
    """A source fed from callbacks (socket protocols) through a bounded queue.

    When the consumer falls behind, the oldest frames are dropped and counted: for a live
    pose stream the newest pose matters, a backlog only adds latency.
    """

    def __init__(self, maxsize: int = 256) -> None:
        super().__init__()
        self._q: asyncio.Queue[PoseFrames | None] = asyncio.Queue(maxsize)
        self._stopped = False

    def push(self, frames: PoseFrames) -> None:
        if self._stopped:
            return
        if self._q.full():
            old = self._q.get_nowait()
            if old is not None:
                self.counters.drop("backlog", len(old))
        self._q.put_nowait(frames)

    async def recv(self) -> PoseFrames:
        if self._stopped and self._q.empty():
            raise SourceClosed(self.describe())
        item = await self._q.get()
        if item is None:
            raise SourceClosed(self.describe())
        # coalesce whatever else is waiting into one batch (fewer stylizer calls)
        parts = [item]
        while not self._q.empty():
            nxt = self._q.get_nowait()
            if nxt is None:
                self._stopped = True
                break
            parts.append(nxt)
        return PoseFrames.concat(parts) if len(parts) > 1 else item

    def _close_queue(self) -> None:
        self._stopped = True
        try:
            self._q.put_nowait(None)
        except asyncio.QueueFull:
            self._q.get_nowait()
            self._q.put_nowait(None)


@dataclass
class OutFrame:
    """One published frame of one avatar: the styled pose plus the input it came from."""

    avatar: str
    seq: int
    t: float  # runtime clock of the input frame this output corresponds to
    t_src: float  # wall clock of ingest
    t_pub: float  # wall clock of publish
    fps: float
    style: str
    strength: float
    stale: bool
    rot: np.ndarray  # (J, 4) float32 styled local rotations (w, x, y, z)
    root_pos: np.ndarray  # (3,) float32 styled Hips position, cm, right-handed Y-up
    in_rot: np.ndarray  # (J, 4) float32 input pose
    in_root_pos: np.ndarray  # (3,) float32
    # the performer's foot contacts (Foot_L, Toes_L, Foot_R, Toes_R) from the grounding stage,
    # or None when it did not run (grounding off, pass-through, held frames)
    contacts: tuple[bool, bool, bool, bool] | None = None

    @property
    def latency_ms(self) -> float:
        return (self.t_pub - self.t_src) * 1e3


class Sink(ABC):
    kind: str = "sink"

    def __init__(self) -> None:
        self.counters = Counters()

    async def start(self) -> None:
        """Open sockets (called by the server inside its event loop)."""

    @abstractmethod
    def send(self, frames: list[OutFrame]) -> None:
        """Publish this tick's frames; never blocks (drop and count instead)."""

    def avatar_removed(self, avatar: str) -> None:
        """An avatar left (sinks with per-avatar state forget it)."""

    async def aclose(self) -> None:
        self.close()

    def close(self) -> None:
        """Release sockets, flush files."""

    def describe(self) -> str:
        return self.kind


class NullSink(Sink):
    """Accepts and forgets frames; keeps the last ones for tests and benchmarks."""

    kind = "null"

    def __init__(self, keep: int = 0) -> None:
        super().__init__()
        self.keep = keep
        self.frames: list[OutFrame] = []

    def send(self, frames: list[OutFrame]) -> None:
        self.counters.frames += len(frames)
        if self.keep:
            self.frames.extend(frames)
            del self.frames[:-self.keep]
