"""Motion analogies: one performer's take with another performer's style delta, time-aligned.

Why (issue "style a person recognises", docs/eval/paired_student.md, "Analogy rows"). A user's
style example comes from another performer than the one on stage. No take answers that
combination: dataset-2 never records its performers in dataset-1's styles, and the other way
round. The nearest answer is an analogy. For a take A and a normal take N and a styled take S of
the same content by another performer, A gets, frame by frame, S's style delta against N:

    q_out(i) = [q_S(m(k(i))) * q_N(k(i))^-1] * q_A(i)   per joint (the runtime's offset convention)
    hips height + (h_S - h_N), A's own root path

k: A -> N and m: N -> S by the paired measure's DTW (model/motion/pairs.py). The delta against
the example performer's own normal take cancels that performer's habits (how they hold the
body when walking normally), so what moves onto A is the style, not the performer. On the
evaluation's classifier such analogies read as the style 24 % of the time (13 % for styles only
dataset-1 records; benchmarks/style_analogy_probe.py), where the student restyling with a
dataset-1 example read as it 6 %.

Glossary: T_a frames of A, J joints.
"""
from __future__ import annotations

import numpy as np

from .pairs import REFERENCE_STYLE


def analogy(ds, aligned, a: int, n: int, s: int) -> np.ndarray:
    """Take a with the style delta of s against n (module docstring) -> (T_a, 88) raw features.
    aligned: a pairs.AlignedPairs holding the map (n, s)."""
    from . import pairs as P
    from . import quat_np as qn
    from .features import D_ROT

    off, Ta = int(ds.offsets[a]), int(ds.offsets[a + 1] - ds.offsets[a])
    xa = ds.motion[off:off + Ta].astype(np.float64)
    k, _ = P.align_pair(ds, a, n)  # (Ta,) n's frame for each frame of a
    ns = aligned.maps[(n, s)]
    m = np.interp(k, np.arange(len(ns)), ns)  # s's frame for each frame of a, through n
    # n and s on a's timeline, as the paired pool warps its targets (only rotations and height used)
    x_n, x_s = (P.warp_window(ds, jmap, b, 0, Ta, Ta)[0].astype(np.float64) for jmap, b in ((k, n), (m, s)))
    q_n, q_s = x_n[:, :D_ROT].reshape(Ta, -1, 4), x_s[:, :D_ROT].reshape(Ta, -1, 4)
    q = qn.mul(qn.mul(q_s, qn.conj(q_n)), xa[:, :D_ROT].reshape(Ta, -1, 4))
    q = np.where(q[..., :1] < 0, -q, q)
    root = xa[:, D_ROT:].copy()
    root[:, 3] += x_s[:, D_ROT + 3] - x_n[:, D_ROT + 3]  # the hips' height change; the path stays a's
    return np.concatenate([q.reshape(Ta, -1), root], 1).astype(np.float32)


def cross_triples(ds, aligned, split: str = "train") -> list[tuple[int, int, int]]:
    """Every (a, n, s) of the split with a a normal take of one dataset, n a normal take of the
    same content in another dataset and s a styled take aligned to n (aligned.partners):
    the analogies that put one dataset's styles on the other's performers, both directions.

    n must be within the transfer pairs' warp (sampler.MAX_WARP) of a's length: dataset-1's
    normal run is 24 frames against dataset-2's 68-80, and aligned to one of those its gait
    phase is lost (the analogy's hands then follow the input's fore-aft swing with a correlation
    of 0.17 in the worst tenth, against 0.74 for real dataset-2 pairs)."""
    from .sampler import MAX_WARP

    clips, idx = ds.clips, ds.indices(split)
    length = lambda i: int(ds.offsets[i + 1] - ds.offsets[i])  # noqa: E731
    normal: dict[tuple[str, str], list[int]] = {}
    for i in idx:
        if clips[i].style == REFERENCE_STYLE:
            normal.setdefault((clips[i].dataset, clips[i].content), []).append(i)
    out = []
    for (d, c), anchors in sorted(normal.items()):
        for (d2, c2), refs in sorted(normal.items()):
            if c2 != c or d2 == d:
                continue
            for n in refs:
                near = [a for a in anchors if 1 / MAX_WARP <= length(n) / length(a) <= MAX_WARP]
                for s in aligned.partners.get(n, []):
                    if clips[s].style != REFERENCE_STYLE and clips[s].dataset == d2:
                        out += [(a, n, s) for a in near]
    return out


__all__ = ["analogy", "cross_triples"]
