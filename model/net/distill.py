"""`umsd distill`: the few-step streaming student, distilled from the many-step offline teacher.

    umsd distill [--teacher P] [--out DIR] [--train-steps N] [--pool N] [--teacher-steps M]
                 [--resume] [--threads N] [--export PATH]

Method (decision): trajectory distillation of the teacher's deterministic DDIM sampler
(Luhman & Luhman 2021's knowledge distillation, generalised to K steps), not progressive
distillation. Progressive distillation needs log2(1000 / K) rounds, each a full training run;
on a 2-core CPU that is out of reach, while one round of trajectory distillation is cheap:
  1. pool: for N (content, style) windows, run the offline teacher (hop=None, the paper's
     bidirectional model) with DDIM-M (eta = 0) from per-window noise z -> x0_T;
  2. student (initialised from the teacher) learns f(x_tk, t_k) = x0_T for every K in
     {1, 2, 4} and every step index k, where x_tk = sqrt(ab_k) x0_T + sqrt(1 - ab_k) z is the
     point a perfect K-step DDIM run from z passes through;
  3. the student is trained in exactly the streaming regime it runs in: block-causal forward
     with hop H in {1, 2, 4, 8} and lookahead L in {0, 1, 2, 4} (runtime/engine.py's windows),
     while the teacher saw whole windows offline. So distillation also teaches the windowed,
     causal student to match the offline teacher's output.
Loss: L1 on normalised features + L1 on FK joint positions (dm) + L1 on their frame-to-frame
velocities (m/s), against the teacher. Optional style guidance (--guidance w): the pool holds
the teacher's guided samples (model/net/sample.py), so the student learns the guided result
and runs it at the cost of one conditioning.
Real pairs (--paired-share F, model/net/paired_pool.py): F of the pool's windows hold, in place
of a teacher sample, a real take of the target style time-aligned to the content by DTW (the
live task with a real answer); the student fits those with the same loss. The teacher's
guided samples keep little style, and a student learns only what its targets hold.
A style critic (--style-weight W, model/net/style_critic.py): a frozen style recogniser, not the
eval's classifier, whose cross-entropy on the student's x0 joins the loss on every labelled row;
--free-share adds unpaired rows (any content, any target style, no take) where only the critic
and a --free-keep weighted L1 to the content speak (tried, not adopted: docs/eval/paired_student.md).
Under `torchrun --nproc_per_node N` (model/net/dist.py) rank 0 builds the pool and the N
processes share it, each drawing batch_size / N rows a step with its own generator;
DistributedDataParallel averages the gradients (--rollout, whose K-step chain calls the network
K times before one backward, averages them with dist.average_gradients); rank 0 alone writes.
The exported student carries its `StudentConfig` (checkpoint field "student": the K it offers
and each K's timesteps, model/net/diffusion.py) and a `style_bank` (one example clip per style
from the training split) so the runtime needs no data.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch

from . import dist
from .checkpoint import load_checkpoint, load_checkpoint_obj, save_checkpoint
from .denoiser import UMSDNet
from .diffusion import DDIMScheduler, NoiseSchedule, StudentConfig, sample_loop
from .losses import match_teacher
from .rollout import rollout_loss
from .style_critic import critic_loss
from .sample import guided_styles, guided_x0
from ..settings import add_flags, setting

KS = (1, 2, 4)
HOPS = (1, 2, 4, 8)
LOOKAHEADS = (0, 1, 2, 4)
BANK_FRAMES = 90


def make_student(teacher, n_msm: int | None = None):
    """The student network, initialised from the teacher: a copy, or (n_msm below the teacher's)
    the same network with n_msm MSM iterations taken from the teacher's, evenly spaced with the
    first and the last kept (each iteration is a residual refinement of the same stream, so a
    subset is a sensible start), everything else copied."""
    tn = teacher.config.n_msm
    if n_msm is None or n_msm == tn:
        return copy.deepcopy(teacher)
    if not 1 <= n_msm < tn:
        raise ValueError(f"--student-msm must be in [1, {tn}] (the teacher has {tn} MSM iterations), got {n_msm}")
    student = UMSDNet(dataclasses.replace(teacher.config, n_msm=n_msm))
    keep = [int(round(i * (tn - 1) / max(n_msm - 1, 1))) for i in range(n_msm)]
    sd = {}
    for k, v in teacher.state_dict().items():
        if k.startswith("msm."):
            _, i, rest = k.split(".", 2)
            if int(i) in keep:
                sd[f"msm.{keep.index(int(i))}.{rest}"] = v.clone()
        else:
            sd[k] = v.clone()
    student.load_state_dict(sd)
    return student


def student_plan(T: int = 1000, schedule: str = "cosine") -> StudentConfig:
    """The student's sampling: K in KS, each with default_timesteps(K)."""
    return StudentConfig.default(KS, T, schedule)


@dataclasses.dataclass(frozen=True)
class DistillSettings:
    """`umsd distill`'s flags, one per field (model/settings.py)."""

    teacher: str | None = setting(None, help="teacher checkpoint (default: the default checkpoint)")
    out: str = setting("runs/student")
    steps: int = setting(1500, flag="--train-steps", renamed=("--steps",), metavar="N",
                         help="student optimiser steps (default 1500)")
    pool: int = setting(1024, help="teacher samples (windows) in the pool")
    teacher_steps: int = setting(20, help="DDIM steps of the teacher")
    guidance: float = setting(0.0, help="style guidance weight of the teacher's samples (model/net/sample.py); the "
                                        "student learns the guided result, so guidance costs nothing at run time")
    window: int = setting(60)
    batch_size: int = setting(32)
    lr: float = setting(1e-4)
    seed: int = setting(0)
    threads: int = setting(0)
    resume: bool = setting(False, action="store_true")
    data: str | None = setting(None)
    export: str | None = setting(None, help="write the fp16 student here (e.g. model/checkpoints/student.pt)")
    ckpt_every_s: float = setting(180.0)
    stop_at: int | None = setting(None, help="stop (with a checkpoint) after this many steps, as an interruption "
                                             "would; --resume continues on the same schedule")
    init: str | None = setting(None, help="start the student from these weights (a distill run's last.pt or a "
                                          "checkpoint) instead of the teacher's")
    pool_from: str | None = setting(None, help="reuse this teacher pool (another run's pool.pt) instead of building one")
    rollout: bool = setting(False, action="store_true", help="rollout fine-tuning (model/net/rollout.py): train the "
                            "whole K-step block-causal chain against the teacher, with a joint-acceleration term "
                            "against frame-to-frame jitter")
    acc_weight: float = setting(0.1, help="weight of the acceleration term (--rollout)")
    student_msm: int | None = setting(None, help="MSM iterations of the student (default: the teacher's); fewer = a "
                                                 "faster runtime step, initialised from evenly spaced teacher iterations")
    paired_share: float = setting(0.0, help="share of the pool's windows that are real styled takes time-aligned to "
                                            "their content by DTW instead of teacher samples (model/net/paired_pool.py); "
                                            "1 = no teacher samples")
    paired_dcc: float = setting(0.2, help="share of those paired windows whose style example has the content's own "
                                          "style (target = the content)")
    paired_dcc_balance: bool = setting(False, action="store_true", help="those dcc windows draw their content "
                                       "uniformly (then a clip of it), so the contents recorded once, in one style "
                                       "(punch, kick, dance), are held as often as the walks")
    paired_direct: bool = setting(False, action="store_true", help="paired windows from normal <-> styled pairs only, "
                                  "anchors drawn uniformly (no styled -> styled pairs composed through a normal take)")
    paired_balance: bool = setting(False, action="store_true", help="paired transfer windows draw their target style "
                                   "uniformly (then a take of it), so the styles with one take per content get as "
                                   "many windows as those with eight")
    paired_example_balance: bool = setting(False, action="store_true", help="paired transfer windows draw their "
                                           "style example from each dataset that records the style equally often, "
                                           "so a dataset-2 target also learns from another performer's example")
    style_weight: float = setting(0.0, help="weight of a frozen style critic's cross-entropy on the student's output "
                                            "(model/net/style_critic.py; the paired and --free-share rows): the "
                                            "output should be recognisable as the target style, not only close to "
                                            "the aligned take")
    critic: str | None = setting(None, help="the style critic to use (a run's critic.pt); default: train one into "
                                            "--out (about 3 min on one thread), reused on --resume")
    critic_steps: int = setting(1500, help="training steps of that critic")
    critic_body: str = setting("full", choices=("full", "upper"), help="what that critic sees: the whole body, or "
                                                                      "the joints above the legs (what grounding "
                                                                      "leaves as the model made it)")
    free_share: float = setting(0.0, help="share of the paired windows added as unpaired transfer rows "
                                          "(paired_pool.build_free_rows: content and target style of any "
                                          "combination, no take to match): the critic asks for the style there, "
                                          "a --free-keep weighted L1 keeps the content; needs --style-weight")
    free_keep: float = setting(0.3, help="weight of the content-keeping L1 on the unpaired rows")
    analogy_share: float = setting(0.0, help="share of the paired windows added as analogy rows "
                                             "(paired_pool.build_analogy_rows: one dataset's normal take restyled "
                                             "by the other dataset's style delta, with an example from that "
                                             "dataset), so an example from another performer moves the style, "
                                             "not the performer")
    analogy_unrecorded: bool = setting(False, action="store_true", help="analogy rows only for the styles the "
                                       "content's dataset does not record (no real pair of them exists)")
    paired_mirror: bool = setting(False, action="store_true", help="add a left-right mirrored copy of every "
                                  "dataset-1 training clip (model/motion/mirror.py) before the paired pool is built: "
                                  "two takes of each of its (content, style) combinations instead of one")
    hold_out_styles: str = setting("", metavar="S1,S2,...", help="train without any clip of these styles (the "
                                   "unseen-styles measure, benchmarks/unseen_styles.py); needs a --teacher trained "
                                   "with the same --hold-out-styles (umsd train), and no --init or --pool-from")


SETTINGS = DistillSettings


def add_arguments(p) -> None:
    add_flags(p, DistillSettings, toml=False)


@torch.no_grad()
def teacher_sample(model, content, style, style_mask, z, steps: int, guidance: float = 0.0) -> torch.Tensor:
    """Offline DDIM-M from noise z: content, z (B, W, 88) normalised -> x0 (B, W, 88).
    style (B, S, 63) normalised; with guidance > 0 the 2B rows of model.net.sample.guided_styles."""
    sched = DDIMScheduler(NoiseSchedule(model.config.diffusion_steps, model.config.schedule))
    sched.set_timesteps(steps)
    cache = model.encode_style(style, style_mask)
    x, _, _ = sample_loop(lambda i, t, x, _: (guided_x0(model, x, t, content, cache, guidance), None),
                          # the scheduler steps z0 for a residual network
                          lambda x0, i, x: sched.step(model.to_diffused(x0, content), i, x).prev_sample,
                          z, sched.timesteps.tolist())
    return model.from_diffused(x, content)


def build_pool(model, norm, ds, n: int, window: int, steps: int, seed: int, bs: int = 64,
               guidance: float = 0.0) -> dict:
    from tqdm import tqdm

    from umsd_live.model.motion.sampler import PairSampler

    sampler = PairSampler(ds, "train", window, seed=seed)
    g = torch.Generator().manual_seed(seed + 11)
    parts = {k: [] for k in ("content", "style", "style_mask", "z", "x0")}
    for _ in tqdm(range(-(-n // bs)), desc="teacher pool", unit="batch"):
        b = sampler.sample(bs, kind="mixed")
        content = norm.norm_motion(b.content.float())
        style_raw = b.style_pos.float()
        smask = b.style_mask.bool()
        # half the rows get another row's style clip: arbitrary (content, style) pairs, the runtime's case
        perm = torch.randperm(bs, generator=g)
        swap = torch.rand(bs, generator=g) < 0.5
        style_raw = torch.where(swap[:, None, None], style_raw[perm], style_raw)
        smask = torch.where(swap[:, None], smask[perm], smask)
        style = norm.norm_style(style_raw)
        z = torch.randn(content.shape, generator=g)
        if guidance:  # the content as its own style example is the negative condition
            rows, rmask = guided_styles(b.content.float(), style_raw, smask, b.content_mask.bool())
            x0 = teacher_sample(model, content, norm.norm_style(rows), rmask, z, steps, guidance)
        else:
            x0 = teacher_sample(model, content, style, smask, z, steps)
        for k, v in zip(parts, (content, style, smask, z, x0)):
            parts[k].append(v)
    return {k: torch.cat(v)[:n] for k, v in parts.items()}


def build_style_bank(ds) -> dict[str, torch.Tensor]:
    """One example clip per style (training split, preferring a walk of the dataset that records
    the style most often), BANK_FRAMES frames, fp16.

    Why that dataset: the paired training draws most of a style's examples from it, and the
    student reads those best. On the 24 paired cases, with each style's first training walk as
    the example, dataset-2's walks give paired 0.716 and dataset-1's 0.819 (old 0.578 against
    0.732, masculine 0.697 against 0.998; docs/eval/paired_student.md)."""
    bank = {}
    train = ds.indices("train")
    for s in ds.styles:
        cands = [i for i in train if ds.clips[i].style == s]
        if not cands:
            continue
        count: dict[str, int] = {}
        for i in cands:
            count[ds.clips[i].dataset] = count.get(ds.clips[i].dataset, 0) + 1
        cands = sorted(cands, key=lambda i: -count[ds.clips[i].dataset])  # stable: clip order within a dataset
        walks = [i for i in cands if ds.clips[i].content == "walk" and ds.clips[i].num_frames >= BANK_FRAMES]
        i = (walks or sorted(cands, key=lambda i: -ds.clips[i].num_frames))[0]
        _, pos = ds.clip_tensors(i)
        a = max(0, (pos.shape[0] - BANK_FRAMES) // 2)
        bank[s] = torch.as_tensor(pos[a:a + BANK_FRAMES]).float().half()
    return bank


def _split_match(norm, pred: torch.Tensor, x0: torch.Tensor, free: torch.Tensor, keep: float) -> dict:
    """match_teacher's terms over a batch with unpaired rows (free, (B,) bool): those rows' x0 is
    the content, matched with weight `keep`; each term is the row-weighted mean over the batch."""
    B, out = pred.shape[0], {}
    for rows, w in ((~free, 1.0), (free, keep)):
        if not bool(rows.any()):
            continue
        part = match_teacher(norm, pred[rows], x0[rows])
        for k, v in part.items():
            out[k] = out.get(k, 0.0) + v * (w * float(rows.sum()) / B)
    return out


def distill_loss(student, norm, batch: dict, sched: NoiseSchedule, rng: np.random.Generator,
                 critic=None, style_weight: float = 0.0, free_keep: float = 0.3) -> tuple:
    B = batch["x0"].shape[0]
    ab = sched.alpha_bar
    plan = student_plan(sched.num_train_timesteps)
    ts = []
    for _ in range(B):
        K = int(rng.choice(KS))
        tl = plan.timesteps_for(K)
        ts.append(tl[int(rng.integers(K))])
    t = torch.tensor(ts, dtype=torch.long)
    a = ab[t].float().view(B, 1, 1)
    z0 = dist.unwrap(student).to_diffused(batch["x0"], batch["content"])  # the teacher's x0 (residual: its z0)
    x_t = a.sqrt() * z0 + (1 - a).sqrt() * batch["z"]
    hop, la = int(rng.choice(HOPS)), int(rng.choice(LOOKAHEADS))
    pred = student(x_t, t, batch["content"], batch["style"], hop=hop, lookahead=la, style_mask=batch["style_mask"])
    # joint velocities (m/s) against the teacher's among the terms: the streamed windows are
    # denoised block by block, and matching velocities is what keeps their joins smooth
    free = batch.get("free")
    if free is not None and bool(free.any()):
        m = _split_match(norm, pred, batch["x0"], free, free_keep)
    else:
        m = match_teacher(norm, pred, batch["x0"])
    loss = m["feat"] + m["pos"] + m["vel"]
    if critic is not None and style_weight > 0:
        m["style"] = critic_loss(critic, pred, batch["style_label"])
        loss = loss + style_weight * m["style"]
    return loss, {**{k: v.item() for k, v in m.items()}, "hop": hop, "lookahead": la}


def _critic(args, ds, norm, pool: dict, out: Path, env: "dist.DistEnv"):
    """The frozen style critic for --style-weight (None without it): --critic, else out/critic.pt
    (rank 0 trains it; the other ranks read its file)."""
    from .paired_pool import LABEL
    from .style_critic import CriticConfig, load_critic, save_critic, train_critic

    if args.style_weight <= 0:
        return None
    if args.rollout:
        raise ValueError("--style-weight is for distillation; --rollout does not take it")
    if LABEL not in pool or not bool((pool[LABEL] >= 0).any()):
        raise ValueError("--style-weight needs paired rows with style labels (--paired-share > 0; a pool saved "
                         "before labels were kept must be built again)")
    path = Path(args.critic) if args.critic else out / "critic.pt"
    if args.critic and not path.is_file():
        raise ValueError(f"--critic {path}: no such file")
    if env.main and not path.is_file():
        net, report = train_critic(ds, norm, args.window, CriticConfig(n_styles=len(ds.styles), steps=args.critic_steps,
                                                                  body=args.critic_body))
        save_critic(path, net, report)
        print(f"style critic: validation accuracy {report['val']['overall']} -> {path}")
    dist.barrier(env)  # the other ranks read rank 0's file
    return load_critic(path)


def _saved_rows(path: Path, resume: bool, main: bool, build) -> dict:
    """Pool rows read back from path on --resume, else built (seeded: every rank builds the same)
    and saved there by the main rank."""
    if resume and path.is_file():
        return torch.load(path, weights_only=True)
    rows = build()
    if main:
        torch.save(rows, path)
    return rows


def _with_paired(pool: dict | None, args, norm, ds, out: Path, main: bool = True) -> dict:
    """The teacher pool with --paired-share of real aligned pairs added (model/net/paired_pool.py).
    The paired rows are seeded, so every rank builds the same ones; saved beside pool.pt for --resume."""
    from .paired_pool import build_analogy_rows, build_free_rows, build_paired_pool, merge_pools, paired_rows

    if args.paired_share == 0.0:
        return pool
    n = args.pool if pool is None else paired_rows(args.paired_share, pool["x0"].shape[0])
    paired = _saved_rows(out / "paired_pool.pt", args.resume, main, lambda: build_paired_pool(
        norm, ds, n, args.window, args.seed, dcc_share=args.paired_dcc, progress=main, compose=not args.paired_direct,
        balance_styles=args.paired_balance, balance_examples=args.paired_example_balance,
        balance_dcc=args.paired_dcc_balance))
    for share, name, build in ((args.free_share, "free_pool.pt", build_free_rows),
                               (args.analogy_share, "analogy_pool.pt",
                                lambda *a: build_analogy_rows(*a, unrecorded_only=args.analogy_unrecorded))):
        if share > 0:  # rows added as that share of the paired ones (each count taken after the rows before it)
            rows = paired_rows(share, paired["x0"].shape[0])
            paired = merge_pools(paired, _saved_rows(out / name, args.resume, main,
                                                     lambda b=build, r=rows: b(norm, ds, r, args.window, args.seed)))
    return paired if pool is None else merge_pools(pool, paired)


def plot_curve(logs: list[tuple[str, Path]], png: Path) -> None:
    """One panel per distillation stage (title, log.jsonl): each loss term, moving average
    (single batches with a random K, hop and lookahead are noisy)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(logs), figsize=(5.5 * len(logs), 4), squeeze=False)
    for ax, (title, path) in zip(axes[0], logs):
        rows = [json.loads(x) for x in Path(path).read_text().splitlines() if x.strip()]
        ax.set_title(title)
        if not rows:  # fewer steps than one log row
            continue
        st = np.array([r["step"] for r in rows])
        for k in ("loss", "feat", "pos", "vel", "acc", "style"):
            if k not in rows[0]:
                continue
            y = np.array([r[k] for r in rows])
            n = max(1, len(y) // 20)
            ys = np.convolve(y, np.ones(n) / n, mode="valid")
            ax.plot(st[len(st) - len(ys):], ys, label=k)
        ax.set_yscale("log"), ax.set_xlabel("step"), ax.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


def run(args) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    env, dev = dist.setup("cpu")
    try:
        rc = _run(args, env)
        dist.barrier(env)  # rank 0's export is on disk before any rank returns
        return rc
    finally:
        dist.cleanup(env)


def _run(args, env: "dist.DistEnv") -> int:
    from tqdm import tqdm

    from umsd_live.model.motion.dataset import held_styles, load_dataset

    if not 0.0 <= args.paired_share <= 1.0:  # before the teacher pool, which takes minutes to build
        raise ValueError(f"--paired-share must be in [0, 1], got {args.paired_share}")
    if args.style_weight < 0:
        raise ValueError(f"--style-weight must be >= 0, got {args.style_weight}")
    if not 0.0 <= args.free_share < 1.0:
        raise ValueError(f"--free-share must be in [0, 1), got {args.free_share}")
    if not 0.0 <= args.analogy_share < 1.0:
        raise ValueError(f"--analogy-share must be in [0, 1), got {args.analogy_share}")
    if args.analogy_share > 0 and args.paired_share == 0.0:
        raise ValueError("--analogy-share needs --paired-share > 0: the analogy rows are a share of the paired ones")
    if args.free_share > 0 and args.style_weight <= 0:
        raise ValueError("--free-share needs --style-weight: an unpaired row has no take, only the critic to ask")
    held = held_styles(args.hold_out_styles)
    if held and (args.init or args.pool_from):
        raise ValueError("--hold-out-styles: --init and --pool-from bring weights or samples that saw every style")
    torch.manual_seed(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    teacher, cfg, norm, tobj = load_checkpoint_obj(args.teacher)
    if sorted(tobj.get("hold_out_styles") or []) != sorted(held):
        raise ValueError(f"--hold-out-styles {','.join(held) or '(none)'}: the teacher {args.teacher or 'default'} "
                         f"held out {','.join(tobj.get('hold_out_styles') or []) or 'none'}; train one with "
                         f"`umsd train --hold-out-styles {','.join(held)}`")
    ds = load_dataset(args.data, progress=True)
    if held:  # before any pool: no sampler, pool, critic or bank below sees these styles
        from umsd_live.model.motion.dataset import HELD, hold_out_styles

        ds = hold_out_styles(ds, held)
        print(f"held out: {', '.join(held)} ({sum(c.split == HELD for c in ds.clips)} clips)")
    bank_ds = ds  # the exported style bank holds recorded clips, never a mirrored copy
    if args.paired_mirror:
        from umsd_live.model.motion.mirror import with_mirrored

        ds = with_mirrored(ds)
        print(f"paired pool: {len(ds.clips) - len(bank_ds.clips)} mirrored dataset-1 training clips added")
    pool_path = out / "pool.pt"
    if args.pool_from:
        pool = torch.load(args.pool_from, weights_only=True)
    elif args.resume and pool_path.is_file():
        pool = torch.load(pool_path, weights_only=True)
    elif args.paired_share >= 1.0:  # real pairs only: no teacher samples to build
        pool = None
    elif not env.main:  # rank 0 builds the pool below; the other ranks read its file
        dist.barrier(env)
        pool = torch.load(pool_path, weights_only=True)
    else:
        t0 = time.time()
        pool = build_pool(teacher, norm, ds, args.pool, args.window, args.teacher_steps, args.seed,
                          guidance=args.guidance)
        torch.save(pool, pool_path)
        print(f"teacher pool: {args.pool} windows, DDIM-{args.teacher_steps}, {time.time() - t0:.0f} s")
        dist.barrier(env)  # the other ranks wait for this file (the branch above)
    pool = _with_paired(pool, args, norm, ds, out, env.main)
    critic = _critic(args, ds, norm, pool, out, env)
    student = make_student(teacher, args.student_msm).train()
    if args.init:
        obj = torch.load(args.init, weights_only=True)
        student.load_state_dict({k: v.float() for k, v in obj["model"].items()})
    plan = student_plan(cfg.diffusion_steps, cfg.schedule)
    opt = torch.optim.AdamW(student.parameters(), lr=args.lr, weight_decay=0.0)
    rng = np.random.default_rng(env.seed(args.seed + 3))
    bs = env.share(args.batch_size)  # this process's rows of the global batch
    step, elapsed = 0, 0.0
    last = out / "last.pt"
    if args.resume and last.is_file():
        obj = torch.load(last, weights_only=True)
        student.load_state_dict(obj["model"])
        opt.load_state_dict(obj["optimizer"])
        step, elapsed = int(obj["step"]), float(obj.get("elapsed_s", 0.0))
        per_rank = obj.get("rng_ranks")
        rng.bit_generator.state = json.loads(per_rank[env.rank] if per_rank and len(per_rank) == env.world
                                             else obj["rng"])
    cmd = "umsd distill " + " ".join(shlex.quote(a) for a in sys.argv[2:])
    if env.main:
        (out / "command.txt").write_text((f"torchrun --nproc_per_node {env.world} " if env.enabled else "") + cmd + "\n")
    # what the distillation loss calls; --rollout averages gradients itself (dist.average_gradients)
    net = student if args.rollout else dist.wrap(student, env, torch.device("cpu"))
    sched = NoiseSchedule(cfg.diffusion_steps, cfg.schedule)
    n = pool["x0"].shape[0]
    log = open(out / "log.jsonl", "a") if env.main else open(os.devnull, "w")

    def save():
        """Collective (every rank calls it); rank 0 writes, with every rank's generator state."""
        states = dist.gather_objects(json.dumps(rng.bit_generator.state), env)
        if not env.main:
            return
        torch.save({"model": student.state_dict(), "optimizer": opt.state_dict(), "step": step,
                    "elapsed_s": elapsed, "rng": states[0], "rng_ranks": states, "world_size": env.world},
                   last.with_suffix(".tmp"))
        os.replace(last.with_suffix(".tmp"), last)

    t_last = time.time()
    bar = tqdm(total=args.steps, initial=step, desc="distill", unit="step", disable=not env.main)
    stop = min(args.steps, args.stop_at) if args.stop_at else args.steps
    while step < stop:
        t0 = time.time()
        for gparam in opt.param_groups:
            gparam["lr"] = args.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * step / args.steps)))
        idx = torch.from_numpy(rng.integers(0, n, bs))
        batch = {k: v[idx] for k, v in pool.items()}
        if args.rollout:
            loss, terms = rollout_loss(student, norm, batch, plan, rng, args.acc_weight)
        else:
            loss, terms = distill_loss(net, norm, batch, sched, rng, critic, args.style_weight, args.free_keep)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if args.rollout:
            dist.average_gradients(student, env)
        torch.nn.utils.clip_grad_norm_(student.parameters(), 1.0)
        opt.step()
        step += 1
        elapsed += time.time() - t0
        bar.update(1)
        bar.set_postfix(loss=f"{loss.item():.4f}")
        if step % 10 == 0:
            log.write(json.dumps({"step": step, "loss": loss.item(), **terms, "s_per_step": time.time() - t0}) + "\n")
            log.flush()
        if dist.agree(time.time() - t_last > args.ckpt_every_s, env, torch.device("cpu")):
            save()
            t_last = time.time()
    bar.close()
    save()
    if not env.main:
        return 0
    plot_curve([("rollout fine-tuning" if args.rollout else "distillation", out / "log.jsonl")], out / "curve.png")
    if args.export:
        student.eval()
        bank = build_style_bank(bank_ds)
        save_checkpoint(args.export, student, student.config, norm.to_dict(), step, half=True,
                        student=plan, style_bank=bank,
                        distill={"teacher_steps": args.teacher_steps, "guidance": args.guidance, "pool": n, "steps": step,
                                 "paired_share": args.paired_share, "paired_dcc": args.paired_dcc,
                                 "paired_direct": bool(args.paired_direct), "paired_balance": bool(args.paired_balance),
                                 "paired_mirror": bool(args.paired_mirror),
                                 "paired_dcc_balance": bool(args.paired_dcc_balance),
                                 "paired_example_balance": bool(args.paired_example_balance),
                                 "style_weight": args.style_weight, "free_share": args.free_share,
                                 "free_keep": args.free_keep, "analogy_share": args.analogy_share,
                                 "analogy_unrecorded": bool(args.analogy_unrecorded), "hold_out_styles": held,
                                 "rollout": bool(args.rollout), "acc_weight": args.acc_weight if args.rollout else None,
                                 "init": args.init,
                                 "student_msm": student.config.n_msm, "teacher_msm": cfg.n_msm,
                                 "elapsed_s": elapsed, "hops": list(HOPS), "lookaheads": list(LOOKAHEADS)})
        print(f"exported student to {args.export} ({Path(args.export).stat().st_size / 1e6:.1f} MB), "
              f"styles: {', '.join(bank)}")
    return 0
