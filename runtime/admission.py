"""What the live server's control work may cost: style clips loaded off the event loop into a
bounded cache, and admission control for new avatars (issue 19, defect 11).

Measured before (robustness report): `add_avatar` of a 49 MB BVH froze every avatar for 3.8 s
(the file was parsed on the loop); a style-by-path command took 58 ms median, 215 max, on the
loop; 120 spellings of one path grew memory by 75 MB (the stylizer cached each spelling); 16
avatars on 2 cores took the first to 33 fps and 2.5 s latency.

- `StyleClips`: a style given as a .bvh path is read, turned into positions and encoded in a
  worker thread; the result is registered with the stylizer under one name per distinct file
  (its resolved real path, mtime and size), so every spelling of a path shares one entry, an
  edited file is read again, and at most `capacity` clips are held (least recently used go;
  a clip an avatar still uses is never evicted, so the cache holds at most capacity + the
  clips in use). Files over MAX_STYLE_BYTES are refused before they are read.
- `LoadMeter` and `admit`: the server's ticks report how long they took; the busy fraction over
  the last WINDOW_S, divided by the frame rate it served, is the cost of one frame per second.
  An avatar whose projected load (busy + its fps x that cost) passes the budget is refused
  with the numbers. Under CPU contention the ticks take longer, so the same machine admits
  fewer avatars: that is the point.
"""
from __future__ import annotations

import asyncio
import os
from collections import OrderedDict, deque

from umsd_live.adapters.base import now

from .stylizer import StylizerProtocol

MAX_STYLE_BYTES = 8 << 20  # a style example is seconds of motion: a few hundred KiB of BVH
MAX_STYLE_FRAMES = 3600  # at the model's rate: 2 minutes at 30 fps
MAX_AVATAR_BVH_BYTES = 64 << 20  # a BVH input added over the control channel
# a BVH input over this is parsed in a spawned process: the parse's NumPy calls hold the GIL for
# long stretches, so in a thread of this process a 23 MB file still stalled the loop for 1.4 s
BVH_IN_PROCESS_BYTES = 4 << 20
CLIP_PREFIX = "clip:"  # the stylizer-side names of clips loaded from files (hidden from style lists)
WINDOW_S = 5.0
MIN_WINDOW_S = 1.0  # less history than this measures nothing: admit


def clip_key(path: str, max_bytes: int = MAX_STYLE_BYTES) -> str:
    """A .bvh path -> the cache name of the file it names (real path, mtime, size); ValueError
    (one line naming the file) when it is no .bvh, missing or over max_bytes."""
    if not path.lower().endswith(".bvh"):
        raise ValueError(f"style {path[:80]!r}: a style clip must be a .bvh file")
    try:
        real = os.path.realpath(path)
        st = os.stat(real)
    except (OSError, ValueError) as e:
        raise ValueError(f"style clip {path[:80]}: {getattr(e, 'strerror', None) or e}") from None
    if not os.path.isfile(real):
        raise ValueError(f"style clip {path[:80]}: not a file")
    if st.st_size > max_bytes:
        raise ValueError(f"style clip {path[:80]}: {st.st_size / 2**20:.1f} MiB, at most "
                         f"{max_bytes / 2**20:.0f} MiB")
    return f"{CLIP_PREFIX}{real}@{st.st_mtime_ns}:{st.st_size}"


def _clip_positions(key: str, length: int | None = None):
    """(worker thread) the clip's (S, 63) style positions, bounded in frames; with `length`, its
    middle `length` frames when it is longer (see StyleClips)."""
    import torch

    from umsd_live.runtime.stream import style_clip_positions

    path = key[len(CLIP_PREFIX):].rsplit("@", 1)[0]
    pos = style_clip_positions(path)
    if pos.shape[0] > MAX_STYLE_FRAMES:
        raise ValueError(f"style clip {path}: {pos.shape[0]} frames at the model's rate, at most {MAX_STYLE_FRAMES}")
    if length is not None and pos.shape[0] > length:
        a = (pos.shape[0] - length) // 2
        pos = pos[a:a + length]
    return torch.from_numpy(pos)


def read_in_process(path: str, timeout_s: float = 120.0):
    """(a worker thread) read_canonical(path) in a spawned process -> the canonical Motion; its
    error (MotionReadError: one line naming the file) re-raised here."""
    import concurrent.futures
    import multiprocessing as mp

    from umsd_live.model.motion.reader import read_canonical

    with concurrent.futures.ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as ex:
        return ex.submit(read_canonical, path).result(timeout_s)


class StyleClips:
    """Style clips by path for one stylizer: read off the loop, one entry per file, LRU-bounded.

    `load` (any time, from a control handler) reads the file in a worker thread and keeps its
    positions pending; `register` (between ticks, where the server applies controls: a
    ProcessPool's pipes and the Stylizer's style bank are not shared with a running step) hands
    them to the stylizer, whose encoding of a clip costs ~1-2 ms (measured, 210 frames).

    A clip longer than the style bank's examples (90 frames for the committed checkpoint) keeps
    its middle that many frames: the window graphs are compiled for the bank's style length,
    and a clip of another length made a new graph shape, traced mid-stream (measured in the soak
    at load 9 on 2 cores: an 11 s stall of every avatar, then ~1 fps while it re-optimised)."""

    def __init__(self, stylizer: StylizerProtocol, capacity: int = 8) -> None:
        self.stylizer, self.capacity = stylizer, capacity
        self._lru: OrderedDict[str, None] = OrderedDict()
        self._pending: dict[str, object] = {}  # key -> positions read, not registered yet
        self._lock = asyncio.Lock()  # one clip is read at a time (each costs a core for a while)
        self.loads = 0
        self.evictions = 0
        self.length = stylizer.style_length  # clips are cropped to the bank's examples

    @property
    def supported(self) -> bool:
        return self.stylizer.loads_clips

    async def load(self, style: str) -> str:
        """A style name (returned as is) or a .bvh path -> the name the stylizer will know it by
        once `register`ed, its file read in a worker thread when it is not cached."""
        if style in self.stylizer.styles or not self.supported:
            return style
        key = clip_key(style)
        if key in self._lru or key in self._pending:
            return key
        async with self._lock:
            if key not in self._lru and key not in self._pending:
                self._pending[key] = await asyncio.to_thread(_clip_positions, key, self.length)
        return key

    def register(self, key: str) -> None:
        """(between ticks) a loaded clip into the stylizer; marks it most recently used."""
        pos = self._pending.pop(key, None)
        if pos is not None:
            self.stylizer.add_style(key, pos)
            self._lru[key] = None
            self.loads += 1
        if key in self._lru:
            self._lru.move_to_end(key)

    def evict(self, in_use: set[str]) -> None:
        """(between ticks) forget the least recently used clips beyond capacity that no avatar uses."""
        for key in list(self._lru):
            if len(self._lru) <= self.capacity:
                return
            if key not in in_use:
                del self._lru[key]
                self.stylizer.remove_style(key)
                self.evictions += 1

    def __len__(self) -> int:
        return len(self._lru)


class LoadMeter:
    """The server's busy fraction (tick time over wall time) and the frames it served, over the
    last `window_s` seconds."""

    def __init__(self, window_s: float = WINDOW_S) -> None:
        self.window_s = window_s
        self._ticks: deque = deque()  # (end time, seconds busy, frames served)
        self._t0 = now()

    def add(self, busy_s: float, frames: int) -> None:
        t = now()
        self._ticks.append((t, busy_s, frames))
        while self._ticks and self._ticks[0][0] < t - self.window_s:
            self._ticks.popleft()

    def measure(self) -> tuple[float, float, float]:
        """-> (busy fraction, frames per second served, seconds measured)."""
        t = now()
        while self._ticks and self._ticks[0][0] < t - self.window_s:
            self._ticks.popleft()
        span = min(self.window_s, t - self._t0)
        if span <= 0:
            return 0.0, 0.0, 0.0
        busy = sum(b for _, b, _ in self._ticks) / span
        fps = sum(n for _, _, n in self._ticks) / span
        return busy, fps, span


def admit(meter: LoadMeter, fps_now: float, fps_new: float, budget: float) -> str | None:
    """None when an avatar of `fps_new` frames per second fits, else the reason it does not.
    `fps_now` is the rate of the avatars already admitted (measured or not yet)."""
    busy, served, span = meter.measure()
    if span < MIN_WINDOW_S or served < 1.0:
        return None  # nothing measured yet: the cap on avatars still holds
    per_fps = busy / served
    projected = per_fps * (fps_now + fps_new)
    if projected <= budget:
        return None
    return (f"the machine is busy: the stylizer used {busy:.0%} of the last {span:.1f} s for {served:.0f} frames/s; "
            f"{fps_new:.0f} fps more projects {projected:.0%}, over the {budget:.0%} budget")
