"""The paired measure (DESIGN.md section 7): an output against a real take of its target style.

Bandai dataset-2 records every content in every one of its 7 styles 8 times. A case is a
dataset-2 normal take of some content (the input), a target style that dataset-2 holds, a
style example (a validation clip of that style and, where one exists, of another content, as
evaluate.make_pairs picks it), a target take (that content in that style, the validation take
where there is one) and a second take of the same content and style (the "real" row).

Alignment. The target take is aligned to the input's timeline by dynamic time warping on
root-relative, heading-free joint positions (metrics.body_frame, cm) and velocities (cm/s,
times VEL_SCALE = 0.1 s, so a joint moving 1 m/s costs like 10 cm of pose difference). The
frame cost is the RMS joint distance. Both ends are anchored (every take starts and ends at
rest) and the path is kept inside a Sakoe-Chiba band around the diagonal of the two lengths
(BAND = 0.2 of the clip in normalised time): styled takes run 0.5-3x as long as the normal
one (an elderly raise-up lasts 160 frames against 54), so the band follows the length ratio
instead of a fixed frame count. Each input frame's aligned target is the mean of the target
frames the path matches to it.

Paired error: mean joint position error in body heights (BODY_HEIGHT, floor to the Head
joint at rest, 141.5 cm) of an output against the aligned target, divided by the same error of
the unchanged input. 1.0 = no better than copying the input (the identity row is exactly 1.0),
a still pose scores well above 1, and a second real take of the target style, aligned the same
way, scores about 0.6. An output off the input's timeline (the copy-the-style-clip baseline)
is compared over the frames both have.

Liveliness on the locomotion cases: planted ratio, toe-height and hand-swing spread of the
output relative to the input's (metrics.foot_stats / pool_foot_stats); a still pose is near 0.

Glossary: T input frames, S target frames, J joints.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import metrics as M
from umsd_live.model.motion.skeleton import JOINTS, OFFSETS

BAND = 0.2  # Sakoe-Chiba half-width, fraction of normalised time
VEL_SCALE = 0.1  # s: velocity (cm/s) -> cm in the alignment features
BODY_HEIGHT = float(OFFSETS[0, 1] + sum(np.linalg.norm(OFFSETS[JOINTS.index(n)])
                                        for n in ("Spine", "Chest", "Neck", "Head")))  # cm, floor to Head
LOCOMOTION = ("walk", "run", "dash", "walk-back", "walk-left", "walk-right", "walk-turn-left", "walk-turn-right")
PAIRED_DATASET = "dataset-2"


def is_locomotion(content: str) -> bool:
    return content in LOCOMOTION or content.startswith("walk-turn-")


# --------------------------------------------------------------------------------------- DTW

def align_features(pos: np.ndarray, fps: float) -> np.ndarray:
    """World positions (T, J, 3) -> (T, 2J, 3): body-frame positions and scaled velocities (cm)."""
    b = M.body_frame(pos)  # (T, J, 3)
    v = np.gradient(b, axis=0) * fps * VEL_SCALE if len(b) > 1 else np.zeros_like(b)
    return np.concatenate([b, v], 1)


def cost_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, K, 3), (S, K, 3) -> (T, S) RMS distance over the K points."""
    a, b = a.reshape(len(a), -1), b.reshape(len(b), -1)
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None] - 2.0 * a @ b.T  # (T, S)
    return np.sqrt(np.clip(d2, 0.0, None) * 3.0 / a.shape[1])


def band_mask(T: int, S: int, band: float = BAND) -> np.ndarray:
    """(T, S) bool: |i / (T-1) - j / (S-1)| <= band, widened to keep a connected path."""
    u = np.arange(T)[:, None] / max(T - 1, 1)
    w = np.arange(S)[None] / max(S - 1, 1)
    band = max(band, 1.0 / max(min(T, S) - 1, 1))  # one step of the shorter clip always fits
    return np.abs(u - w) <= band + 1e-12


def _backtrack(D: np.ndarray) -> np.ndarray:
    i, j = D.shape[0] - 1, D.shape[1] - 1
    path = [(i, j)]
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            dg, up, lf = D[i - 1, j - 1], D[i - 1, j], D[i, j - 1]
            if dg <= up and dg <= lf:  # ties: the diagonal
                i, j = i - 1, j - 1
            elif up <= lf:
                i -= 1
            else:
                j -= 1
        path.append((i, j))
    return np.array(path[::-1])


def dtw(cost: np.ndarray, band: float = BAND) -> tuple[float, np.ndarray]:
    """Cost (T, S) -> (total cost, path (P, 2) of (i, j) from (0, 0) to (T-1, S-1)).

    Steps (1, 0), (0, 1), (1, 1), each adding the cost of the cell it enters:
    D[i, j] = c[i, j] + min(D[i-1, j], D[i-1, j-1], D[i, j-1]). One row at a time: with
    A[k] = min(D[i-1, k], D[i-1, k-1]) and the row's prefix sums P[j] = c[i, 0] + ... + c[i, j],
    unrolling the horizontal steps gives D[i, j] = P[j] + min_{k <= j} (A[k] - P[k-1]), a
    running minimum, so a row is a few vector operations over its band.
    """
    T, S = cost.shape
    m = band_mask(T, S, band)
    D = np.full((T, S), np.inf)
    for i in range(T):
        cols = np.flatnonzero(m[i])
        lo, hi = int(cols[0]), int(cols[-1]) + 1  # the band is one run of columns per row
        c = cost[i, lo:hi]
        if i == 0:
            A = np.full(hi - lo, np.inf)
            if lo == 0:
                A[0] = 0.0  # the path starts at (0, 0)
        else:
            prev = D[i - 1]
            A = np.minimum(prev[lo:hi], prev[lo - 1:hi - 1] if lo > 0 else np.r_[np.inf, prev[:hi - 1]])
        P = np.cumsum(c)
        D[i, lo:hi] = P + np.minimum.accumulate(A - np.r_[0.0, P[:-1]])
    return float(D[-1, -1]), _backtrack(D)


def dtw_ref(cost: np.ndarray, band: float = BAND) -> tuple[float, np.ndarray]:
    """Row-by-row loop twin of dtw (for tests)."""
    T, S = cost.shape
    m = band_mask(T, S, band)
    D = np.full((T, S), np.inf)
    for i in range(T):
        for j in range(S):
            if not m[i, j]:
                continue
            if i == 0 and j == 0:
                D[i, j] = cost[i, j]
                continue
            prev = min(D[i - 1, j] if i else np.inf, D[i, j - 1] if j else np.inf,
                       D[i - 1, j - 1] if i and j else np.inf)
            D[i, j] = cost[i, j] + prev
    return float(D[-1, -1]), _backtrack(D)


def align_to(inp: np.ndarray, target: np.ndarray, fps: float, band: float = BAND) -> np.ndarray:
    """World positions of input (T, J, 3) and target (S, J, 3) -> the target's body-frame
    positions on the input's timeline (T, J, 3): frame t is the mean of the target frames
    the DTW path matches to input frame t."""
    _, path = dtw(cost_matrix(align_features(inp, fps), align_features(target, fps)), band)
    b = M.body_frame(target)
    out = np.zeros((len(inp),) + b.shape[1:])
    np.add.at(out, path[:, 0], b[path[:, 1]])
    return out / np.bincount(path[:, 0], minlength=len(inp))[:, None, None]


def pose_error(a: np.ndarray, b: np.ndarray) -> float:
    """Mean joint distance (body heights) between body-frame positions (n, J, 3) and (n, J, 3)."""
    return float(np.linalg.norm(a - b, axis=-1).mean() / BODY_HEIGHT)


def paired_ratio(out: np.ndarray, inp: np.ndarray, aligned: np.ndarray) -> tuple[float, float, float]:
    """Body-frame positions of an output (T', J, 3) and its input (T, J, 3), the aligned target
    (T, J, 3) -> (ratio, output error, input error), over the first min(T', T) frames."""
    n = min(len(out), len(inp))
    e_out, e_in = pose_error(out[:n], aligned[:n]), pose_error(inp[:n], aligned[:n])
    return e_out / max(e_in, 1e-12), e_out, e_in


# --------------------------------------------------------------------------------------- cases

@dataclass
class PairedCase:
    content: int  # dataset clip index: a dataset-2 normal take (the input)
    style: int  # style example clip index (target style)
    target: int  # the same content in the target style
    second: int  # another take of the same content and style (-1: none)

    def describe(self, ds) -> dict:
        name = lambda i: ds.clips[i].path.rsplit("/", 1)[-1] if i >= 0 else None  # noqa: E731
        return {"content_clip": name(self.content), "style_clip": name(self.style),
                "target_clip": name(self.target), "second_clip": name(self.second),
                "content": ds.clips[self.content].content, "target_style": ds.clips[self.target].style}


def make_paired_cases(ds, n: int, seed: int = 0, example_dataset: str | None = None) -> list[PairedCase]:
    """Up to n deterministic cases, balanced over the target styles (round robin, each style's
    contents in a seeded order). The input is a validation dataset-2 normal take; the target
    is the validation take of (content, style) where one exists; the style example is a
    validation clip of the style, of another content where one exists. example_dataset: the
    example only from that dataset's validation clips (dataset-1: an example recorded by
    another performer than the input's); a style it has no validation clip of is left out."""
    if n <= 0:
        return []
    rng = np.random.default_rng(seed)
    val = sorted(ds.indices("val"))
    takes: dict[tuple[str, str], list[int]] = {}
    for i, c in enumerate(ds.clips):
        if c.dataset == PAIRED_DATASET:
            takes.setdefault((c.content, c.style), []).append(i)
    inputs = {ds.clips[i].content: i for i in val
              if ds.clips[i].dataset == PAIRED_DATASET and ds.clips[i].style == "normal"}
    styles = sorted({s for (_, s) in takes if s != "normal"})
    by_style: dict[str, list[tuple[str, int, int]]] = {}
    for s in styles:
        contents = [c for c in sorted(inputs) if (c, s) in takes]
        for c in (contents[k] for k in rng.permutation(len(contents))):
            own = takes[(c, s)]
            target = next((i for i in own if ds.clips[i].split == "val"), own[0])
            others = [i for i in own if i != target]
            second = others[int(rng.integers(0, len(others)))] if others else -1
            by_style.setdefault(s, []).append((c, target, second))
    val_of_style: dict[str, list[int]] = {}
    for i in val:
        if example_dataset is None or ds.clips[i].dataset == example_dataset:
            val_of_style.setdefault(ds.clips[i].style, []).append(i)
    cases: list[PairedCase] = []
    for k in range(max((len(v) for v in by_style.values()), default=0)):
        for s in styles:
            if len(cases) == n or k >= len(by_style.get(s, [])) or s not in val_of_style:
                continue
            c, target, second = by_style[s][k]
            pool = [i for i in val_of_style[s] if ds.clips[i].content != c] or val_of_style[s]
            cases.append(PairedCase(inputs[c], pool[int(rng.integers(0, len(pool)))], target, second))
    return cases


class PairedSet:
    """Cases with their input and aligned targets computed once, shared by every row."""

    def __init__(self, cases: list[PairedCase], ds, fps: float):
        self.cases, self.fps = cases, fps
        self.inputs = [ds.features[c.content].vector() for c in cases]  # (T, 88) raw, uncropped
        self.in_pos = [M.world_positions(x) for x in self.inputs]
        self.aligned, self.second_pos = [], []
        for c, p in zip(cases, self.in_pos):
            self.aligned.append(align_to(p, M.world_positions(ds.features[c.target].vector()), fps))
            self.second_pos.append(M.world_positions(ds.features[c.second].vector()) if c.second >= 0 else None)
        self.styles = [ds.clips[c.target].style for c in cases]
        self.loco = [is_locomotion(ds.clips[c.content].content) for c in cases]

    def score(self, out_pos: list[np.ndarray | None]) -> dict:
        """World positions of each case's output (None: no output for it) -> the paired columns."""
        return self._score([None if p is None else M.body_frame(p) for p in out_pos], out_pos)

    def score_real(self) -> dict:
        """The "real" row: the second take of each case's target, aligned the same way."""
        bodies = [None if p is None else align_to(self.in_pos[k], p, self.fps) for k, p in enumerate(self.second_pos)]
        return self._score(bodies, self.second_pos)

    def _score(self, bodies: list[np.ndarray | None], live_pos: list[np.ndarray | None]) -> dict:
        """bodies: body-frame outputs on the input's timeline; live_pos: world positions for liveliness."""
        keep = [k for k, b in enumerate(bodies) if b is not None]
        if not keep:
            return {"paired": None}
        r = [paired_ratio(bodies[k], M.body_frame(self.in_pos[k]), self.aligned[k]) for k in keep]
        ratios = np.array([x[0] for x in r])
        styles = np.array([self.styles[k] for k in keep])
        live = M.pool_foot_stats([M.foot_stats(live_pos[k], self.in_pos[k], self.fps) for k in keep],
                                 [self.loco[k] for k in keep])
        return {"paired": float(ratios.mean()), "paired_n": len(keep),
                "paired_err": float(np.mean([x[1] for x in r])), "paired_err_input": float(np.mean([x[2] for x in r])),
                "paired_by_style": {s: float(ratios[styles == s].mean()) for s in sorted(set(styles))},
                "paired_live_planted": live["planted_ratio_loco"], "paired_live_toe": live["live_toe"],
                "paired_live_hand": live["live_hand"], "paired_n_loco": live["n_loco"]}


__all__ = ["BAND", "VEL_SCALE", "BODY_HEIGHT", "LOCOMOTION", "is_locomotion", "align_features", "cost_matrix",
           "band_mask", "dtw", "dtw_ref", "align_to", "pose_error", "paired_ratio", "PairedCase",
           "make_paired_cases", "PairedSet"]
