"""`StylizerPool`: one model, several worker threads, each serving a fixed shard of the streams.

Why threads and not torch's intra-op threads: the stylizer's ops are tiny (a window is 1-4
frames per stream), so splitting each op across two cores costs more in wake-ups than it
saves (measured on this 2-core machine, 16 streams in one batch: 6.2 ms per window on one
intra-op thread, 16.6 ms on two). The window graph (FastDenoiser's traced graph) releases
the GIL while it runs, so two Python threads each running their own batch on one intra-op
thread use both cores (measured: 1.99x the throughput of one).

Each worker has its own `Stylizer.fork()` (its own engine caches; model, weights, traced
graphs and style caches shared). Streams are split into contiguous shards by their position
in the `step_many` list, so an avatar keeps its worker while the list keeps its order, and
each shard is batched into one forward pass as `Stylizer.step_many` does. Everything else
(`init_state`, `set_style`, ...) goes to the first Stylizer: stream state is explicit, so any
worker can step any stream.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

MAX_WORKERS = 16


class StylizerPool:
    def __init__(self, stylizer, workers: int = 2):
        if not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
            raise ValueError(f"workers must be an integer in [1, {MAX_WORKERS}], got {workers!r}")
        self.stylizer = stylizer
        self.workers = workers
        self.shards = [stylizer] + [stylizer.fork() for _ in range(workers - 1)]
        self._pool = ThreadPoolExecutor(workers - 1, thread_name_prefix="umsd-worker") if workers > 1 else None

    def __getattr__(self, name):  # everything but stepping: the first Stylizer
        return getattr(self.stylizer, name)

    def shard_bounds(self, n: int) -> list[tuple[int, int]]:
        """Contiguous [a, b) index ranges of n streams over the workers (no empty shard)."""
        w = max(1, min(self.workers, n))
        cuts = [round(i * n / w) for i in range(w + 1)]
        return list(zip(cuts[:-1], cuts[1:]))

    def step_many(self, items: list) -> list:
        """As Stylizer.step_many (same results, same per-stream errors), the shards in parallel."""
        bounds = self.shard_bounds(len(items))
        if len(bounds) == 1:
            return self.stylizer.step_many(items)
        futures = [self._pool.submit(self.shards[i].step_many, items[a:b], a) for i, (a, b) in enumerate(bounds) if i]
        a, b = bounds[0]
        out = self.shards[0].step_many(items[a:b])  # the calling thread is worker 0
        for f in futures:
            out += f.result()
        return out

    def step(self, frames, st):
        return self.stylizer.step(frames, st)

    def warmup(self, n_streams: int = 1, fps: float = 60.0) -> float:
        """Stylizer.warmup through the pool, so every shard traces its own batch shape."""
        from .stream import Stylizer

        return Stylizer.warmup(self, n_streams, fps)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
