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

Shapes: B batch, W window frames; features are raw (un-normalised; ds.stats normalises).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

KINDS = {"dcc": 0, "dsc": 1}


def _to(obj, device):
    return type(obj)(**{f.name: getattr(obj, f.name).to(device) for f in fields(obj)})


@dataclass
class PairBatch:
    content: torch.Tensor  # (B, W, 88) float32 content clip A's motion features
    content_mask: torch.Tensor  # (B, W) bool, False on padding
    style_motion: torch.Tensor  # (B, W, 88) float32 style clip B's motion features (L_dsc target)
    style_pos: torch.Tensor  # (B, W, 63) float32 B's root-relative positions (style input)
    style_mask: torch.Tensor  # (B, W) bool
    contacts: torch.Tensor  # (B, W, 4) bool foot contacts of the target (A for dcc, B for dsc)
    target: torch.Tensor  # (B, W, 88) float32 the target: content where kind 0, style_motion where 1
    target_mask: torch.Tensor  # (B, W) bool
    content_label: torch.Tensor  # (B,) long A's content (= the output's content) in ds.contents
    style_label: torch.Tensor  # (B,) long B's style (= the output's style) in ds.styles
    kind: torch.Tensor  # (B,) long 0 = dcc, 1 = dsc
    content_clip: torch.Tensor  # (B,) long clip index of A
    style_clip: torch.Tensor  # (B,) long clip index of B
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

    def __init__(self, ds, split: str = "train", window: int = 60, seed: int = 0):
        super().__init__(ds, split, window, seed)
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
        # dsc partners: same content, different style (none for single-style contents)
        self.dsc_partners = {i: [j for j in by_content[clips[i].content] if clips[j].style != clips[i].style]
                             for i in self.idx}
        self.dsc_anchors = [i for i in self.idx if self.dsc_partners[i]]

    def _pick(self, kind: int) -> tuple[int, int]:
        if kind == 1:
            a = self.dsc_anchors[int(self.rng.integers(len(self.dsc_anchors)))]
            ps = self.dsc_partners[a]
        else:
            a = self.idx[int(self.rng.integers(len(self.idx)))]
            ps = self.dcc_partners[a]
        return a, ps[int(self.rng.integers(len(ps)))]

    def sample(self, batch_size: int, kind: str = "mixed") -> PairBatch:
        """kind "dcc", "dsc", or "mixed" (each item dcc or dsc with probability 1/2)."""
        if kind not in ("dcc", "dsc", "mixed"):
            raise ValueError(f"kind must be 'dcc', 'dsc' or 'mixed', got {kind!r}")
        if kind != "dcc" and not self.dsc_anchors:
            raise ValueError(f"split {self.split!r} has no content recorded in two styles: no dsc pairs")
        if kind == "mixed":
            kinds = (self.rng.random(batch_size) < 0.5).astype(np.int64)
        else:
            kinds = np.full(batch_size, KINDS[kind], np.int64)
        W = self.window
        cm = np.zeros((batch_size, W, 88), np.float32)
        sm = np.zeros((batch_size, W, 88), np.float32)
        sp = np.zeros((batch_size, W, 63), np.float32)
        cmask = np.zeros((batch_size, W), bool)
        smask = np.zeros((batch_size, W), bool)
        ccon = np.zeros((batch_size, W, 4), bool)
        scon = np.zeros((batch_size, W, 4), bool)
        meta = np.zeros((6, batch_size), np.int64)  # content_label, style_label, a, b, a0, b0
        for k in range(batch_size):
            a, b = self._pick(int(kinds[k]))
            a0, cm[k], _, ccon[k], cmask[k] = self._crop(a)
            b0, sm[k], sp[k], scon[k], smask[k] = self._crop(b)
            meta[:, k] = (self._content[a], self._style[b], a, b, a0, b0)
        is_dsc = kinds[:, None].astype(bool)  # (B, 1)
        target = np.where(is_dsc[..., None], sm, cm)
        t = torch.from_numpy
        return PairBatch(t(cm), t(cmask), t(sm), t(sp), t(smask),
                         t(np.where(is_dsc[..., None], scon, ccon)), t(target),
                         t(np.where(is_dsc, smask, cmask)), *(t(m.copy()) for m in meta[:2]),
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
