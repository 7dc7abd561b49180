"""Does a stream's window cost drift with its age, or with the machine?

One stream is run back to back for `--minutes` of stream time on the compiled runtime
(`--no-compile`: traced graphs), 1 thread, recording every window tick's cost and moment; then
a fresh stream runs `--young-s` seconds right after it. Printed as JSON: the window median per
0.25 s of elapsed time (the first `--bins`), per stream-time span (as `umsd bench`'s flatness
reads them), and the fresh stream's. Elapsed time is the sum of the ticks' costs so far: back to
back, the stream's wall time less the loop's own microseconds. With `--pool` the bench's
preceding section (the 2-process pool, 4-24 streams) runs first, as in `umsd bench`.

    python benchmarks/bench_flatness_drift.py --pool --json docs/bench/flatness_drift.json
"""
from __future__ import annotations

import argparse

import numpy as np


def run_stream(sty, frames, st, n: int, t0: float):
    """Feed frames[0:n] back to back (runtime/bench.py's loop) -> (state, rows (W, 3): elapsed
    seconds at the window tick's start counted from t0, its stream time, its cost), t0 + the
    stream's elapsed time."""
    from umsd_live.runtime.bench import FPS_IN, _window_costs

    windows, ticks = [], []
    st = _window_costs(sty, st, frames, range(n), windows, ticks)
    cost = np.array([c for _, c in ticks])
    start = t0 + np.concatenate(([0.0], np.cumsum(cost)[:-1]))  # (n,) each tick's start
    rows = np.array([(start[i], i / FPS_IN, c) for i, c in windows])
    return st, rows, t0 + float(cost.sum())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--young-s", type=float, default=60.0)
    ap.add_argument("--bins", type=int, default=16, help="0.25 s elapsed-time bins printed")
    ap.add_argument("--pool", action="store_true", help="run the bench's pool section first")
    ap.add_argument("--no-compile", action="store_false", dest="compile", help="traced window graphs")
    ap.add_argument("--json")
    args = ap.parse_args(argv)

    import torch

    from umsd_live.runtime.bench import FPS_IN, _runner, demo_frames, measure
    from umsd_live.runtime.stream import StreamSettings, Stylizer

    torch.set_num_threads(1)
    sty = Stylizer.from_checkpoint(None, settings=StreamSettings(compile=args.compile))
    sty.warmup(1)
    out: dict = {"minutes": args.minutes, "pool_first": args.pool, "graphs": sty.graphs()}
    if args.pool:
        short = demo_frames(7.0)
        pool = _runner(None, StreamSettings(compile=args.compile), 2)
        for n in (4, 8, 16, 24):
            pool.warmup(n)
            out.setdefault("pool_rtf", {})[n] = measure(pool, short, n)["realtime_factor"]
        pool.close()
    frames = demo_frames(args.minutes * 60.0 + 1.0)
    _, a, t_end = run_stream(sty, frames, sty.init_state(), int(args.minutes * 60.0 * FPS_IN), 0.0)
    _, y, _ = run_stream(sty, frames, sty.init_state(seed=1), int(args.young_s * FPS_IN), t_end)
    elapsed = a[:, 0]

    def med(x) -> float:
        return round(1000 * float(np.median(x)), 3)

    out["elapsed_bins_0.25s"] = [
        {"elapsed_s": round(float(lo), 2), "stream_s": [round(float(a[m, 1].min()), 1), round(float(a[m, 1].max()), 1)],
         "window_ms_median": med(a[m, 2])}
        for lo in np.arange(args.bins) * 0.25 if (m := (elapsed >= lo) & (elapsed < lo + 0.25)).any()]
    spans = [(0, 10), (10, 20), (60, 70), (300, 310), (args.minutes * 60 - 10, args.minutes * 60)]
    out["aged_stream_spans"] = [
        {"stream_s": [s0, s1], "elapsed_s": [round(float(elapsed[m].min()), 2), round(float(elapsed[m].max()), 2)],
         "window_ms_median": med(a[m, 2])}
        for s0, s1 in spans if (m := (a[:, 1] >= s0) & (a[:, 1] < s1)).any()]
    out["elapsed_s_total"] = round(t_end, 2)
    out["young_stream_first_10s_ms"] = med(y[y[:, 1] < 10, 2])
    out["young_stream_all_ms"] = med(y[:, 2])
    from umsd_live.model.eval.evaluate import emit_json

    emit_json(out, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
