"""`umsd train`: train the UMSD network on the shared data (AdamW, eq. 12), with resume.

    umsd train [--config F] [--train-steps N] [--out DIR] [--resume] [--seed S] [--threads N]
               [--device cpu|cuda] [--batch-size B] [--data ROOT] [--export PATH] [--init CKPT]

Writes into --out (default runs/default): last.pt (training checkpoint: weights, AdamW state,
step, every RNG state; every `ckpt_every_s` seconds and at the end), log.jsonl (one JSON
object per logged step, plus {"val": ...} rows), curve.png, config.json and command.txt.
--resume continues from last.pt exactly where it stopped (same batches, same noise), and
refuses a checkpoint whose network config differs, naming the keys. --init CKPT starts a new
run from another run's weights (same network; fresh optimiser, step 0): the committed default
is stage 1 (configs/default.toml) fine-tuned by stage 2 (configs/transfer.toml, transfer
pairs) this way. --export PATH writes the
float16 model-only checkpoint (and PATH.json with config, command and log summary) at the end.

Streaming regime (decision): each batch is run with one structure drawn from the config:
offline (hop=None, bidirectional over the window) with probability p_offline (0.25), else
hop H from hops (8, 16, 30) and lookahead L from lookaheads (0, 4, 8), uniformly. One set of
weights thus serves the offline transfer and every streaming (H, L) the runtime uses.
LR: linear warmup, then cosine decay to 10 %.

Data parallel: under `torchrun --nproc_per_node N` the same command trains one model on N
processes (DistributedDataParallel, gloo on CPU, nccl on GPU; model/net/dist.py): the global
batch stays batch_size, each process draws batch_size / N of it, and rank 0 alone writes.
"""
from __future__ import annotations

import os

# On a shared CPU, OpenMP's default busy-waiting makes 2 threads 5-8x slower whenever another
# process holds a core (measured: 7.4 s vs 0.9 s per step); passive waiting fixes it. It only
# takes effect if torch is not imported yet (the `umsd` CLI imports it lazily, after this).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import json
import math
import shlex
import sys
import time
from pathlib import Path
from dataclasses import dataclass

import numpy as np
import torch

from . import dist
from .checkpoint import CheckpointError, arch_mismatch, config_of, export_half, load_state, read_checkpoint, save_checkpoint
from .config import UMSDConfig
from .denoiser import UMSDNet
from .diffusion import NoiseSchedule
from .losses import Normalizer, umsd_loss
from ..settings import add_flags, setting

TERMS = ("total", "dcc", "dsc", "xfer", "pos", "vel", "foot")


@dataclass(frozen=True)
class TrainSettings:
    """`umsd train`'s flags, one per field (model/settings.py)."""

    config: str | None = setting(None, help="TOML or JSON file of UMSDConfig fields (configs/default.toml)")
    steps: int | None = setting(None, flag="--train-steps", renamed=("--steps",), metavar="N",
                                help="total optimiser steps (overrides the config)")
    batch_size: int | None = setting(None, help="windows per batch (overrides the config)")
    out: str = setting("runs/default", help="run folder (default runs/default)")
    resume: bool = setting(False, action="store_true", help="continue from OUT/last.pt")
    init: str | None = setting(None, help="start from this checkpoint's weights (same network config; fine-tuning "
                                          "with a fresh optimiser and step 0)")
    seed: int = setting(0)
    threads: int = setting(0, help="torch CPU threads (0 = torch default)")
    device: str = setting("cpu", choices=("cpu", "cuda"))
    data: str | None = setting(None, help="dataset root (default: $UMSD_DATA or ../shared/data)")
    export: str | None = setting(None, help="after training, write the float16 default checkpoint here")
    no_progress: bool = setting(False, action="store_true")
    hold_out_styles: str = setting("", metavar="S1,S2,...", help="train without any clip of these styles (the "
                                   "unseen-styles measure: benchmarks/unseen_styles.py); recorded in the checkpoint")


SETTINGS = TrainSettings


def add_arguments(p) -> None:
    add_flags(p, TrainSettings, toml=False)


def zero_head(model: UMSDNet) -> None:
    """A residual network starts as the identity: z0_hat = 0, so x0_hat = content (denoiser.py)."""
    with torch.no_grad():
        model.head.weight.zero_()
        model.head.bias.zero_()


def lr_at(step: int, c: UMSDConfig) -> float:
    if step < c.warmup:
        return c.lr * (step + 1) / c.warmup
    p = min(1.0, (step - c.warmup) / max(1, c.steps - c.warmup))
    return c.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * p)))


def plot_curve(log_path: Path, png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [json.loads(x) for x in log_path.read_text().splitlines() if x.strip()]
    tr = [r for r in rows if "val" not in r]
    va = [r for r in rows if "val" in r]
    if not tr:
        return
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    st = np.array([r["step"] for r in tr])
    for k in TERMS:
        y = np.array([r.get(k, np.nan) for r in tr])
        if np.isnan(y).all():
            continue
        n = max(1, len(y) // 50)  # moving average: single batches are noisy
        ys = np.convolve(y, np.ones(n) / n, mode="valid")
        ax[0].plot(st[len(st) - len(ys):], ys, label=k)
    ax[0].set_yscale("log"), ax[0].set_xlabel("step"), ax[0].set_title("train loss terms (moving avg)")
    ax[0].legend()
    for key in ("offline", "stream"):
        pts = [(r["step"], r["val"][key]["total"]) for r in va if key in r["val"]]
        if pts:
            ax[1].plot(*zip(*pts), marker="o", label=f"val {key}")
    ax[1].set_xlabel("step"), ax[1].set_title("validation total (fixed batch, fixed noise)"), ax[1].legend()
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


def _val_loss(model, batch, norm, sched, device) -> dict:
    out = {}
    model.eval()
    with torch.no_grad():
        for key, (h, la) in {"offline": (None, 0), "stream": (16, 4)}.items():
            g = torch.Generator().manual_seed(1234)
            out[key] = umsd_loss(model, batch, norm, sched, h, la, generator=g,
                                 residual_scale=model.config.residual_scale if model.config.residual else None).terms
    model.train()
    return out


def summarize(log_path: Path) -> dict:
    rows = [json.loads(x) for x in log_path.read_text().splitlines() if x.strip()]
    tr = [r for r in rows if "val" not in r]
    va = [r for r in rows if "val" in r]
    if not tr:
        return {}
    first = {k: float(np.mean([r.get(k, np.nan) for r in tr[:10]])) for k in TERMS}
    last = {k: float(np.mean([r.get(k, np.nan) for r in tr[-10:]])) for k in TERMS}
    sps = [r["s_per_step"] for r in tr[1:] if "s_per_step" in r]  # step 0 pays one-off allocations
    regimes: dict[str, list[float]] = {}
    for r in tr[1:]:
        key = "offline" if r["hop"] is None else f"H{r['hop']}_L{r['lookahead']}"
        regimes.setdefault(key, []).append(r["s_per_step"])
    return {"steps": tr[-1]["step"] + 1, "train_first10": first, "train_last10": last,
            "val_first": va[0]["val"] if va else None, "val_last": va[-1]["val"] if va else None,
            "median_s_per_step": float(np.median(sps)) if sps else None,
            "median_s_per_step_by_regime": {k: float(np.median(v)) for k, v in sorted(regimes.items())}}


def model_card(exp: Path, c: UMSDConfig, meta: dict, nbytes: int) -> str:
    """Markdown beside the exported checkpoint: what it is, how it was made, how training went."""
    s = meta["summary"]
    fmt = lambda d: ", ".join(f"{k} {v:.4f}" for k, v in d.items())  # noqa: E731
    lines = [f"# {exp.name}: the default UMSD model", "",
             "Trained by the project's own code on the Bandai Namco Research Motion Dataset "
             "(CC BY-NC 4.0, github.com/BandaiNamcoResearchInc/Bandai-Namco-Research-Motiondataset): "
             "non-commercial use only.", "",
             f"- command: `{meta['command']}`",
             f"- parameters: {meta['n_params']}; file: {nbytes} bytes (float16 weights)",
             f"- steps: {s.get('steps')} x batch {c.batch_size} windows of {c.window} frames (30 fps); "
             f"training time {meta['elapsed_s'] / 60:.1f} min; median {s.get('median_s_per_step') or 0:.3f} s/step",
             f"- network: d_model {c.d_model}, d_state {c.d_state}, {c.n_msm} MSM iterations, {c.n_heads} heads, "
             f"norm {c.norm}; diffusion {c.diffusion_steps} steps, {c.schedule} schedule, x0 prediction",
             f"- streaming regime in training: offline with p={c.p_offline}, else hop in {list(c.hops)}, "
             f"lookahead in {list(c.lookaheads)}", "",
             "## Training log summary", "",
             f"- first 10 logged steps: {fmt(s['train_first10'])}",
             f"- last 10 logged steps: {fmt(s['train_last10'])}"]
    for key in ("val_first", "val_last"):
        if s.get(key):
            for mode, terms in s[key].items():
                lines.append(f"- {key} ({mode}): {fmt(terms)}")
    lines += ["", f"![training curve]({exp.stem}_curve.png)", ""]
    return "\n".join(lines)


def _command_line(env: "dist.DistEnv") -> str:
    cmd = "umsd train " + " ".join(shlex.quote(a) for a in sys.argv[2:])
    return f"torchrun --nproc_per_node {env.world} {cmd}" if env.enabled else cmd


def run(args) -> int:
    c = UMSDConfig.load(args.config) if args.config else UMSDConfig()
    if args.steps is not None:
        c.steps = args.steps
    if args.batch_size is not None:
        c.batch_size = args.batch_size
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.device == "cuda" and not torch.cuda.is_available():
        print("umsd train: --device cuda but no CUDA device is available", file=sys.stderr)
        return 2
    env, dev = dist.setup(args.device)
    try:
        rc = _run(args, c, env, dev)
        dist.barrier(env)  # rank 0's export is on disk before any rank returns
        return rc
    finally:
        dist.cleanup(env)


def _run(args, c: UMSDConfig, env: "dist.DistEnv", dev: torch.device) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path, log_path = out / "last.pt", out / "log.jsonl"

    from umsd_live.model.motion.dataset import held_styles, hold_out_styles, load_dataset
    from umsd_live.model.motion.sampler import PairSampler

    held = held_styles(args.hold_out_styles)  # a bad name fails before the data loads
    ds = load_dataset(args.data)
    if held:  # before the samplers: no batch draws these styles, and the stats leave them out
        ds = hold_out_styles(ds, held)
    stats = ds.stats.to_dict()
    norm = Normalizer.from_dict(stats)
    sampler = PairSampler(ds, "train", c.window, seed=env.seed(args.seed), align=c.xfer_align,
                          progress=env.main and not args.no_progress)
    bs = env.share(c.batch_size)  # this process's part of the global batch
    val_sampler = PairSampler(ds, "val", c.window, seed=999, align=c.xfer_align)  # a fixed batch of every kind
    val_batch = val_sampler.sample(c.batch_size, mix=(1, 1, 1 if val_sampler.xfer_anchors else 0)).to(dev)
    torch.manual_seed(args.seed)
    model = UMSDNet(c).to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=c.lr, weight_decay=c.weight_decay)
    sched = NoiseSchedule(c.diffusion_steps, c.schedule)
    res_scale = c.residual_scale if c.residual else None  # losses.umsd_loss: what is diffused
    gen = torch.Generator().manual_seed(env.seed(args.seed + 1))  # timesteps + noise
    rng = np.random.default_rng(args.seed + 2)  # (hop, lookahead) draws: the same on every rank
    step, elapsed = 0, 0.0

    def load_weights(path, what: str) -> dict:
        """Read a checkpoint whose network config equals this run's into the model."""
        obj = read_checkpoint(path)
        diff = arch_mismatch(config_of(obj, path), c)
        if diff:
            raise CheckpointError(f"{path}: cannot {what}, network config differs: {'; '.join(diff)}")
        load_state(model, obj["model"], path)  # casts (an fp16 export into the fp32 model)
        return obj

    def check_held(obj, path, what: str, exact: bool):
        """A resumed run holds out what it held out; an --init may not have seen a style this run holds out."""
        had = sorted(obj.get("hold_out_styles") or [])
        if (had != sorted(held)) if exact else not set(held) <= set(had):
            raise ValueError(f"{path}: cannot {what}: it held out {', '.join(had) or 'no style'}, this run "
                             f"--hold-out-styles {', '.join(held) or '(none)'}")

    if args.resume and ckpt_path.is_file():
        obj = load_weights(ckpt_path, "resume")
        check_held(obj, ckpt_path, "resume", exact=True)
        opt.load_state_dict(obj["optimizer"])
        step, elapsed = int(obj["step"]), float(obj.get("elapsed_s", 0.0))
        r = obj["rng"]
        per_rank = obj.get("rng_ranks")
        if per_rank is not None and len(per_rank) == env.world:
            r = per_rank[env.rank]
        elif env.rank > 0:
            print(f"umsd train: rank {env.rank}: {ckpt_path} holds no RNG state for {env.world} processes; "
                  f"this rank's batches restart from its seed", file=sys.stderr)
            r = {"torch": torch.get_rng_state(), "gen": gen.get_state(), "sampler": sampler.rng.bit_generator.state,
                 "hop": r["hop"]}
        torch.set_rng_state(r["torch"])
        gen.set_state(r["gen"])
        sampler.rng.bit_generator.state = r["sampler"]
        rng.bit_generator.state = r["hop"]
        if env.main:
            print(f"umsd train: resumed {ckpt_path} at step {step}", file=sys.stderr)
        if log_path.is_file() and env.main:  # drop log rows written after that checkpoint
            rows = [x for x in log_path.read_text().splitlines() if x.strip() and json.loads(x)["step"] < step]
            log_path.write_text("".join(r + "\n" for r in rows))
    elif ckpt_path.is_file() and not args.resume:
        print(f"umsd train: {ckpt_path} exists; pass --resume to continue it or choose another --out", file=sys.stderr)
        return 2
    else:
        if env.main:
            log_path.write_text("")
        if args.init:
            obj = load_weights(args.init, "initialise from it")
            check_held(obj, args.init, "initialise from it", exact=False)
            if env.main:
                print(f"umsd train: initialised from {args.init} (its step {obj.get('step')})", file=sys.stderr)
            if c.residual and not config_of(obj, args.init).residual:
                zero_head(model)
                if env.main:
                    print("umsd train: residual run from an x0 network: head zeroed (x0_hat = content at step 0)",
                          file=sys.stderr)
        elif c.residual:
            zero_head(model)
    dist.barrier(env)  # every rank has read the run folder before rank 0 writes into it
    n_params = sum(p.numel() for p in model.parameters())
    if env.main:
        (out / "config.json").write_text(json.dumps(c.to_dict(), indent=1))
        (out / "command.txt").write_text(_command_line(env) + "\n")
        print(f"umsd train: {n_params} parameters, {len(sampler.idx)} training clips, batch {c.batch_size} x "
              f"{c.window} frames ({env.world} x {bs} per process), steps {step}..{c.steps}, "
              f"threads {torch.get_num_threads()}", file=sys.stderr)
    net = dist.wrap(model, env, dev)  # what the training step calls (DDP when distributed)

    weights = {k: getattr(c, f"w_{k}") for k in ("dcc", "dsc", "xfer", "pos", "vel", "foot")}

    def save(collective: bool = True):
        """Rank 0 writes last.pt; collective (every rank calls it): with every rank's RNG state."""
        rs = {"torch": torch.get_rng_state(), "gen": gen.get_state(), "sampler": sampler.rng.bit_generator.state,
              "hop": rng.bit_generator.state}
        per_rank = dist.gather_objects(rs, env) if collective and env.enabled else None
        if not env.main:
            return
        extra = {"rng_ranks": per_rank} if per_rank is not None else {}
        save_checkpoint(ckpt_path, model, c, stats, step, optimizer=opt.state_dict(), rng=rs,
                        elapsed_s=elapsed, n_params=n_params, world_size=env.world, hold_out_styles=held, **extra)
        plot_curve(log_path, out / "curve.png")

    from tqdm import tqdm

    bar = tqdm(total=c.steps, initial=step, disable=args.no_progress or not env.main, unit="step", dynamic_ncols=True)
    last_save = time.perf_counter()
    bad = skipped = 0
    logf = log_path.open("a") if env.main else open(os.devnull, "w")
    model.train()
    try:
        while step < c.steps:
            t0 = time.perf_counter()
            batch = sampler.sample(bs, mix=(c.p_dcc, c.p_dsc, c.p_xfer)).to(dev)
            if rng.random() < c.p_offline:
                hop, la = None, 0
            else:
                hop, la = int(rng.choice(c.hops)), int(rng.choice(c.lookaheads))
            for g in opt.param_groups:
                g["lr"] = lr_at(step, c)
            res = umsd_loss(net, batch, norm, sched, hop, la, weights, generator=gen, residual_scale=res_scale)
            opt.zero_grad(set_to_none=True)
            res.total.backward()  # DDP: gradients averaged over the ranks here
            gn = torch.nn.utils.clip_grad_norm_(model.parameters(), c.grad_clip)
            if dist.all_true(bool(torch.isfinite(res.total) and torch.isfinite(gn)), env, dev):
                opt.step()
                bad = 0
            else:  # never let one non-finite batch poison the weights; stop if it persists
                bad += 1
                skipped += 1
                print(f"umsd train: step {step}: non-finite loss/gradient, update skipped", file=sys.stderr)
                if bad >= 20:
                    save()
                    raise RuntimeError(f"umsd train: {bad} non-finite steps in a row at step {step}; "
                                       f"weights saved at the last finite update in {ckpt_path}")
            dt = time.perf_counter() - t0
            elapsed += dt
            if step % c.log_every == 0:
                row = {"step": step, **res.terms, "lr": lr_at(step, c), "hop": hop, "lookahead": la,
                       "grad_norm": float(gn), "s_per_step": dt, "elapsed_s": elapsed, "skipped": skipped}
                logf.write(json.dumps(row) + "\n")
                logf.flush()
            if env.main and (step % 250 == 0 or step == c.steps - 1):
                logf.write(json.dumps({"step": step, "val": _val_loss(model, val_batch, norm, sched, dev)}) + "\n")
                logf.flush()
            bar.set_postfix(loss=f"{res.terms['total']:.3f}", dcc=f"{res.terms['dcc']:.3f}",
                            dsc=f"{res.terms['dsc']:.3f}", it_s=f"{1 / dt:.2f}")
            bar.update(1)
            step += 1
            if dist.agree(time.perf_counter() - last_save > c.ckpt_every_s, env, dev):
                save()
                last_save = time.perf_counter()
    except KeyboardInterrupt:
        print("\numsd train: interrupted, saving", file=sys.stderr)
        save(collective=False)
        return 130
    finally:
        bar.close()
        logf.close()
    save()
    if not env.main:
        return 0
    summary = summarize(log_path)
    summary["steps"] = step  # the log keeps every log_every-th step; this is the real count
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps({"steps": step, "elapsed_s": round(elapsed, 1), "n_params": n_params, **summary}))
    if args.export:
        obj = read_checkpoint(ckpt_path)
        obj_summary = {"command": (out / "command.txt").read_text().strip(), "summary": summary,
                       "elapsed_s": elapsed, "n_params": n_params}
        keep = {k: obj[k] for k in ("rng_ranks", "world_size") if k in obj}
        save_checkpoint(ckpt_path, model, c, stats, step, optimizer=obj["optimizer"], rng=obj["rng"],
                        elapsed_s=elapsed, n_params=n_params, train_summary=obj_summary, hold_out_styles=held, **keep)
        info = export_half(ckpt_path, args.export)
        exp = Path(args.export)
        exp.with_suffix(".json").write_text(json.dumps({"config": c.to_dict(), **obj_summary,
                                                        "bytes": info["bytes"]}, indent=1))
        import shutil
        if (out / "curve.png").is_file():
            shutil.copy(out / "curve.png", exp.with_name(exp.stem + "_curve.png"))
        exp.with_suffix(".md").write_text(model_card(exp, c, obj_summary, info["bytes"]))
        print(f"umsd train: exported {exp} ({info['bytes']} bytes)", file=sys.stderr)
    return 0
