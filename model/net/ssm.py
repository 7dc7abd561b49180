"""Selective state-space layer (Mamba, Gu & Dao 2023), the Phi+/Phi- of the MSM block (paper eq. 7).

One set of weights, three paths:
  - `forward_ref`  plain sequential loop over frames: the reference twin, read it first;
  - `forward`      chunked scan (training / offline): inside chunks of `chunk` frames the
                   recurrence is solved in closed form with a cumulative sum of log-decays,
                   across chunks a short loop carries the state;
  - `step`         one frame, explicit `SSMState` in and out (streaming).
Tests (tests/test_net_ssm.py) check that all three agree and that a sequence run in pieces
with the state carried equals one pass.

Block, per frame (glossary: B batch, T frames, D model width, E inner width, N state size):
    x, z  = in_proj(u)                          # (B, T, E) each; z is the gate branch
    x     = silu(causal depthwise conv1d(x))    # kernel d_conv; the paper's mu(.) in eq. 7
    delta = softplus(dt_proj(x_proj_dt(x)))     # (B, T, E) input-dependent step
    Bm,Cm = x_proj(x)                           # (B, T, N) input-dependent B, C
    A     = -exp(A_log)                         # (E, N) diagonal, negative
    h_t   = exp(dA_t) * h_{t-1} + delta_t * Bm_t * x_t,   dA_t = max(delta_t * A, -DA_MAX)
    y_t   = <Cm_t, h_t> + Dskip * x_t
    out   = out_proj(y * silu(z))

Numerical safety of the chunked scan (decision): inside a chunk the closed form is
    h_t = exp(S_t) * (h_0 + sum_{s<=t} exp(-S_s) b_s),   S_t = sum_{s<=t} dA_s  (<= 0),
which overflows when -S reaches ~88 in float32. The per-frame log-decay is therefore clamped
to at least -DA_MAX = -4 (the state keeps at least 1.8 % of itself per frame, a full reset
still takes two frames), and the chunk is at most 16 frames, so |S| <= 64 and exp(+-S) stays
inside float32's range. The clamp is part of the model: the reference loop and `step` apply it
too, so all three paths compute the same function. Errors of the cumulative sum are relative
to its largest term, i.e. to the size of h itself, so no cancellation blows up.

Streaming state (decision): `SSMState.conv` holds the last d_conv-1 *pre-conv* inputs x
(oldest first) and `SSMState.h` the scan state; both are exact, so windows fed one after
another give the numbers of one long scan.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

DA_MAX = 4.0  # max per-frame log-decay; see module docstring
MAX_CHUNK = 16  # 16 * DA_MAX = 64 < 88 (float32 exp range)


def _cumsum2(x: torch.Tensor) -> torch.Tensor:
    """Cumulative sum over the chunk's frames, x (B, nc, Tc, E, N): the reference (eval mode)."""
    return torch.cumsum(x, 2)


def _chunk_cumsum(x: torch.Tensor) -> torch.Tensor:
    """The same cumulative sum as one batched matrix product with the (Tc, Tc) lower-triangular
    ones matrix (training mode). torch.cumsum over a strided inner axis, and its backward (flip,
    cumsum, flip), were the largest single cost of a CPU training step (12 % + 5 % of the
    profile, benchmarks/bench_train_step.py); a GEMM and its transpose are what the CPU does best.
    Same terms, summed in another order: equal to `_cumsum2` to float rounding (tests/test_net_ssm.py);
    eval mode keeps torch.cumsum, so inference gives the numbers it always gave."""
    B, nc, Tc, E, N = x.shape
    L = torch.ones(Tc, Tc, dtype=x.dtype, device=x.device).tril_()
    return torch.matmul(L, x.reshape(B * nc, Tc, E * N)).view(B, nc, Tc, E, N)


@dataclass(frozen=True)
class SSMState:
    """Recurrent state of one Mamba block: scan state and conv tail (explicit, passed in and out;
    frozen: every path returns a new one)."""

    h: torch.Tensor  # (B, E, N)
    conv: torch.Tensor  # (B, E, d_conv-1) last pre-conv inputs, oldest first

    def detach(self) -> "SSMState":
        return SSMState(self.h.detach(), self.conv.detach())


class Mamba(nn.Module):
    def __init__(self, d_model: int, d_state: int = 16, d_conv: int = 4, expand: int = 1,
                 dt_rank: int | None = None, chunk: int = MAX_CHUNK):
        super().__init__()
        if not 1 <= chunk <= MAX_CHUNK:
            raise ValueError(f"chunk must be in 1..{MAX_CHUNK} (float32 range of the chunked scan), got {chunk}")
        self.d_model, self.d_state, self.d_conv = d_model, d_state, d_conv
        self.d_inner = E = expand * d_model
        self.dt_rank = R = dt_rank or max(1, math.ceil(d_model / 16))
        self.chunk = chunk
        self.in_proj = nn.Linear(d_model, 2 * E)
        self.conv_weight = nn.Parameter(torch.empty(E, d_conv))  # depthwise, tap d_conv-1 = current frame
        self.conv_bias = nn.Parameter(torch.zeros(E))
        nn.init.uniform_(self.conv_weight, -1 / math.sqrt(d_conv), 1 / math.sqrt(d_conv))
        self.x_proj = nn.Linear(E, R + 2 * d_state, bias=False)
        self.dt_proj = nn.Linear(R, E)
        # Mamba's init: dt in [1e-3, 1e-1] log-uniform through the softplus inverse; A = -(1..N)
        dt = torch.exp(torch.rand(E) * (math.log(0.1) - math.log(1e-3)) + math.log(1e-3))
        with torch.no_grad():
            self.dt_proj.bias.copy_(dt + torch.log(-torch.expm1(-dt)))
        self.A_log = nn.Parameter(torch.log(torch.arange(1, d_state + 1, dtype=torch.float32)).repeat(E, 1))
        self.Dskip = nn.Parameter(torch.ones(E))
        self.out_proj = nn.Linear(E, d_model)

    # ------------------------------------------------------------------ helpers
    def zero_state(self, batch: int, dtype=torch.float32, device=None) -> SSMState:
        E, N, K = self.d_inner, self.d_state, self.d_conv
        return SSMState(torch.zeros(batch, E, N, dtype=dtype, device=device),
                        torch.zeros(batch, E, K - 1, dtype=dtype, device=device))

    def _params(self, x: torch.Tensor):
        """Post-conv activations x (..., E) -> delta (..., E), Bm (..., N), Cm (..., N)."""
        R, N = self.dt_rank, self.d_state
        dbc = self.x_proj(x)
        delta = F.softplus(self.dt_proj(dbc[..., :R]))
        return delta, dbc[..., R:R + N], dbc[..., R + N:]

    def _conv(self, x: torch.Tensor, tail: torch.Tensor) -> torch.Tensor:
        """Causal depthwise conv of x (B, T, E) given the previous inputs tail (B, E, K-1)."""
        xp = torch.cat((tail, x.transpose(1, 2)), -1)  # (B, E, K-1+T)
        return F.conv1d(xp, self.conv_weight[:, None, :], self.conv_bias, groups=self.d_inner).transpose(1, 2)

    def _new_tail(self, x: torch.Tensor, tail: torch.Tensor) -> torch.Tensor:
        return torch.cat((tail, x.transpose(1, 2)), -1)[..., -(self.d_conv - 1):] if self.d_conv > 1 else tail

    # ------------------------------------------------------------------ the three paths
    def step(self, u: torch.Tensor, state: SSMState) -> tuple[torch.Tensor, SSMState]:
        """One frame: u (B, D), state -> y (B, D), new state (the inputs are not modified)."""
        E = self.d_inner
        x, z = self.in_proj(u).split(E, -1)  # (B, E)
        window = torch.cat((state.conv, x[..., None]), -1)  # (B, E, K)
        xc = F.silu((window * self.conv_weight).sum(-1) + self.conv_bias)
        delta, Bm, Cm = self._params(xc)
        A = -torch.exp(self.A_log.to(u.dtype))  # (E, N)
        dA = (delta[..., None] * A).clamp(min=-DA_MAX)  # (B, E, N)
        h = torch.exp(dA) * state.h + delta[..., None] * Bm[:, None, :] * xc[..., None]
        y = (h * Cm[:, None, :]).sum(-1) + self.Dskip * xc
        return self.out_proj(y * F.silu(z)), SSMState(h, window[..., 1:])

    def forward_ref(self, u: torch.Tensor, state: SSMState | None = None) -> tuple[torch.Tensor, SSMState]:
        """Reference twin: u (B, T, D) -> y (B, T, D), final state; a plain loop over frames."""
        B, T, _ = u.shape
        state = state or self.zero_state(B, u.dtype, u.device)
        E = self.d_inner
        x, z = self.in_proj(u).split(E, -1)  # (B, T, E)
        xc = F.silu(self._conv(x, state.conv))
        delta, Bm, Cm = self._params(xc)
        A = -torch.exp(self.A_log.to(u.dtype))
        h = state.h
        ys = []
        for t in range(T):
            dA = (delta[:, t, :, None] * A).clamp(min=-DA_MAX)
            h = torch.exp(dA) * h + delta[:, t, :, None] * Bm[:, t, None, :] * xc[:, t, :, None]
            ys.append((h * Cm[:, t, None, :]).sum(-1))
        y = torch.stack(ys, 1) + self.Dskip * xc
        return self.out_proj(y * F.silu(z)), SSMState(h, self._new_tail(x, state.conv))

    def forward(self, u: torch.Tensor, state: SSMState | None = None, keep: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, SSMState, SSMState | None]:
        """Chunked scan: u (B, T, D) -> y (B, T, D), final state, states after frames `keep`.

        keep: optional LongTensor (K,) of frame indices; the third output then holds the state
        right after each of those frames, h (B, K, E, N) and conv (B, K, E, d_conv-1) — the
        block-causal denoiser continues each window's lookahead from there.
        """
        B, T, _ = u.shape
        state = state or self.zero_state(B, u.dtype, u.device)
        E, N, Tc = self.d_inner, self.d_state, self.chunk
        if T == 0:  # an empty piece (e.g. zero lookahead) leaves the state as it is
            if keep is not None and len(keep):
                raise ValueError("keep indices given for an empty sequence")
            return u.new_zeros(B, 0, self.d_model), state, None
        x, z = self.in_proj(u).split(E, -1)  # (B, T, E)
        xc = F.silu(self._conv(x, state.conv))
        delta, Bm, Cm = self._params(xc)
        A = -torch.exp(self.A_log.to(u.dtype))
        Tc = min(Tc, T)  # a short piece (a lookahead) is one chunk, without padding
        nc = -(-T // Tc)
        pad = nc * Tc - T
        # padding frames get delta = 0: no decay, no input, so the state after them is h_{T-1}
        d_p = F.pad(delta, (0, 0, 0, pad))
        dA = (d_p[..., None] * A).clamp(min=-DA_MAX)  # (B, Tp, E, N)
        b = F.pad(delta * xc, (0, 0, 0, pad))[..., None] * F.pad(Bm, (0, 0, 0, pad))[:, :, None, :]
        dA = dA.view(B, nc, Tc, E, N)
        b = b.view(B, nc, Tc, E, N)
        csum = _chunk_cumsum if self.training else _cumsum2  # same sums; see _chunk_cumsum
        S = csum(dA)  # (B, nc, Tc, E, N), in [-64, 0]
        eS = torch.exp(S)
        # sum_{s<=t} exp(-S_s) b_s, at most e^64 |b|. Not b / eS: its gradient -b / eS^2 overflows
        # float32 once eS < 1e-19 (the NaN that stopped the first default run at step 350)
        inner = csum(torch.exp(-S) * b)
        # carry the state across chunks (nc is small: a short Python loop)
        starts = []
        hc = state.h
        for c in range(nc):
            starts.append(hc)
            hc = eS[:, c, -1] * (hc + inner[:, c, -1])
        h = eS * (inner + torch.stack(starts, 1)[:, :, None])  # (B, nc, Tc, E, N)
        h = h.reshape(B, nc * Tc, E, N)[:, :T]
        y = torch.einsum("bten,btn->bte", h, Cm) + self.Dskip * xc
        out = self.out_proj(y * F.silu(z))
        final = SSMState(h[:, -1], self._new_tail(x, state.conv))
        kept = None
        if keep is not None:
            xs = torch.cat((state.conv.transpose(1, 2), x), 1)  # (B, K-1+T, E): padded input history
            # x[k] sits at xs[k + d_conv-1]; the tail after frame k is x[k-d_conv+2 .. k]
            idx = keep[:, None] + 1 + torch.arange(self.d_conv - 1, device=u.device)  # (K, d_conv-1)
            kept = SSMState(h[:, keep], xs[:, idx].transpose(-1, -2))  # (B, K, E, N), (B, K, E, d_conv-1)
        return out, final, kept
