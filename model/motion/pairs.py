"""Time-aligned transfer pairs: a take of one style on the timeline of another take of the same content.

The training twin of the paired measure (model/eval/paired.py, DESIGN.md section 7). Bandai
dataset-2 records every content in each of its styles several times. For every normal take A
of a content and every styled take B of that content in the same dataset and split, dynamic
time warping (paired.dtw on root-relative, heading-free joint positions and velocities: the
measure's own alignment features, band and cost) matches B's frames to A's. That one path
gives both directions: B on A's timeline (content normal, target styled: the live task) and
A on B's timeline (content styled, target normal).

Warp map (decision). For each frame i of the anchor, j(i) = the mean of the partner frames
the path matches to i (as paired.align_to does), smoothed by a SMOOTH-frame moving average
(odd reflection at the ends) so the local rate dj/di is not a 0/2 staircase. The target at frame i interpolates the
partner's features linearly at j(i) (quaternions lerped between neighbouring frames and
re-normalised); its per-frame root velocities (vx, vz, yaw rate) are scaled by the local rate,
clipped to [1/MAX_RATE, MAX_RATE], so the target travels along the anchor's timeline. Contacts
take the nearest partner frame.

Cost: one DTW is ~20-40 ms on this CPU; a dataset's training split has a few thousand
(normal, styled) pairs, so the maps are computed once and cached (np.savez, no pickle) beside
the dataset cache, keyed by the dataset cache key, the split and ALIGN_VERSION.

Glossary: T anchor frames, S partner frames, J joints.
"""
from __future__ import annotations

import hashlib
import os
import sys
import time
from pathlib import Path

import numpy as np

ALIGN_VERSION = 2  # 2: odd-reflected ends in the smoothing
SMOOTH = 5  # frames: moving average of the warp map
MAX_RATE = 4.0  # partner frames per anchor frame, at most (and 1/MAX_RATE at least)
REFERENCE_STYLE = "normal"


def align_features_of(ds, i: int) -> np.ndarray:
    """Clip i -> (T, 2J, 3) DTW features: body-frame positions and scaled velocities (cm), as
    paired.align_features computes them from world positions (ds.style_pos is the body frame)."""
    from umsd_live.model.eval.paired import VEL_SCALE

    a, b = int(ds.offsets[i]), int(ds.offsets[i + 1])
    p = ds.style_pos[a:b].reshape(b - a, -1, 3).astype(np.float64)
    v = np.gradient(p, axis=0) * ds.fps * VEL_SCALE if len(p) > 1 else np.zeros_like(p)
    return np.concatenate([p, v], 1)


def path_maps(path: np.ndarray, T: int, S: int) -> tuple[np.ndarray, np.ndarray]:
    """DTW path (P, 2) of (i, j) -> j(i) (T,) and i(j) (S,): mean matched frame, smoothed."""
    def mean_map(src, dst, n):
        m = np.bincount(src, weights=dst.astype(np.float64), minlength=n) / np.bincount(src, minlength=n)
        if n >= SMOOTH:
            k = SMOOTH // 2
            # odd reflection at the ends keeps a straight map straight (a constant pad bends it)
            pad = np.concatenate([2 * m[0] - m[k:0:-1], m, 2 * m[-1] - m[-2:-k - 2:-1]])
            m = np.convolve(pad, np.ones(SMOOTH) / SMOOTH, mode="valid")
        return np.clip(m, 0, None).astype(np.float32)
    return mean_map(path[:, 0], path[:, 1], T), mean_map(path[:, 1], path[:, 0], S)


def align_pair(ds, a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Clips a, b -> (b's frame for each frame of a (Ta,), a's frame for each frame of b (Tb,))."""
    from umsd_live.model.eval.paired import cost_matrix, dtw

    fa, fb = align_features_of(ds, a), align_features_of(ds, b)
    _, path = dtw(cost_matrix(fa, fb))
    return path_maps(path, len(fa), len(fb))


def candidate_pairs(ds, split: str) -> list[tuple[int, int]]:
    """(normal take, styled take) of the same dataset and content, both in the split, sorted."""
    idx = ds.indices(split)
    normal: dict[tuple[str, str], list[int]] = {}
    for i in idx:
        c = ds.clips[i]
        if c.style == REFERENCE_STYLE:
            normal.setdefault((c.dataset, c.content), []).append(i)
    out = []
    for j in idx:
        c = ds.clips[j]
        if c.style != REFERENCE_STYLE:
            out += [(i, j) for i in normal.get((c.dataset, c.content), [])]
    return sorted(out)


class AlignedPairs:
    """Warp maps of every candidate pair, both directions: maps[(anchor, partner)] -> (T_anchor,) float32.

    partners[anchor] lists the partners of each anchor (styled takes for a normal anchor and
    normal takes for a styled one), in a fixed order.
    """

    def __init__(self, maps: dict[tuple[int, int], np.ndarray]):
        self.maps = maps
        self.partners: dict[int, list[int]] = {}
        for a, b in sorted(maps):
            self.partners.setdefault(a, []).append(b)

    @staticmethod
    def build(ds, split: str = "train", cache_dir: str | os.PathLike | None = None, progress: bool = True,
              pairs: list[tuple[int, int]] | None = None) -> "AlignedPairs":
        """Compute (or read from the cache) the maps of `pairs` (default: candidate_pairs(ds, split))."""
        pairs = candidate_pairs(ds, split) if pairs is None else sorted(pairs)
        path = _cache_path(ds, split, pairs, cache_dir)
        if path is not None and path.is_file():
            try:
                with np.load(path) as z:
                    flat_ab, flat_ba, n_a, n_b = z["ab"], z["ba"], z["n_a"], z["n_b"]
                return AlignedPairs(_unflatten(pairs, flat_ab, flat_ba, n_a, n_b))
            except (OSError, KeyError, ValueError) as e:
                print(f"umsd: ignoring unreadable alignment cache {path}: {e}", file=sys.stderr)
        t0 = time.perf_counter()
        ab, ba = [], []
        from tqdm import tqdm
        for a, b in tqdm(pairs, desc=f"DTW pairs ({split})", unit="pair", disable=not progress, leave=False):
            m_ab, m_ba = align_pair(ds, a, b)
            ab.append(m_ab)
            ba.append(m_ba)
        if progress and pairs:
            print(f"umsd: aligned {len(pairs)} {split} pairs by DTW in {time.perf_counter() - t0:.0f} s",
                  file=sys.stderr)
        if path is not None and pairs:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(".tmp.npz")
                np.savez(tmp, ab=np.concatenate(ab), ba=np.concatenate(ba),
                         n_a=np.array([len(x) for x in ab]), n_b=np.array([len(x) for x in ba]))
                os.replace(tmp, path)
            except OSError as e:
                print(f"umsd: could not write the alignment cache {path}: {e}", file=sys.stderr)
        maps = {}
        for (a, b), m_ab, m_ba in zip(pairs, ab, ba):
            maps[(a, b)], maps[(b, a)] = m_ab, m_ba
        return AlignedPairs(maps)


def composed(aligned: AlignedPairs, ds, split: str = "train") -> AlignedPairs:
    """The maps plus styled -> styled ones through a normal take: for styled takes b1, b2 of one
    content and dataset with different styles and a normal take a aligned to both,
    j_{b1->b2}(i) = j_{a->b2}(j_{b1->a}(i)) (linear interpolation between a's frames), the first
    normal take (in sorted order) as the pivot. Why: with only normal <-> styled pairs a styled
    content always has the normal take as its target, so a network can learn "styled input ->
    normal output" from the content alone and ignore the style example; the composed pairs give
    every (content style, target style) combination the data has."""
    clips = ds.clips
    keep = set(ds.indices(split))
    normal_of: dict[int, list[int]] = {}  # styled take -> its normal partners
    for (a, b) in aligned.maps:
        if a in keep and b in keep and clips[a].style == REFERENCE_STYLE and clips[b].style != REFERENCE_STYLE:
            normal_of.setdefault(b, []).append(a)
    groups: dict[tuple[str, str], list[int]] = {}
    for b in sorted(normal_of):
        groups.setdefault((clips[b].dataset, clips[b].content), []).append(b)
    maps = dict(aligned.maps)
    for takes in groups.values():
        for b1 in takes:
            for b2 in takes:
                if clips[b1].style == clips[b2].style:
                    continue
                common = sorted(set(normal_of[b1]) & set(normal_of[b2]))
                if not common:
                    continue
                a = common[0]
                to_a, a_to_b2 = aligned.maps[(b1, a)], aligned.maps[(a, b2)]
                maps[(b1, b2)] = np.interp(to_a, np.arange(len(a_to_b2)), a_to_b2).astype(np.float32)
    return AlignedPairs(maps)


def _unflatten(pairs, flat_ab, flat_ba, n_a, n_b) -> dict:
    if len(n_a) != len(pairs):
        raise ValueError("pair count differs")
    maps = {}
    oa, ob = np.concatenate([[0], np.cumsum(n_a)]), np.concatenate([[0], np.cumsum(n_b)])
    for k, (a, b) in enumerate(pairs):
        maps[(a, b)], maps[(b, a)] = flat_ab[oa[k]:oa[k + 1]], flat_ba[ob[k]:ob[k + 1]]
    return maps


def _cache_path(ds, split: str, pairs, cache_dir) -> Path | None:
    from . import dscache

    if ds.cache_path is None and cache_dir is None:
        base = dscache.cache_dir(None)
    else:
        base = Path(cache_dir) if cache_dir is not None else Path(ds.cache_path).parent
    lens = [int(ds.offsets[i + 1] - ds.offsets[i]) for i in range(len(ds.clips))]
    blob = repr((ALIGN_VERSION, SMOOTH, split, pairs, lens, [c.path for c in ds.clips])).encode()
    return base / f"align_{hashlib.sha1(blob).hexdigest()[:16]}.npz"


def warp_window(ds, jmap: np.ndarray, b: int, a0: int, window: int, Ta: int):
    """Partner b's frames at j(a0 .. a0+W-1) (module doc) -> motion (W, 88), contacts (W, 4), mask (W,)."""
    from .features import D_ROT

    ia = np.arange(a0, a0 + window)
    mask = ia < Ta
    ia = np.minimum(ia, Ta - 1)
    Tb = int(ds.offsets[b + 1] - ds.offsets[b])
    j = np.clip(jmap[ia].astype(np.float64), 0, Tb - 1)
    j0 = np.floor(j).astype(np.int64)
    j1 = np.minimum(j0 + 1, Tb - 1)
    f = (j - j0)[:, None]
    off = int(ds.offsets[b])
    m0, m1 = ds.motion[j0 + off], ds.motion[j1 + off]
    q0, q1 = m0[:, :D_ROT].reshape(window, -1, 4), m1[:, :D_ROT].reshape(window, -1, 4)
    q1 = np.where((q0 * q1).sum(-1, keepdims=True) < 0, -q1, q1)  # same hemisphere before lerp
    q = q0 * (1 - f[..., None]) + q1 * f[..., None]
    q /= np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-8)
    motion = np.concatenate([q.reshape(window, D_ROT), m0[:, D_ROT:] * (1 - f) + m1[:, D_ROT:] * f], 1)
    rate = np.gradient(jmap.astype(np.float64))[ia] if len(jmap) > 1 else np.ones(window)
    motion[:, D_ROT:D_ROT + 3] *= np.clip(rate, 1 / MAX_RATE, MAX_RATE)[:, None]  # vx, vz, yaw rate
    near = np.rint(j).astype(np.int64) + off
    return motion.astype(np.float32), ds.contact_frames[near], mask


__all__ = ["ALIGN_VERSION", "SMOOTH", "MAX_RATE", "align_features_of", "path_maps", "align_pair",
           "candidate_pairs", "AlignedPairs", "composed", "warp_window"]
