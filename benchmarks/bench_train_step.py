"""Cost of one `umsd train` step on the CPU: the scan's chunk sums by torch.cumsum (before) vs a
triangular matrix product (after, model/net/ssm.py `_chunk_cumsum`), interleaved in one process.

    OMP_WAIT_POLICY=PASSIVE python benchmarks/bench_train_step.py [--reps 3] [--threads 1] [--config F] [--json OUT]

Each rep runs, for each variant in turn, the same four steps (offline, H8 L0, H16 L4, H30 L8:
the regimes of configs/*.toml) of the default-size network on the same real batch (32 windows
x 60 frames, transfer pairs included) with AdamW, so both variants see the same load on a shared
machine. Prints JSON: median seconds per step and steps/s per variant, and the profile's top ops
(--profile).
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

from umsd_live.model.net import ssm  # noqa: E402

REGIMES = [(None, 0), (8, 0), (16, 4), (30, 8)]
FAST = ssm._chunk_cumsum


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--config", default="configs/residual.toml")
    p.add_argument("--json")
    p.add_argument("--profile", action="store_true")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    from umsd_live.model.motion.dataset import load_dataset
    from umsd_live.model.motion.sampler import PairSampler
    from umsd_live.model.net.config import UMSDConfig
    from umsd_live.model.net.denoiser import UMSDNet
    from umsd_live.model.net.diffusion import NoiseSchedule
    from umsd_live.model.net.losses import Normalizer, umsd_loss

    c = UMSDConfig.load(args.config)
    ds = load_dataset(progress=False)
    norm = Normalizer.from_dict(ds.stats.to_dict())
    batch = PairSampler(ds, "train", c.window, seed=0, align=c.xfer_align).sample(
        c.batch_size, mix=(c.p_dcc, c.p_dsc, c.p_xfer))
    torch.manual_seed(0)
    model = UMSDNet(c).train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-5)
    sched = NoiseSchedule(c.diffusion_steps, c.schedule)
    rs = c.residual_scale if c.residual else None

    def step(hop, la):
        r = umsd_loss(model, batch, norm, sched, hop, la, generator=torch.Generator().manual_seed(0), residual_scale=rs)
        opt.zero_grad(set_to_none=True)
        r.total.backward()
        opt.step()

    variants = {"before (torch.cumsum)": ssm._cumsum2, "after (triangular matmul)": FAST}
    times = {k: [] for k in variants}
    for k, fn in variants.items():  # warm-up: one-off allocations
        ssm._chunk_cumsum = fn
        step(16, 4)
    for _ in range(args.reps):
        for k, fn in variants.items():
            ssm._chunk_cumsum = fn
            for h, la in REGIMES:
                t0 = time.perf_counter()
                step(h, la)
                times[k].append(time.perf_counter() - t0)
    ssm._chunk_cumsum = FAST
    out = {"threads": args.threads, "batch": c.batch_size, "window": c.window, "reps": args.reps,
           "regimes": [list(r) if r[0] is not None else ["offline", 0] for r in REGIMES],
           "variants": {k: {"median_s_per_step": float(np.median(v)), "steps_per_s": 1 / float(np.median(v)),
                            "mean_s_per_step": float(np.mean(v))} for k, v in times.items()},
           "load_avg": os.getloadavg()}
    if args.profile:
        from torch.profiler import ProfilerActivity, profile
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for h, la in REGIMES:
                step(h, la)
        out["profile_top"] = [(e.key, round(e.self_cpu_time_total / 1e3, 1)) for e in
                              sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)[:12]]
    print(json.dumps(out, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
