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
FREE = "free"  # (N,) bool an unpaired row (build_free_rows): x0 is the content, no target take


def build_paired_pool(norm, ds, n: int, window: int, seed: int, dcc_share: float = 0.2, bs: int = 64,
                      progress: bool = True, compose: bool = True, normal_anchors: float = 0.5,
                      balance_styles: bool = False, balance_examples: bool = False,
                      balance_dcc: bool = False) -> dict[str, torch.Tensor]:
    """n windows: (1 - dcc_share) DTW-aligned transfer items, dcc_share dcc items -> pool rows (KEYS).
    compose=False: normal <-> styled pairs only, anchors drawn uniformly (the first paired stage's pool).
    balance_styles: transfer targets drawn uniformly over styles; balance_examples: their style
    examples drawn uniformly over the datasets that record the style; balance_dcc: dcc items drawn
    uniformly over the contents (PairSampler)."""
    from tqdm import tqdm

    from umsd_live.model.motion.sampler import PairSampler

    if not 0.0 <= dcc_share < 1.0:
        raise ValueError(f"dcc share must be in [0, 1), got {dcc_share}")
    sampler = PairSampler(ds, "train", window, seed=seed + 29, align="dtw", progress=progress, compose=compose,
                          normal_anchors=normal_anchors if compose else None, balance_styles=balance_styles,
                          balance_examples=balance_examples, balance_dcc=balance_dcc)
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


def build_free_rows(norm, ds, n: int, window: int, seed: int, same_dataset: bool = True) -> dict[str, torch.Tensor]:
    """n unpaired transfer windows, the combinations no take answers (--free-share): a training
    window of any content and style as content, the target style S drawn uniformly over the
    styles the split has, the example a window of another S clip (of another content where there
    is one), the content from a dataset that has takes of S (same_dataset). x0 holds the
    content: no target exists, so the loss keeps the content there (weight --free-keep) and
    asks the style critic for S (model/net/distill.py). FREE marks these rows."""
    import numpy as np

    rng = np.random.default_rng(seed + 37)
    g = torch.Generator().manual_seed(seed + 41)
    idx = ds.indices("train")
    by_style: dict[int, list[int]] = {}
    for i in idx:
        by_style.setdefault(ds.styles.index(ds.clips[i].style), []).append(i)
    styles = sorted(by_style)
    if len(styles) < 2:
        raise ValueError(f"free rows need two styles in the training split, found {len(styles)}")
    # the content clips for each target style S: another style, from a dataset that records S
    # (same_dataset). A dataset-2 walk asked for a dataset-1-only style pushed the output towards
    # dataset-1's performers as much as towards the style (CRA 78 -> 62 %), since the critic
    # cannot tell the two apart on those styles
    contents = {}
    for S in styles:
        where = {ds.clips[i].dataset for i in by_style[S]}
        contents[S] = [i for i in idx if ds.clips[i].style != ds.styles[S]
                       and (not same_dataset or ds.clips[i].dataset in where)]
    styles = [S for S in styles if contents[S]]  # a style no other clip can be restyled into is left out
    if not styles:
        raise ValueError("free rows: no training clip has a style another clip could be restyled into")
    rows: dict[str, list] = {k: [] for k in KEYS + (LABEL, FREE)}
    while len(rows[LABEL]) < n:
        S = styles[int(rng.integers(len(styles)))]
        others = contents[S]
        a = others[int(rng.integers(len(others)))]
        ex = [i for i in by_style[S] if ds.clips[i].content != ds.clips[a].content] or by_style[S]
        b = ex[int(rng.integers(len(ex)))]
        motion, _, _, mask = ds.window(a, ds.random_start(a, window, rng), window)
        _, spos, _, smask = ds.window(b, ds.random_start(b, window, rng), window)
        if not mask.all():  # padded content: drawn again, as the paired rows are
            continue
        c = norm.norm_motion(torch.from_numpy(np.ascontiguousarray(motion)).float())
        for key, v in zip(KEYS, (c, norm.norm_style(torch.from_numpy(np.ascontiguousarray(spos)).float()),
                                 torch.from_numpy(smask.copy()).bool(), torch.randn(c.shape, generator=g), c)):
            rows[key].append(v)
        rows[LABEL].append(S)
        rows[FREE].append(True)
    out = {k: torch.stack(rows[k]) for k in KEYS}
    out[LABEL] = torch.tensor(rows[LABEL], dtype=torch.long)
    out[FREE] = torch.tensor(rows[FREE], dtype=torch.bool)
    return out


def build_analogy_rows(norm, ds, n: int, window: int, seed: int, aligned=None,
                       unrecorded_only: bool = False) -> dict[str, torch.Tensor]:
    """n transfer windows that restyle one dataset's performer with the other dataset's style
    (--analogy-share): the content a normal take a, the target the analogy of a with a styled
    take s against a normal take n of the same content in the other dataset
    (model/motion/analogy.py), the example another clip of s's style from s's dataset (of another
    content where there is one), as a user's example comes from another performer. The target
    style is drawn uniformly, then the content's dataset, then a triple. A real answer exists for
    none of these combinations; the analogy keeps a's timing, root path and plants and takes only
    the style's delta from the other performer, so the student learns to move the style, not the
    performer.
    unrecorded_only: only the styles the content's dataset has no take of (where no real pair
    can speak), so a style with real pairs keeps their targets alone."""
    import numpy as np

    from umsd_live.model.motion.analogy import analogy, cross_triples
    from umsd_live.model.motion.pairs import AlignedPairs

    aligned = aligned if aligned is not None else AlignedPairs.build(ds, "train", progress=False)
    clips = ds.clips
    length = lambda i: int(ds.offsets[i + 1] - ds.offsets[i])  # noqa: E731
    # per target style, per dataset of the content: a style both datasets record gets half its
    # rows on each dataset's performers (drawn by triple, dataset-1's single normal take would
    # take 7 in 8 of them, against dataset-2's seven normal takes of each shared style's delta)
    by_style: dict[str, dict[str, list[tuple[int, int, int]]]] = {}
    recorded = {(clips[i].dataset, clips[i].style) for i in ds.indices("train")}
    for t in cross_triples(ds, aligned, "train"):
        if unrecorded_only and (clips[t[0]].dataset, clips[t[2]].style) in recorded:
            continue
        if length(t[0]) >= window:  # a shorter content would need padding, which the loss must not fit
            by_style.setdefault(clips[t[2]].style, {}).setdefault(clips[t[0]].dataset, []).append(t)
    if not by_style:
        raise ValueError(f"analogy rows: no normal take of {window}+ frames shares its content with a normal and a "
                         "styled take of another dataset in the training split")
    styles = sorted(by_style)
    same: dict[tuple[str, str], list[int]] = {}  # (style, dataset) -> its training clips, the examples' pool
    for i in ds.indices("train"):
        same.setdefault((clips[i].style, clips[i].dataset), []).append(i)
    rng = np.random.default_rng(seed + 43)
    g = torch.Generator().manual_seed(seed + 47)
    cache: dict[tuple[int, int, int], np.ndarray] = {}
    rows: dict[str, list] = {k: [] for k in KEYS + (LABEL,)}
    for _ in range(n):
        S = styles[int(rng.integers(len(styles)))]
        where = sorted(by_style[S])
        ts = by_style[S][where[int(rng.integers(len(where)))]]
        a, nn, s = t = ts[int(rng.integers(len(ts)))]
        if t not in cache:
            cache[t] = analogy(ds, aligned, a, nn, s)
        pool = same[(S, clips[s].dataset)]
        ex = [i for i in pool if clips[i].content != clips[a].content] or pool
        b = ex[int(rng.integers(len(ex)))]
        a0 = ds.random_start(a, window, rng)
        motion, _, _, _ = ds.window(a, a0, window)
        _, spos, _, smask = ds.window(b, ds.random_start(b, window, rng), window)
        c = norm.norm_motion(torch.from_numpy(np.ascontiguousarray(motion)).float())
        x0 = norm.norm_motion(torch.from_numpy(np.ascontiguousarray(cache[t][a0:a0 + window])).float())
        for key, v in zip(KEYS, (c, norm.norm_style(torch.from_numpy(np.ascontiguousarray(spos)).float()),
                                 torch.from_numpy(smask.copy()).bool(), torch.randn(c.shape, generator=g), x0)):
            rows[key].append(v)
        rows[LABEL].append(ds.styles.index(S))
    out = {k: torch.stack(rows[k]) for k in KEYS}
    out[LABEL] = torch.tensor(rows[LABEL], dtype=torch.long)
    return out


def merge_pools(teacher: dict, paired: dict) -> dict:
    """The rows of both pools, teacher rows first (style label -1: a teacher sample has none;
    FREE false where a pool has no such column)."""
    out = {k: torch.cat([teacher[k], paired[k]]) for k in KEYS}
    na, nb = teacher["x0"].shape[0], paired["x0"].shape[0]
    if LABEL in paired or LABEL in teacher:
        out[LABEL] = torch.cat([teacher.get(LABEL, torch.full((na,), -1, dtype=torch.long)),
                                paired.get(LABEL, torch.full((nb,), -1, dtype=torch.long))])
    if FREE in paired or FREE in teacher:
        out[FREE] = torch.cat([teacher.get(FREE, torch.zeros(na, dtype=torch.bool)),
                               paired.get(FREE, torch.zeros(nb, dtype=torch.bool))])
    return out


def paired_rows(share: float, teacher_rows: int) -> int:
    """Paired windows so that they are `share` of the merged pool."""
    if not 0.0 <= share < 1.0:
        raise ValueError(f"--paired-share must be in [0, 1), got {share}")
    return int(round(teacher_rows * share / (1.0 - share)))


__all__ = ["FREE", "KEYS", "LABEL", "build_analogy_rows", "build_free_rows", "build_paired_pool", "merge_pools", "paired_rows"]
