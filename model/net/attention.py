"""UMSD attention (paper eqs. 2-5): one-stream content/style feature exchange, producing the condition C.

    Z_u1 = [Z_c1, Z_s1]  position-encoded clean content rotations (B, T, 88) and clean style
                          positions (B, S, 63), each projected to width D
    stage 1 (eq. 2)      Z_s2 = Z_s1 + Attn(Q=Z_s1, KV=Z_c1),  Z_c2 = Z_c1 + Attn(Q=Z_c1, KV=Z_s1)
    stage 2 (eq. 3)      Z_s3 = Z_s2 + SelfAttn(Z_s2),         Z_c3 = Z_c2 + SelfAttn(Z_c2)
    stage 3 (eq. 4)      Z_c4 = Z_c3 + Attn(Q=Z_c3, KV=Z_s3)   (Z_s4 likewise)
    eq. 5                Z_out = Z_u1 + Linear(Z_u2),   Z_u2 = [Z_c4, Z_s4]

Decisions:
- The denoiser consumes only the content half of Z_out: token i of the denoiser input is
  aligned with content frame i (the denoised sequence always has the content window's length,
  including for L_dsc where the style clip is cut to the same window W). The style half
  reaches the content tokens through stages 1-3 (content queries the style stream, which has
  already queried the content); Z_s4 and Linear(Z_s4) would feed nothing, so they are not
  computed. The style stream keeps its own length S.
- Each attention has a pre-LayerNorm on its query and key/value tokens (per token: it never
  looks across time) and an inner residual, which eqs. 2-4 as printed do not have (eq. 5 keeps
  its outer one). Decision, measured: without it, stage 1 replaces every style token by a
  mixture of content values, so the style clip reaches the output only through attention
  weights; with a one-frame window (causal streaming) every style token becomes the same
  vector and the output did not depend on the style at all (difference 5e-7), and at
  training step 650 the spread of x0 over six style clips was a third of the spread over
  noise draws. The residual keeps each stream's own tokens in play, as in a standard
  transformer block.
- Positions: sinusoidal, counted from the start of the attention span: 0..T-1 offline, 0..H+L-1
  inside a streaming window, 0..S-1 for the style clip. So a window sees the same encodings
  wherever it sits in an endless stream.
- Streaming: the style tokens Z_s1 (projection + positions) are computed once per style clip
  (`encode_style` -> `StyleCache`); the stages that let style query content run per window,
  over the window's own H + L content frames only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


def sinusoid(pos: torch.Tensor, dim: int) -> torch.Tensor:
    """pos (...,) float -> (..., dim) sinusoidal encoding (Vaswani et al.)."""
    half = dim // 2
    freq = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=pos.dtype, device=pos.device) / half)
    a = pos[..., None] * freq
    return torch.cat((a.sin(), a.cos()), -1)


@dataclass(frozen=True)
class StyleCache:
    """Projected, position-encoded style tokens of one style clip per batch row: a value, made once
    per style by encode_style and shared by every stream of that style (frozen; the memo that keeps
    them, Stylizer._caches, is the stylizer's, not a stream's)."""

    z: torch.Tensor  # (B, S, D) Z_s1
    mask: torch.Tensor  # (B, S) bool, True = real frame

    def repeat_windows(self, n: int) -> "StyleCache":
        """(B, S, D) -> (B*n, S, D): the same style for each of n windows of a row."""
        return StyleCache(self.z.repeat_interleave(n, 0), self.mask.repeat_interleave(n, 0))


class Attention(nn.Module):
    """Multi-head attention with pre-LayerNorm on queries and keys/values; kv_mask (B, Tk) True = attend."""

    def __init__(self, d: int, heads: int, self_attn: bool = False):
        super().__init__()
        self.h = heads
        self.nq = nn.LayerNorm(d)
        self.nkv = self.nq if self_attn else nn.LayerNorm(d)
        self.q = nn.Linear(d, d)
        self.kv = nn.Linear(d, 2 * d)
        self.o = nn.Linear(d, d)

    def forward(self, xq: torch.Tensor, xkv: torch.Tensor, kv_mask: torch.Tensor | None = None) -> torch.Tensor:
        B, Tq, D = xq.shape
        Tk = xkv.shape[1]
        hd = D // self.h
        q = self.q(self.nq(xq)).view(B, Tq, self.h, hd).transpose(1, 2)  # (B, h, Tq, hd)
        k, v = self.kv(self.nkv(xkv)).view(B, Tk, 2, self.h, hd).permute(2, 0, 3, 1, 4)  # (B, h, Tk, hd)
        mask = None if kv_mask is None else kv_mask[:, None, None, :]
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # (B, h, Tq, hd)
        return self.o(y.transpose(1, 2).reshape(B, Tq, D))


class UMSDAttention(nn.Module):
    def __init__(self, d_motion: int, d_style: int, d: int, heads: int):
        super().__init__()
        self.d = d
        self.content_in = nn.Linear(d_motion, d)
        self.style_in = nn.Linear(d_style, d)
        self.c1, self.s1 = Attention(d, heads), Attention(d, heads)  # stage 1 (eq. 2)
        self.c2, self.s2 = Attention(d, heads, True), Attention(d, heads, True)  # stage 2 (eq. 3)
        self.c3 = Attention(d, heads)  # stage 3 (eq. 4), content queries only
        self.out = nn.Linear(d, d)  # eq. 5's linear

    def encode_style(self, style: torch.Tensor, mask: torch.Tensor | None = None) -> StyleCache:
        """style (B, S, 63) normalised root-relative positions -> cached Z_s1."""
        B, S, _ = style.shape
        if S < 1:
            raise ValueError("style clip has no frames")
        pos = torch.arange(S, dtype=style.dtype, device=style.device)
        z = self.style_in(style) + sinusoid(pos, self.d)  # (B, S, D)
        if mask is None:
            mask = torch.ones(B, S, dtype=torch.bool, device=style.device)
        return StyleCache(z, mask.bool())

    def forward(self, content: torch.Tensor, valid: torch.Tensor, style: StyleCache) -> torch.Tensor:
        """content (B, Tw, 88) normalised clean rotations of one span, valid (B, Tw) -> Z_out content half (B, Tw, D)."""
        Tw = content.shape[1]
        pos = torch.arange(Tw, dtype=content.dtype, device=content.device)
        zc1 = self.content_in(content) + sinusoid(pos, self.d)  # (B, Tw, D)
        zs1 = style.z
        zc2 = zc1 + self.c1(zc1, zs1, style.mask)
        zs2 = zs1 + self.s1(zs1, zc1, valid)  # style queries this span's content only
        zc3 = zc2 + self.c2(zc2, zc2, valid)
        zs3 = zs2 + self.s2(zs2, zs2, style.mask)
        zc4 = zc3 + self.c3(zc3, zs3, style.mask)
        return zc1 + self.out(zc4)
