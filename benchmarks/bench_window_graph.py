"""One window's K-step graph, three ways: traced, torch.compile (C++ wrapper), AOTInductor.

    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_window_graph.py [--calls 3000] [--json OUT]

The committed student, one stream, K = 2, per setting (causal default; one frame of lookahead):
`FastDenoiser.sample_window` timed per call (the runtime's window graph call with its argument
packing), the three kinds interleaved call by call so all see the same machine load. Prints
JSON: median and p99 ms per call of each, the ratios against torch.compile, and the largest
|difference| of each kind's output from the traced one on the same inputs. 1 thread.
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

import numpy as np  # noqa: E402
import torch  # noqa: E402

from umsd_live.runtime.stream import StreamSettings, Stylizer  # noqa: E402

KINDS = ("traced", "torch.compile", "aoti")


def _stylizer(kind: str, lookahead: int) -> Stylizer:
    sty = Stylizer.from_checkpoint(settings=StreamSettings(lookahead=lookahead, compile=kind != "traced"))
    if kind == "torch.compile":  # skip the AOTInductor attempt: FastDenoiser falls back to torch.compile
        sty.engine.fast.aot_error = "skipped for the comparison"
    sty.warmup(1)
    want = None if kind == "traced" else kind
    if sty.engine.fast.compiled_with != want:
        raise SystemExit(f"{kind}: the graph was made by {sty.engine.fast.compiled_with!r} "
                         f"({sty.engine.fast.aot_error or sty.engine.fast.compile_error})")
    return sty


def run(calls: int, lookahead: int) -> dict:
    stys = {k: _stylizer(k, lookahead) for k in KINDS}
    eng = stys["traced"].engine
    h, D = eng.hop, 88
    g = torch.Generator().manual_seed(0)
    x = torch.randn(1, h, D, generator=g)
    cw = torch.randn(1, h + eng.lookahead, D, generator=g)
    calls_of = {}
    for k, sty in stys.items():
        e = sty.engine
        fs = e._fast_style(sty.style_cache(sty.default_style))
        den = [sty.model.zero_state(1) for _ in range(e.K)]
        calls_of[k] = (lambda e=e, fs=fs, den=den: e.fast.sample_window(x, cw, fs, den, e.ts, e.coefs))
    ref = calls_of["traced"]()[0]
    diff = {k: float((f()[0] - ref).abs().max()) for k, f in calls_of.items()}
    ts = {k: [] for k in KINDS}
    for _ in range(50):
        for f in calls_of.values():
            f()
    for _ in range(calls):
        for k, f in calls_of.items():
            t0 = time.perf_counter()
            f()
            ts[k].append(time.perf_counter() - t0)
    ms = {k: (1000 * float(np.median(v)), 1000 * float(np.percentile(v, 99))) for k, v in ts.items()}
    base = ms["torch.compile"]
    return {"hop": h, "lookahead": eng.lookahead, "steps": eng.K, "calls": calls,
            "ms_median": {k: round(v[0], 4) for k, v in ms.items()},
            "ms_p99": {k: round(v[1], 4) for k, v in ms.items()},
            "median_over_torch_compile": {k: round(v[0] / base[0], 3) for k, v in ms.items()},
            "p99_over_torch_compile": {k: round(v[1] / base[1], 3) for k, v in ms.items()},
            "max_abs_diff_vs_traced": diff}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--calls", type=int, default=3000)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    torch.set_num_threads(1)
    out = {"torch": torch.__version__, "cpu_capability": torch.backends.cpu.get_cpu_capability(),
           "settings": [run(args.calls, la) for la in (0, 1)]}
    text = json.dumps(out, indent=1)
    if args.json:
        Path(args.json).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
