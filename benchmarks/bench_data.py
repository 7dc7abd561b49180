"""Dataset load benchmark: cold (convert every BVH, write a fresh cache) and warm (from that
cache), on the shared data. Prints one JSON object.

    python benchmarks/bench_data.py [--data DIR] [--repeat N]

Goal on the 2-core dev machine: cold < 30 s, warm < 2 s. Cold includes parsing, canonical
conversion, feature encoding, FK for style positions and contacts, statistics and the cache
write; warm is the best of N loads from the cache (the page cache is warm after the first).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from umsd_live.model.motion.dataset import load_dataset  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", default=None, help="data root (default $UMSD_DATA, else ../shared/data)")
    p.add_argument("--repeat", type=int, default=3, help="warm loads (best is reported)")
    args = p.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory(prefix="umsd_bench_cache_") as cache:
        t = time.perf_counter()
        ds = load_dataset(args.data, cache_dir=cache, progress=False)
        cold = time.perf_counter() - t
        assert ds.cache_status == "miss"
        warm = []
        for _ in range(max(1, args.repeat)):
            t = time.perf_counter()
            w = load_dataset(args.data, cache_dir=cache, progress=False)
            warm.append(time.perf_counter() - t)
            assert w.cache_status == "hit"
        size = sum(f.stat().st_size for f in Path(cache).iterdir())
    print(json.dumps({
        "cold_load_s": round(cold, 3), "warm_load_s": round(min(warm), 3),
        "num_clips": len(ds.clips), "frames": ds.num_frames, "hours": round(ds.hours, 4),
        "skipped": len(ds.skipped), "cache_mb": round(size / 2**20, 1), "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
    }))


if __name__ == "__main__":
    main()
