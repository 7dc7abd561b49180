"""Batch samplers over a MotionDataset: the clip pairs of the paper's losses, and single windows.

Paper 3.4. L_dcc (eq. 10): content clip A and style clip B share the SAME style (B with a
different content whenever the split has one), and the target is A itself. L_dsc (eq. 11):
A and B share the SAME content with a DIFFERENT style, and the target is B (the style clip's
own rotation features). Content and style windows are cropped independently from their
clips; clips shorter than the window are padded by repeating their last frame, with a mask
that is False on padding so losses can ignore it.

A is drawn uniformly over the split's clips (for L_dsc: over the clips whose content has
another style in the split, e.g. not dataset-1 `kick`, which exists in `normal` only), B
uniformly over A's partners. Everything comes from one numpy Generator seeded at
construction, so a seed fixes the whole sequence of batches.

Transfer pairs (kind "xfer", not in the paper; decision): the paper's two kinds never show
the network the task it is used for. In L_dcc the style example shares A's style; in L_dsc
the style example IS the target (same crop), so the network can learn "copy the style input
when the contents match", a case that never occurs at inference, where content and style
example differ in both content and style. An xfer item is the inference task with a real
answer: A (content c, style s1) gives the content, an example C of style s2 with another
content (where the split has one) gives the style, and the target is B, the same content c
performed in style s2. A and B are different takes with their own timing, so B is linearly
time-warped onto A's window (frame i of A's clip <-> frame i (Tb-1)/(Ta-1) of B's, nearest
frame) and B's per-frame root velocities are scaled by the warp rate, so the target moves
along A's timeline. The warp is approximate (step phases drift for cyclic motion); the
position/velocity losses see the warped target too.

align="dtw" (configs/residual.toml) replaces that linear warp: the xfer pairs become the
(normal take, styled take) pairs of one content and dataset, both directions, and B is put on
A's timeline by the dynamic time warping of the paired measure (model/motion/pairs.py), so
steps and gestures line up frame by frame. Their style example C is drawn as before.
compose=True adds styled -> styled pairs, each through a normal take (pairs.composed).

Shapes: B batch, W window frames; features are raw (un-normalised; ds.stats normalises).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

KINDS = {"dcc": 0, "dsc": 1, "xfer": 2}
MAX_WARP = 1.5  # xfer pairs: target clip length within [1/1.5, 1.5] x the content clip's


def _to(obj, device):
    return type(obj)(**{f.name: getattr(obj, f.name).to(device) for f in fields(obj)})


@dataclass
class PairBatch:
    content: torch.Tensor  # (B, W, 88) float32 content clip A's motion features
    content_mask: torch.Tensor  # (B, W) bool, False on padding
    style_motion: torch.Tensor  # (B, W, 88) float32 style clip B's motion features (L_dsc target)
    style_pos: torch.Tensor  # (B, W, 63) float32 B's root-relative positions (style input)
    style_mask: torch.Tensor  # (B, W) bool, False on the style input's padding
    contacts: torch.Tensor  # (B, W, 4) bool foot contacts of the target (A for dcc, B for dsc)
    target: torch.Tensor  # (B, W, 88) float32 the target: content where kind 0, style_motion where 1
    target_mask: torch.Tensor  # (B, W) bool
    content_label: torch.Tensor  # (B,) long A's content (= the output's content) in ds.contents
    style_label: torch.Tensor  # (B,) long B's style (= the output's style) in ds.styles
    kind: torch.Tensor  # (B,) long 0 = dcc, 1 = dsc, 2 = xfer
    content_clip: torch.Tensor  # (B,) long clip index of A
    style_clip: torch.Tensor  # (B,) long clip index of B (of the style example C for xfer)
    content_start: torch.Tensor  # (B,) long first frame of A's window
    style_start: torch.Tensor  # (B,) long first frame of B's window

    def to(self, device) -> "PairBatch":
        return _to(self, device)


@dataclass
class WindowBatch:
    motion: torch.Tensor  # (B, W, 88) float32
    style_pos: torch.Tensor  # (B, W, 63) float32
    mask: torch.Tensor  # (B, W) bool
    contacts: torch.Tensor  # (B, W, 4) bool
    content_label: torch.Tensor  # (B,) long
    style_label: torch.Tensor  # (B,) long
    clip: torch.Tensor  # (B,) long
    start: torch.Tensor  # (B,) long

    def to(self, device) -> "WindowBatch":
        return _to(self, device)


class _Base:
    def __init__(self, ds, split: str = "train", window: int = 60, seed: int = 0):
        if window < 1:
            raise ValueError(f"window must be >= 1 frame, got {window}")
        self.ds, self.split, self.window = ds, split, int(window)
        self.idx = ds.indices(split)
        if not self.idx:
            raise ValueError(f"no clips in split {split!r} (of {len(ds.clips)} clips)")
        self.rng = np.random.default_rng(seed)
        self._content = {i: ds.contents.index(ds.clips[i].content) for i in self.idx}
        self._style = {i: ds.styles.index(ds.clips[i].style) for i in self.idx}

    def _crop(self, i: int):
        start = self.ds.random_start(i, self.window, self.rng)
        return (start, *self.ds.window(i, start, self.window))


class PairSampler(_Base):
    """Draws (content A, style B) pairs for L_dcc / L_dsc; `sample(B, kind)` -> PairBatch."""

    def __init__(self, ds, split: str = "train", window: int = 60, seed: int = 0, align: str = "linear",
                 aligned=None, progress: bool = False, compose: bool = False, normal_anchors: float | None = None,
                 balance_styles: bool = False, balance_examples: bool = False, balance_dcc: bool = False):
        super().__init__(ds, split, window, seed)
        if align not in ("linear", "dtw"):
            raise ValueError(f"align must be 'linear' or 'dtw', got {align!r}")
        self.align = align
        clips = ds.clips
        by_style: dict[str, list[int]] = {}
        by_content: dict[str, list[int]] = {}
        for i in self.idx:
            by_style.setdefault(clips[i].style, []).append(i)
            by_content.setdefault(clips[i].content, []).append(i)
        # dcc partners: same style, different content; else same style, another clip; else A
        self.dcc_partners: dict[int, list[int]] = {}
        for i in self.idx:
            same = by_style[clips[i].style]
            p = [j for j in same if clips[j].content != clips[i].content]
            self.dcc_partners[i] = p or [j for j in same if j != i] or [i]
        # balance_dcc: dcc items draw a content uniformly, then a clip of it. Drawn by clip, the
        # contents recorded only once and only in `normal` (punch, kick, slash, dance, call, respond:
        # 6 of 631 training clips) were 1 % of the dcc items, 1 window of the pool in 500, and the
        # student, restyling a punch as `normal`, dropped the guard (hands 40 cm off:
        # benchmarks/content_hold_probe.py)
        self._dcc_contents = [by_content[c] for c in sorted(by_content)] if balance_dcc else None
        # dsc partners: same content, different style (none for single-style contents)
        self.dsc_partners = {i: [j for j in by_content[clips[i].content] if clips[j].style != clips[i].style]
                             for i in self.idx}
        self.dsc_anchors = [i for i in self.idx if self.dsc_partners[i]]
        self._len = {i: int(ds.offsets[i + 1] - ds.offsets[i]) for i in self.idx}
        # xfer partners: dsc partners whose length is within MAX_WARP of A's (a 3x warp would turn
        # a slow "old" walk into a 3x-speed target); anchors without one take no xfer items
        ok = lambda a, b: 1 / MAX_WARP <= self._len[b] / self._len[a] <= MAX_WARP  # noqa: E731
        self.xfer_partners = {i: [j for j in self.dsc_partners[i] if ok(i, j)] for i in self.dsc_anchors}
        self.xfer_anchors = [i for i in self.dsc_anchors if self.xfer_partners[i]]
        self.aligned = None
        if align == "dtw":
            from .pairs import AlignedPairs

            self.aligned = aligned if aligned is not None else AlignedPairs.build(ds, split, progress=progress)
            if compose:  # styled -> styled pairs too (pairs.composed)
                from .pairs import composed

                self.aligned = composed(self.aligned, ds, split)
            keep = set(self.idx)
            self.xfer_partners = {a: [b for b in ps if b in keep] for a, ps in self.aligned.partners.items()
                                  if a in keep}
            self.xfer_anchors = sorted(a for a, ps in self.xfer_partners.items() if ps)
        # normal_anchors: the share of xfer items whose content is a normal take (the live task:
        # a performer restyled); None = anchors drawn uniformly (then ~13 % of them are normal)
        self.normal_anchors = normal_anchors
        if normal_anchors is not None:
            if not 0.0 <= normal_anchors <= 1.0:
                raise ValueError(f"normal_anchors must be in [0, 1], got {normal_anchors}")
            from .pairs import REFERENCE_STYLE

            normal = [a for a in self.xfer_anchors if clips[a].style == REFERENCE_STYLE]
            self._anchor_sets = (normal, [a for a in self.xfer_anchors if clips[a].style != REFERENCE_STYLE])
        # balance_styles: xfer items draw the target style uniformly, then an anchor with a take of
        # it, then one of those takes. Drawn by anchor, dataset-2's 8 takes per (content, style)
        # give each of its 6 styles ~14 % of the items and each of dataset-1's 8 own styles (one
        # take each) ~1 % (docs/eval/paired_student.md, stage 5).
        # balance_examples: an xfer item's style example comes from each dataset that records the
        # style equally often (then a clip of it, of another content where there is one). Drawn
        # uniformly over the clips, a dataset-2 target's example was a dataset-1 clip one time in
        # eight, and the student, given one at run time, barely restyled (paired 0.96 with
        # dataset-1 examples against 0.76 with the cases' own: docs/eval/paired_student.md)
        self._example_sets = None
        if balance_examples:
            self._example_sets = {}
            for i, cands in self.dcc_partners.items():
                by_ds: dict[str, list[int]] = {}
                for j in cands:
                    by_ds.setdefault(clips[j].dataset, []).append(j)
                self._example_sets[i] = [by_ds[k] for k in sorted(by_ds)]
        self._by_style = None
        if balance_styles:
            sets = self._anchor_sets if normal_anchors is not None else (self.xfer_anchors,)
            self._by_style = tuple(self._style_index(anchors) for anchors in sets)

    def _warped(self, a: int, a0: int, b: int):
        """B's frames on A's window timeline (see module doc): motion, contacts, mask."""
        if self.aligned is not None:
            from .pairs import warp_window

            return warp_window(self.ds, self.aligned.maps[(a, b)], b, a0, self.window, self._len[a])
        W, Ta, Tb = self.window, self._len[a], self._len[b]
        r = (Tb - 1) / max(Ta - 1, 1)  # B frames per A frame
        ia = np.arange(a0, a0 + W)
        mask = ia < Ta
        rows = np.clip(np.rint(np.minimum(ia, Ta - 1) * r).astype(np.int64), 0, Tb - 1)
        off = int(self.ds.offsets[b])
        motion = self.ds.motion[rows + off].copy()
        motion[:, 84:87] *= r  # vx, vz, yaw rate per frame follow the warp (height does not)
        return motion, self.ds.contact_frames[rows + off], mask

    def _style_index(self, anchors: list[int]) -> list[list[tuple[int, list[int]]]]:
        """Per target style (sorted by label): [(anchor, its xfer partners of that style)]."""
        index: dict[int, list[tuple[int, list[int]]]] = {}
        for a in anchors:
            by: dict[int, list[int]] = {}
            for b in self.xfer_partners[a]:
                by.setdefault(self._style[b], []).append(b)
            for st, ps in by.items():
                index.setdefault(st, []).append((a, ps))
        return [index[st] for st in sorted(index)]

    def _pick(self, kind: int) -> tuple[int, int]:
        if kind == 2:
            which, anchors = 0, self.xfer_anchors
            if self.normal_anchors is not None and all(self._anchor_sets):
                which = 0 if self.rng.random() < self.normal_anchors else 1
                anchors = self._anchor_sets[which]
            if self._by_style is not None and self._by_style[which]:
                styles = self._by_style[which]
                entries = styles[int(self.rng.integers(len(styles)))]
                a, ps = entries[int(self.rng.integers(len(entries)))]
                return a, ps[int(self.rng.integers(len(ps)))]
            a = anchors[int(self.rng.integers(len(anchors)))]
            ps = self.xfer_partners[a]
        elif kind == 1:
            a = self.dsc_anchors[int(self.rng.integers(len(self.dsc_anchors)))]
            ps = self.dsc_partners[a]
        elif self._dcc_contents is not None:
            clips = self._dcc_contents[int(self.rng.integers(len(self._dcc_contents)))]
            a = clips[int(self.rng.integers(len(clips)))]
            ps = self.dcc_partners[a]
        else:
            a = self.idx[int(self.rng.integers(len(self.idx)))]
            ps = self.dcc_partners[a]
        return a, ps[int(self.rng.integers(len(ps)))]

    def sample(self, batch_size: int, kind: str = "mixed", mix: tuple[float, float, float] | None = None) -> PairBatch:
        """kind "dcc", "dsc", "xfer", or "mixed": each item drawn with probabilities
        mix = (p_dcc, p_dsc, p_xfer) (default (0.5, 0.5, 0), the paper's two kinds)."""
        if kind not in ("dcc", "dsc", "xfer", "mixed"):
            raise ValueError(f"kind must be 'dcc', 'dsc', 'xfer' or 'mixed', got {kind!r}")
        mix = (0.5, 0.5, 0.0) if mix is None else tuple(float(p) for p in mix)
        if len(mix) != 3 or min(mix) < 0 or sum(mix) <= 0:
            raise ValueError(f"mix must be three non-negative probabilities (dcc, dsc, xfer), got {mix}")
        if (kind == "dsc" or (kind == "mixed" and mix[1] > 0)) and not self.dsc_anchors:
            raise ValueError(f"split {self.split!r} has no content recorded in two styles: no dsc pairs")
        if (kind == "xfer" or (kind == "mixed" and mix[2] > 0)) and not self.xfer_anchors:
            raise ValueError(f"split {self.split!r} has no content recorded in two styles at similar "
                             f"lengths (within {MAX_WARP}x): no xfer pairs")
        if kind == "mixed":
            p = np.asarray(mix) / sum(mix)
            kinds = self.rng.choice(3, size=batch_size, p=p).astype(np.int64)
        else:
            kinds = np.full(batch_size, KINDS[kind], np.int64)
        W = self.window
        cm = np.zeros((batch_size, W, 88), np.float32)
        sm = np.zeros((batch_size, W, 88), np.float32)
        sp = np.zeros((batch_size, W, 63), np.float32)
        cmask = np.zeros((batch_size, W), bool)
        smask = np.zeros((batch_size, W), bool)
        tmask = np.zeros((batch_size, W), bool)
        ccon = np.zeros((batch_size, W, 4), bool)
        scon = np.zeros((batch_size, W, 4), bool)
        meta = np.zeros((6, batch_size), np.int64)  # content_label, style_label, a, b, a0, b0
        for k in range(batch_size):
            a, b = self._pick(int(kinds[k]))
            a0, cm[k], _, ccon[k], cmask[k] = self._crop(a)
            if kinds[k] == 2:  # xfer: target B warped onto A's window, style from example C
                sm[k], scon[k], tmask[k] = self._warped(a, a0, b)
                cands = self.dcc_partners[b]  # b's style, another content where there is one
                if self._example_sets is not None:
                    sets = self._example_sets[b]
                    cands = sets[int(self.rng.integers(len(sets)))]
                c = cands[int(self.rng.integers(len(cands)))]
                b0, _, sp[k], _, smask[k] = self._crop(c)
                meta[:, k] = (self._content[a], self._style[b], a, c, a0, b0)
                continue
            b0, sm[k], sp[k], scon[k], smask[k] = self._crop(b)
            tmask[k] = smask[k] if kinds[k] == 1 else cmask[k]
            meta[:, k] = (self._content[a], self._style[b], a, b, a0, b0)
        is_dsc = kinds[:, None] > 0  # (B, 1): the target is style_motion (dsc and xfer)
        target = np.where(is_dsc[..., None], sm, cm)
        t = torch.from_numpy
        return PairBatch(t(cm), t(cmask), t(sm), t(sp), t(smask),
                         t(np.where(is_dsc[..., None], scon, ccon)), t(target),
                         t(tmask), *(t(m.copy()) for m in meta[:2]),
                         t(kinds), *(t(m.copy()) for m in meta[2:]))


class WindowSampler(_Base):
    """Single random windows of the split's clips (classifiers, autoencoding, identity runs)."""

    def sample(self, batch_size: int) -> WindowBatch:
        W = self.window
        mo = np.zeros((batch_size, W, 88), np.float32)
        sp = np.zeros((batch_size, W, 63), np.float32)
        mask = np.zeros((batch_size, W), bool)
        con = np.zeros((batch_size, W, 4), bool)
        meta = np.zeros((4, batch_size), np.int64)
        for k in range(batch_size):
            i = self.idx[int(self.rng.integers(len(self.idx)))]
            s, mo[k], sp[k], con[k], mask[k] = self._crop(i)
            meta[:, k] = (self._content[i], self._style[i], i, s)
        t = torch.from_numpy
        return WindowBatch(t(mo), t(sp), t(mask), t(con), *(t(m.copy()) for m in meta))


__all__ = ["KINDS", "PairBatch", "WindowBatch", "PairSampler", "WindowSampler"]
