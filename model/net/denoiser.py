"""The UMSD network: UMSD attention (condition C) + Motion Style Mamba denoiser (paper eqs. 6-9).

    D_in   = concat(m_t, MLP(t), Z_out)                                   (eq. 6)
    D^0    = Lin(D_in)
    D_r^i  = Norm(Phi+(mu(Lin(D^{i-1}))) + Phi-(mu(Lin(D^{i-1}))))        (eq. 7, i = 1..3)
    D^i    = Norm(Lin(D^{i-1})) + D_r^i
    D_res  = Lin(D_in) + D^3
    sigma  = Norm(Lin(D_res)) + MHA(Lin(D_res))                            (eq. 8)
    D_out  = FFN(sigma) + Norm(sigma)                                      (eq. 9)
    x0_hat = Lin(D_out)                    (x0 prediction, paper 3.4)

Decisions (see also ssm.py, attention.py, diffusion.py):
- Denoised variable: one per-frame vector x (88 = 21 heading-free quats + root track),
  normalised with the dataset's mean/std (saved in the checkpoint). Both L_dcc and L_dsc
  denoise this variable; positions come from FK of the output (losses.py).
- Phi+/Phi- are Mamba blocks; each block's in_proj is eq. 7's inner Lin and its causal conv
  is mu. The backward block runs on the time-reversed span, so its conv is causal in reversed
  time (as in Vision Mamba).
- Norm: config norm="layer" (default) normalises each frame over channels and never looks
  across time, so it streams; norm="instance" is the paper's InstanceNorm over the frames of
  the span (the whole clip offline; masked to real frames).
- Streaming structure (the runtime of issue #4 builds on it): the stream is cut into windows
  of hop H; each window may look ahead L content frames.
    * the forward SSM is causal over the whole stream and carries its state (scan state +
      conv tail) from window to window; over a window's lookahead frames it continues from
      the window's boundary state, and that continuation is thrown away (the next window
      recomputes those frames with its own inputs);
    * the backward SSM, the MHA and the content side of UMSD attention see only the window's
      H frames + its L lookahead frames;
    * in lookahead frames the noisy input m_t is not known yet; the network is fed
      sqrt(alpha_bar_t) * content_norm there (deterministic; the same in training and
      streaming), i.e. the noise-free mean of q(x_t | x0 = content).
  `forward(..., hop=H, lookahead=L)` computes all windows of a clip at once (the golden
  reference and the training path); `step_window` computes one window recurrently with an
  explicit `DenoiserState`; hop=None is the offline model (one span = the whole clip).
- Residual parameterisation (config residual = true; not in the paper): the diffused variable
  is the residual z0 = (x0 - c) / s from the content c in the normalised feature space (s =
  residual_scale), and the network's head predicts z0_hat; `forward` and `step_window` still
  return x0_hat = c + s * z0_hat, so the losses on x0 (eqs. 10-12) and every caller that wants
  x0 are unchanged. In the paper's terms: eq. 1 runs on z instead of m (x_t -> z_t =
  sqrt(ab_t) z0 + sqrt(1 - ab_t) eps), eq. 6 feeds z_t where it fed m_t, and the x0 prediction
  of 3.4 becomes x0_hat = c + s * Lin(D_out); eqs. 2-5 and 7-9 are untouched. A zero head gives
  x0_hat = c: copying the input is the starting point, and the capacity goes to the style's
  change. Samplers step z (`to_diffused` / `from_diffused`); the lookahead stand-in for z_t is
  the noise-free mean of q(z_t | z0 = 0), i.e. 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from .attention import Attention, StyleCache, UMSDAttention, sinusoid
from .config import UMSDConfig
from .diffusion import make_alpha_bar
from .ssm import Mamba, SSMState


@dataclass(frozen=True)
class DenoiserState:
    """Streaming state of the denoiser: one forward-SSM state per MSM iteration."""

    ssm: tuple[SSMState, ...]  # each h (B, E, N), conv (B, E, d_conv-1)

    def detach(self) -> "DenoiserState":
        return DenoiserState(tuple(s.detach() for s in self.ssm))


class Norm(nn.Module):
    """LayerNorm over channels per frame, or InstanceNorm over the real frames of each span."""

    def __init__(self, d: int, kind: str):
        super().__init__()
        self.kind = kind
        self.ln = nn.LayerNorm(d) if kind == "layer" else None
        if kind == "instance":
            self.weight = nn.Parameter(torch.ones(d))
            self.bias = nn.Parameter(torch.zeros(d))

    def forward(self, x: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        if self.ln is not None:
            return self.ln(x)
        m = valid[..., None].to(x.dtype)  # (B, Tw, 1)
        n = m.sum(1, keepdim=True).clamp_min(1)
        mean = (x * m).sum(1, keepdim=True) / n
        var = (((x - mean) * m) ** 2).sum(1, keepdim=True) / n
        return (x - mean) / (var + 1e-5).sqrt() * self.weight + self.bias


def _reverse_index(valid: torch.Tensor) -> torch.Tensor:
    """(B, Tw) bool (real frames first) -> index that reverses the real frames and keeps padding last."""
    n = valid.sum(1, keepdim=True)  # (B, 1)
    i = torch.arange(valid.shape[1], device=valid.device)[None]
    return torch.where(i < n, n - 1 - i, i)  # an involution


class MSMIteration(nn.Module):
    """One of the three iterations of eq. 7."""

    def __init__(self, c: UMSDConfig):
        super().__init__()
        kw = dict(d_state=c.d_state, d_conv=c.d_conv, expand=c.expand, dt_rank=c.dt_rank, chunk=c.chunk)
        self.fwd = Mamba(c.d_model, **kw)
        self.bwd = Mamba(c.d_model, **kw)
        self.norm_r = Norm(c.d_model, c.norm)
        self.skip = nn.Linear(c.d_model, c.d_model)
        self.norm_s = Norm(c.d_model, c.norm)


class UMSDNet(nn.Module):
    def __init__(self, config: UMSDConfig):
        super().__init__()
        c = self.config = config
        D = c.d_model
        self.attn = UMSDAttention(c.d_motion, c.d_style, D, c.n_heads)
        self.time_mlp = nn.Sequential(nn.Linear(c.d_time, c.d_time), nn.SiLU(), nn.Linear(c.d_time, c.d_time))
        d_in = c.d_motion + c.d_time + D
        self.lin0 = nn.Linear(d_in, D)
        self.msm = nn.ModuleList(MSMIteration(c) for _ in range(c.n_msm))
        self.lin_res = nn.Linear(d_in, D)
        self.lin_a, self.lin_b = nn.Linear(D, D), nn.Linear(D, D)
        self.norm_a = Norm(D, c.norm)
        self.mha = Attention(D, c.n_heads, self_attn=True)  # pre-LayerNorm per frame, SDPA
        self.ffn = nn.Sequential(nn.Linear(D, c.ff_mult * D), nn.GELU(), nn.Linear(c.ff_mult * D, D))
        self.norm_o = Norm(D, c.norm)
        self.head = nn.Linear(D, c.d_motion)
        self.register_buffer("sqrt_ab", make_alpha_bar(c.diffusion_steps, c.schedule).sqrt().float(), persistent=False)

    # ------------------------------------------------------------------ public API
    def to_diffused(self, x0: torch.Tensor, content: torch.Tensor) -> torch.Tensor:
        """x0 (normalised, B, T, 88) -> the diffused variable: x0 itself, or (x0 - content) / s (residual)."""
        c = self.config
        return (x0 - content) / c.residual_scale if c.residual else x0

    def from_diffused(self, z: torch.Tensor, content: torch.Tensor) -> torch.Tensor:
        """The inverse of to_diffused."""
        c = self.config
        return content + c.residual_scale * z if c.residual else z

    def _lookahead_stand_in(self, t: torch.Tensor, cw: torch.Tensor, H: int) -> torch.Tensor:
        """cw (B, nW, Wn, 88) -> what lookahead frames feed as the noisy input (module docstring)."""
        if self.config.residual:
            return torch.zeros_like(cw[:, :, H:])
        return self.sqrt_ab.to(cw.dtype)[t].view(-1, 1, 1, 1) * cw[:, :, H:]

    def encode_style(self, style: torch.Tensor, mask: torch.Tensor | None = None) -> StyleCache:
        """style (B, S, 63) normalised style positions -> StyleCache (projected once per clip)."""
        if style.dim() != 3 or style.shape[-1] != self.config.d_style:
            raise ValueError(f"style must be (B, S, {self.config.d_style}), got {tuple(style.shape)}")
        return self.attn.encode_style(style, mask)

    def zero_state(self, batch: int, dtype=torch.float32, device=None) -> DenoiserState:
        return DenoiserState(tuple(it.fwd.zero_state(batch, dtype, device) for it in self.msm))

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, content: torch.Tensor, style: torch.Tensor | StyleCache,
                hop: int | None = None, lookahead: int = 0, style_mask: torch.Tensor | None = None) -> torch.Tensor:
        """Whole clip at once: x_t, content (B, T, 88) normalised, t (B,), style (B, S, 63) -> x0_hat (B, T, 88).

        hop=None: offline, one bidirectional span over all T frames (lookahead ignored).
        hop=H: the block-causal streaming computation (module docstring), all windows in parallel.
        """
        B, T, _ = x_t.shape
        if content.shape != x_t.shape:
            raise ValueError(f"content {tuple(content.shape)} must match x_t {tuple(x_t.shape)}")
        cache = style if isinstance(style, StyleCache) else self.encode_style(style, style_mask)
        if hop is None:
            hop, lookahead = T, 0
        if hop < 1 or lookahead < 0:
            raise ValueError(f"hop must be >= 1 and lookahead >= 0, got {hop}, {lookahead}")
        H, L = hop, lookahead
        nW = -(-T // H)
        idx = torch.arange(nW, device=x_t.device)[:, None] * H + torch.arange(H + L, device=x_t.device)  # (nW, H+L)
        valid = idx < T
        idx = idx.clamp(max=T - 1)
        cw = content[:, idx]  # (B, nW, H+L, 88)
        la = self._lookahead_stand_in(t, cw, H)  # lookahead stand-in for m_t
        xw = torch.cat((x_t[:, idx[:, :H]], la), 2)
        out, _ = self._core(xw, cw, valid, t, cache, self.zero_state(B, x_t.dtype, x_t.device), T, H)
        return out[:, :, :H].reshape(B, nW * H, -1)[:, :T]

    def step_window(self, x_t: torch.Tensor, t: torch.Tensor, content_window: torch.Tensor, style_cache: StyleCache,
                    state: DenoiserState) -> tuple[torch.Tensor, DenoiserState]:
        """One streaming window: x_t (B, h, 88) noisy frames of the window's hop, t (B,),
        content_window (B, h + l, 88) the same frames plus l <= L lookahead frames (normalised),
        style_cache from encode_style, state from the previous window (zero_state at the start)
        -> x0_hat (B, h, 88), new state. The state passed in is not modified."""
        B, h, _ = x_t.shape
        if content_window.shape[0] != B or content_window.shape[1] < h:
            raise ValueError(f"content_window {tuple(content_window.shape)} must cover the window's {h} frames")
        cw = content_window[:, None]  # (B, 1, h+l, 88)
        la = self._lookahead_stand_in(t, cw, h)
        xw = torch.cat((x_t[:, None], la), 2)
        valid = torch.ones(1, cw.shape[2], dtype=torch.bool, device=x_t.device)
        out, new = self._core(xw, cw, valid, t, style_cache, state, h, h)
        return out[:, 0, :h], new

    # ------------------------------------------------------------------ shared computation
    def _core(self, xw, cw, valid, t, cache: StyleCache, state: DenoiserState, T: int, H: int):
        """xw, cw (B, nW, Wn, 88) window inputs, valid (nW, Wn), T real frames covered by the hops, hop H.

        The first H = Wn - L positions of every window are its hop; the hops tile frames 0..T-1.
        Returns outputs (B, nW, Wn, 88) and the forward-SSM state after frame T-1.
        """
        B, nW, Wn, _ = xw.shape
        L = Wn - H
        BW = B * nW
        vmask = valid[None].expand(B, nW, Wn).reshape(BW, Wn)
        temb = self.time_mlp(sinusoid(t.to(xw.dtype), self.config.d_time))  # (B, d_time)
        zc = self.attn(cw.reshape(BW, Wn, -1), vmask, cache.repeat_windows(nW))  # (BW, Wn, D)
        d_in = torch.cat((xw.reshape(BW, Wn, -1), temb.repeat_interleave(nW * Wn, 0).view(BW, Wn, -1), zc), -1)
        rev = _reverse_index(vmask)  # (BW, Wn)
        ends = (torch.arange(nW, device=xw.device) * H + H).clamp(max=T) - 1  # last hop frame of each window
        d = self.lin0(d_in)  # D^0
        new_states = []
        for it, st in zip(self.msm, state.ssm):
            # forward SSM: causal over the tiled hops, then each window's lookahead from its boundary state
            hop_seq = d.view(B, nW, Wn, -1)[:, :, :H].reshape(B, nW * H, -1)[:, :T]
            y_h, st_new, kept = it.fwd(hop_seq, st, keep=ends if L > 0 else None)
            y_h = F.pad(y_h, (0, 0, 0, nW * H - T)).view(B, nW, H, -1)
            if L > 0:
                s0 = SSMState(kept.h.reshape(BW, *kept.h.shape[2:]), kept.conv.reshape(BW, *kept.conv.shape[2:]))
                y_l, _, _ = it.fwd(d.view(B, nW, Wn, -1)[:, :, H:].reshape(BW, L, -1), s0)
                y_f = torch.cat((y_h, y_l.view(B, nW, L, -1)), 2).view(BW, Wn, -1)
            else:
                y_f = y_h.reshape(BW, Wn, -1)
            new_states.append(st_new)
            # backward SSM: inside each window, reversed over its real frames (padding stays last)
            g = rev[..., None].expand_as(d)
            y_b = torch.gather(it.bwd(torch.gather(d, 1, g))[0], 1, g)
            d = it.norm_s(it.skip(d), vmask) + it.norm_r(y_f + y_b, vmask)  # eq. 7
        d_res = self.lin_res(d_in) + d
        a = self.lin_b(d_res)
        mha = self.mha(a, a, vmask)  # within the window only
        sigma = self.norm_a(self.lin_a(d_res), vmask) + mha  # eq. 8
        d_out = self.ffn(sigma) + self.norm_o(sigma, vmask)  # eq. 9
        out = self.head(d_out).view(B, nW, Wn, -1)  # x0_hat, or z0_hat when residual
        return self.from_diffused(out, cw), DenoiserState(tuple(new_states))
