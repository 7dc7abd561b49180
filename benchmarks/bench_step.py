"""Per-call cost of the denoiser's streaming window: eager `UMSDNet.step_window` vs `FastDenoiser`.

    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_step.py [--calls 300] [--checkpoint P] [--json OUT]

Prints JSON: per (B, h, l, S) the median and p99 ms per call of eager step_window, of the fast
path untraced and traced (the default), measured in the same run, interleaved call by call (the
machine is shared, so all see the same load), and the max |difference| of the outputs. Default-size model (configs/default.toml; config version 2:
UMSD attention with inner residuals) with random weights unless a checkpoint is given (the cost does not depend on the weight values).
One thread (the issue's budget is 1 thread). Issue #4's budget: K = 2 calls per 30 fps grid
frame = per 2 output frames at 60 fps, so a call must take <= 1.0 ms for one stream.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from umsd_live.model.net.config import UMSDConfig  # noqa: E402
from umsd_live.model.net.denoiser import UMSDNet  # noqa: E402
from umsd_live.model.net.fast_step import FastDenoiser  # noqa: E402

SHAPES = [(1, 1, 0, 90), (1, 1, 1, 90), (1, 2, 1, 90), (4, 1, 1, 90), (16, 1, 1, 90)]


def _q(ts: list[float], p: float) -> float:
    s = sorted(ts)
    return s[min(len(s) - 1, int(p * len(s)))] * 1e3


@torch.no_grad()
def bench(model: UMSDNet, fast: FastDenoiser, fast_plain: FastDenoiser, B: int, h: int, l: int, S: int,
          calls: int) -> dict:
    g = torch.Generator().manual_seed(B * 1000 + h * 10 + l)
    cache = model.encode_style(torch.randn(B, S, 63, generator=g))
    fs, fs_plain = fast.prepare_style(cache), fast_plain.prepare_style(cache)
    x = torch.randn(B, h, 88, generator=g)
    cw = torch.randn(B, h + l, 88, generator=g)
    steps = [999, 499]  # K = 2: the runtime alternates two timesteps
    paths = {"eager": (lambda st, t: model.step_window(x, t, cw, cache, st)),
             "fast_untraced": (lambda st, t: fast_plain.step_window(x, t, cw, fs_plain, st)),
             "fast": (lambda st, t: fast.step_window(x, t, cw, fs, st))}
    states = {k: [model.zero_state(B) for _ in steps] for k in paths}
    times = {k: [] for k in paths}
    err = 0.0
    for i in range(calls + 20):
        k = i % 2
        t = torch.full((B,), steps[k], dtype=torch.long)
        ys = {}
        for name, fn in paths.items():  # interleaved: each path sees the same machine load
            a = time.perf_counter()
            ys[name], states[name][k] = fn(states[name][k], t)
            if i >= 20:  # warm-up (allocator, time-bias cache, tracing)
                times[name].append(time.perf_counter() - a)
        err = max(err, (ys["eager"] - ys["fast"]).abs().max().item(), (ys["eager"] - ys["fast_untraced"]).abs().max().item())
    row = {"B": B, "h": h, "l": l, "S": S}
    for name, ts in times.items():
        row[f"{name}_median_ms"] = round(_q(ts, 0.5), 4)
        row[f"{name}_p99_ms"] = round(_q(ts, 0.99), 4)
    row["speedup_median"] = round(_q(times["eager"], 0.5) / _q(times["fast"], 0.5), 2)
    row["max_abs_diff"] = err
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--calls", type=int, default=300)
    p.add_argument("--checkpoint", help="a UMSD checkpoint (default: random default-size weights)")
    p.add_argument("--json", help="also write the result here")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    if args.checkpoint:
        from umsd_live.model.net.checkpoint import load_checkpoint

        model = load_checkpoint(args.checkpoint)[0]
    else:
        torch.manual_seed(0)
        model = UMSDNet(UMSDConfig.load(Path(__file__).resolve().parents[1] / "configs" / "default.toml"))
    model = model.float().eval()
    fast, fast_plain = FastDenoiser(model), FastDenoiser(model, trace=False)
    rows = [bench(model, fast, fast_plain, *s, calls=args.calls) for s in SHAPES]
    from umsd_live.model.net.config import CONFIG_VERSION

    out = {"threads": torch.get_num_threads(), "calls": args.calls, "torch": torch.__version__,
           "config_version": CONFIG_VERSION, "params": sum(q.numel() for q in model.parameters()), "results": rows}
    text = json.dumps(out, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
