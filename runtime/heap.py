"""glibc heap upkeep for the long-running `umsd live` process (issue 19, the soak's RSS growth).

What the soak measured (docs/bench/README.md, soak): the server's RSS climbed while the bytes
it had in use did not. glibc's mallinfo2 in the server, minutes 2 to 10 of a 12-minute
4-avatar soak: in use 174.1 -> 174.2 MB, free inside malloc's arenas 16.9 -> 20.1 MB (and the
Python objects the cyclic collector tracks stayed at 2,000-2,800). /proc/PID/smaps put the
growth in one 64 MiB-aligned thread arena (a worker thread's, not the main heap): its RSS
55.9 -> 58.8 MB as its heap was extended by as much; the main heap about flat. That is
fragmentation: memory is freed, but an arena gives pages back to the kernel only from the top
of its heap, so freed holes in the middle stay resident and an allocation that fits none of
them extends the heap. Each measure alone, in 10-12 minute soaks (RSS slope from minute 1,
MB/min): as it was 0.35 and 0.50; MALLOC_ARENA_MAX=2 0.09; malloc_trim(0) every 60 s 0.16.

So the server does both, from inside the process (no environment variable to forget):
`cap_arenas` before its worker threads start (at most ARENA_MAX arenas: the threads share
them, so one thread's freed holes serve the others' allocations instead of each arena growing
on its own), and a `Trimmer` in the processing loop that calls malloc_trim(0) every
TRIM_EVERY_S: since glibc 2.8 it returns the free pages in the middle of every arena too
(madvise), not only the top. A call took 0.4-5.5 ms here on a synthetic fragmented heap of
torch tensors, in C with the GIL released; once a minute, that is small next to a tick. Where
there is no glibc (macOS, musl) both are no-ops.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import time

M_ARENA_MAX = -8  # mallopt parameter, glibc malloc.h
ARENA_MAX = 2
TRIM_EVERY_S = 60.0


def _load_libc():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
    except OSError:
        return None
    if not (hasattr(libc, "malloc_trim") and hasattr(libc, "mallopt")):
        return None  # not glibc
    libc.malloc_trim.argtypes = [ctypes.c_size_t]
    libc.malloc_trim.restype = ctypes.c_int
    libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    libc.mallopt.restype = ctypes.c_int
    return libc


_LIBC = _load_libc()


def available() -> bool:
    return _LIBC is not None


def cap_arenas(n: int = ARENA_MAX) -> bool:
    """At most n malloc arenas from now on (glibc's default is 8 per core). Arenas already made
    stay; call it before the worker threads start. True where glibc took it."""
    return _LIBC is not None and _LIBC.mallopt(M_ARENA_MAX, int(n)) == 1


def trim() -> bool:
    """malloc_trim(0): give the free pages of every arena back to the kernel. True where glibc
    released something."""
    return _LIBC is not None and _LIBC.malloc_trim(0) == 1


class Trimmer:
    """Calls `trim` when every_s has passed since the last call (or since it was made); counts the
    calls and the slowest one, for the server's stats."""

    def __init__(self, every_s: float = TRIM_EVERY_S, trim_fn=None, clock=time.monotonic) -> None:
        self.every_s = float(every_s)
        self._trim = trim if trim_fn is None else trim_fn
        self._clock = clock
        self._last = clock()
        self.calls = 0
        self.max_ms = 0.0
        self.total_ms = 0.0

    def tick(self) -> bool:
        """Trim if due. True when it trimmed."""
        t = self._clock()
        if self.every_s <= 0 or t - self._last < self.every_s:
            return False
        t0 = time.perf_counter()
        self._trim()
        ms = (time.perf_counter() - t0) * 1e3
        self._last = self._clock()
        self.calls += 1
        self.total_ms += ms
        self.max_ms = max(self.max_ms, ms)
        return True

    def stats(self) -> dict:
        return {"malloc_trim_calls": self.calls, "every_s": self.every_s, "max_ms": round(self.max_ms, 2),
                "mean_ms": round(self.total_ms / self.calls, 2) if self.calls else None}
