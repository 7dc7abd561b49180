"""The paired part of the student's distillation pool: real styled takes, time-aligned to the content.

Why (issue "style a person recognises", docs/eval/paired_student.md). The student learns only
what its targets hold, and the offline teacher's guided samples keep little of the style.
Bandai records a content in many styles, and model/motion/pairs.py puts each styled take on a
normal take's timeline by DTW: that aligned take is what a restyle that keeps the performer's
timing should output, the live task with a real answer. So a share of the pool's windows
holds, in place of the teacher's x0, that aligned take, with the style example drawn from
another clip of the target style (another content where the split has one), as at run time.

Half the transfer items have a normal take as content (the live task); the other half a
styled one, whose target is the normal take or a take of a third style composed through the
normal take (pairs.composed). Without the composed pairs every styled content had the normal
take as its target, and the first run's student learnt to read the direction from the content
and to "normalise" styled inputs whatever the example said (raw SRA on styled contents 44 ->
25 %). A smaller share are dcc items (style example of the content's own style, target = the
content), so "restyle as your own style" stays the identity.

Rows are the teacher pool's: content / x0 (W, 88) and style (W, 63) normalised, style_mask,
z (W, 88) the per-window noise the K-step points are built from (model/net/distill.py), plus
style_label, the output's style (what --style-weight's critic is asked to recognise).
Windows whose content or target runs past its clip's end (padding) are drawn again, so the
loss never fits a repeated last frame.
"""
from __future__ import annotations

import torch

KEYS = ("content", "style", "style_mask", "z", "x0")
LABEL = "style_label"  # (N,) long the output's style in ds.styles; -1 on teacher rows (the critic skips them)


def build_paired_pool(norm, ds, n: int, window: int, seed: int, dcc_share: float = 0.2, bs: int = 64,
                      progress: bool = True, compose: bool = True, normal_anchors: float = 0.5,
                      balance_styles: bool = False) -> dict[str, torch.Tensor]:
    """n windows: (1 - dcc_share) DTW-aligned transfer items, dcc_share dcc items -> pool rows (KEYS).
    compose=False: normal <-> styled pairs only, anchors drawn uniformly (the first paired stage's pool).
    balance_styles: transfer targets drawn uniformly over styles (PairSampler)."""
    from tqdm import tqdm

    from umsd_live.model.motion.sampler import PairSampler

    if not 0.0 <= dcc_share < 1.0:
        raise ValueError(f"dcc share must be in [0, 1), got {dcc_share}")
    sampler = PairSampler(ds, "train", window, seed=seed + 29, align="dtw", progress=progress, compose=compose,
                          normal_anchors=normal_anchors if compose else None, balance_styles=balance_styles)
    g = torch.Generator().manual_seed(seed + 31)
    parts: dict[str, list[torch.Tensor]] = {k: [] for k in KEYS + (LABEL,)}
    have = 0
    bar = tqdm(total=n, desc="paired pool", unit="window", disable=not progress)
    while have < n:
        b = sampler.sample(bs, kind="mixed", mix=(dcc_share, 0.0, 1.0 - dcc_share))
        full = b.content_mask.all(1) & b.target_mask.all(1)  # (bs,) no padded frame in either
        k = int(full.sum())
        if not k:
            continue
        content = norm.norm_motion(b.content[full].float())
        rows = (content, norm.norm_style(b.style_pos[full].float()), b.style_mask[full].bool(),
                torch.randn(content.shape, generator=g), norm.norm_motion(b.target[full].float()))
        for key, v in zip(KEYS, rows):
            parts[key].append(v)
        parts[LABEL].append(b.style_label[full].long())
        have += k
        bar.update(min(k, n - (have - k)))
    bar.close()
    return {k: torch.cat(v)[:n] for k, v in parts.items()}


def merge_pools(teacher: dict, paired: dict) -> dict:
    """The rows of both pools, teacher rows first (style label -1: a teacher sample has none)."""
    out = {k: torch.cat([teacher[k], paired[k]]) for k in KEYS}
    if LABEL in paired:
        none = torch.full((teacher["x0"].shape[0],), -1, dtype=torch.long)
        out[LABEL] = torch.cat([teacher.get(LABEL, none), paired[LABEL]])
    return out


def paired_rows(share: float, teacher_rows: int) -> int:
    """Paired windows so that they are `share` of the merged pool."""
    if not 0.0 <= share < 1.0:
        raise ValueError(f"--paired-share must be in [0, 1), got {share}")
    return int(round(teacher_rows * share / (1.0 - share)))


__all__ = ["KEYS", "LABEL", "build_paired_pool", "merge_pools", "paired_rows"]
