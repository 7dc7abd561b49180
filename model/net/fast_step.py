"""Fast streaming twin of `UMSDNet.step_window` (the reference): same function, fewer and cheaper ops.

One streaming window is tiny (h + l = 1..4 frames) while the style clip is long (S ~ 90),
so the eager step_window spends its ~4 ms in Python dispatch of ~170 small ops and in
S-sized projections. This module computes the very same numbers with:
  - per style, once (`prepare_style` -> `FastStyle`): c1's keys/values and s1's queries of
    the cached style tokens Z_s1 (they do not depend on the window);
  - per timestep, once: the time MLP and its share of lin0 / lin_res (a dict t -> bias row);
  - folded constants: every pre-LayerNorm's affine is folded into the projections that follow
    it (one `layer_norm` without affine then one matmul for all of them), the attention scale
    into the query weights, lin0 + lin_res, in_proj(fwd) + in_proj(bwd) + skip, lin_a + lin_b,
    x_proj + dt_proj, out_proj(fwd) + out_proj(bwd), ffn's last Linear + head are one matmul each;
  - the SSMs as the closed-form per-frame recurrence (ssm.py's `step` math; no chunked scan)
    with the conv as a sum over the carried tail, forward and backward blocks stacked on a
    leading axis of 2 so each op runs once for both directions;
  - the style stream (UMSD attention has inner residuals, config version 2), exact algebra:
      s1  (style queries the window): Z_s2 = Z_s1 + s1(.), and each s1 output row is a per-head
          convex mix of the W window value rows, so
              Z_s2_i - mean_i = Zb_i + sum_{head, j} P[head, j, i] Uc[head, j]
          with Zb = Z_s1 - mean + (s1's centred output bias) fixed per style and Uc (W*nh rows)
          per window. LayerNorm(Z_s2) @ W_qkv(s2) = rs_i * (Zb_i @ W_qkv + P_i @ (Uc @ W_qkv)) + c:
          Zb @ W_qkv (S, 3D) is precomputed per style, Uc @ W_qkv comes out of the same matmul
          that projects the window (weights folded), so per window only an (S, W*nh) x (W*nh, 3D)
          mix runs instead of an (S, D) x (D, 3D) projection; rs (1/sigma of each row) comes from
          the explicit centred rows Z_s2 - mean (an (S, W*nh) x (W*nh, D) mix);
      s2  the S x S self-attention and its output projection run as they are (Z_s3 = Z_s2 +
          s2(.) is needed row by row for LayerNorm(Z_s3));
      c3  (window queries Z_s3): the key projection moves onto the W*nh queries
          (q . (W_k n_j + b_k) = (W_k^T q) . n_j + const, softmax drops the const) and the
          value / output / eq.-5 projections onto the pooled W*nh rows, so no (S, D) x (D, 2D);
      W = 1 (causal h = 1, l = 0): s1's softmax has one key (P = 1) and c2 one key (its value),
          so both are plain matmuls; the style still matters (it enters through the residuals).
  - every attention as bmm + softmax (masks as an additive -inf bias cached in FastStyle), not
    SDPA, whose kernel costs more than these small attentions; s2 runs channels first, so its
    heads are (hd, S) slices of one tensor and the (S, S) weights are never transposed;
  - ffn's exact GELU as u * (1 + erf(u)), the sqrt(2) factors folded into the weights;
  - torch.jit.trace of the whole window call, one graph per input shape (trace=True, default);
    `sample_window` traces all K sampling steps of a window (with the DDIM updates between
    them) as one graph, so the runtime pays one call per window instead of K;
  - or (compile=True, the live server's and the benchmark's default) that same function
    compiled by inductor, for the shapes met inside `compiling()` (the runtime's warm-up): the
    ~1000 small ops of a window then run as fused C++ loops and extern matmul calls, without
    a per-op trip through the interpreter. Compiled ahead of time into an AOTInductor package
    (aot_window.py: no per-call guards, cached on disk), or through torch.compile with the C++
    wrapper where that fails. Measured on the committed student, 1 thread, one stream, one
    causal window call (benchmarks/bench_window_graph.py): 0.55 ms as a package, 0.76 through
    torch.compile, 1.21 traced (median; p99 1.05, 1.90, 2.43).

Weights are a snapshot taken at construction: after the model's weights change (training,
load_state_dict) call `refresh()`, which also invalidates every FastStyle made before it
(step_window refuses a stale one). Inference only (runs under no_grad); norm="layer" only
(the instance-norm variant is the offline model).

Glossary: B rows, h hop frames, l lookahead frames, W = h + l, S style frames, D model width,
E SSM inner width, N state size, nh heads, hd head width.
"""
from __future__ import annotations

import math
import warnings
from contextlib import contextmanager
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from .aot_window import compile_window
from .attention import Attention, StyleCache, sinusoid
from .denoiser import DenoiserState, UMSDNet
from .diffusion import fused_step, sample_loop
from .ssm import DA_MAX, SSMState

MAX_TRACED = 64  # traced graphs kept, one per input shape (B, h, l, S, dtype)
COMPILE_LIMIT = 256  # dynamo cache entries allowed for the window function (all FastDenoisers of a process)
# batches of at most this many rows are compiled, larger ones traced. Compilation removes the
# per-op dispatch, which dominates small batches; large ones are arithmetic, where inductor's
# loops are no faster than ATen's kernels. Measured with torch.compile graphs, before AOTInductor
# (umsd bench, 1 thread, the lookahead-1 window then the default, window median compiled vs
# traced, different runs): 1 row 1.28 vs 1.92 ms, 4 rows 2.86 vs 4.26,
# 8 rows (a 2-share pool's 16 streams) 5.95 vs 7.26, 16 rows 10.86 vs 11.36, 32 rows 23.20 vs 21.73
COMPILE_MAX_ROWS = 8


@dataclass
class FastStyle:
    """Per-style precomputation (batch rows, padded to a common S): c1's keys/values and s1's
    queries of the cached style tokens, the centred style rows Zb and their s2 projection
    Zb @ W_qkv(s2), and the key mask as an additive bias."""

    k1: torch.Tensor  # (B, nh, S, hd) c1 keys
    v1: torch.Tensor  # (B, nh, S, hd) c1 values
    q1t: torch.Tensor  # (B, nh, hd, S) s1 queries (transposed), attention scale folded in
    zb: torch.Tensor  # (B, D, S) (Z_s1 - mean over channels + s1's centred output bias), channels first
    yb: torch.Tensor  # (B, 3D, S) zb through s2's folded q|k|v weights (no bias), channels per head [q k v]
    mask: torch.Tensor  # (B, S) bool, True = real style frame
    bias: torch.Tensor  # (B, nh, 1, S) 0 where real, -inf where padding
    version: int  # FastDenoiser.version it was made with

    @staticmethod
    def cat(styles: list["FastStyle"]) -> "FastStyle":
        """Rows of several FastStyles -> one batch, padded to the longest S (mirrors
        runtime/engine.py's _cat_caches). Padding rows are finite and masked as keys, so they
        never reach a real output."""
        if not styles:
            raise ValueError("FastStyle.cat: no styles given")
        if len({s.version for s in styles}) != 1:
            raise ValueError("FastStyle.cat: styles prepared with different weight versions")
        if len(styles) == 1:
            return styles[0]
        S = max(s.mask.shape[1] for s in styles)
        k1 = torch.cat([F.pad(s.k1, (0, 0, 0, S - s.k1.shape[2])) for s in styles])
        v1 = torch.cat([F.pad(s.v1, (0, 0, 0, S - s.v1.shape[2])) for s in styles])
        q1t = torch.cat([F.pad(s.q1t, (0, S - s.q1t.shape[3])) for s in styles])
        zb = torch.cat([F.pad(s.zb, (0, S - s.zb.shape[2])) for s in styles])
        yb = torch.cat([F.pad(s.yb, (0, S - s.yb.shape[2])) for s in styles])
        mask = torch.cat([F.pad(s.mask, (0, S - s.mask.shape[1])) for s in styles])
        bias = torch.cat([F.pad(s.bias, (0, S - s.bias.shape[-1]), value=-math.inf) for s in styles])
        return FastStyle(k1, v1, q1t, zb, yb, mask, bias, styles[0].version)


def _ln_affine(attn: Attention):
    return (attn.nq.weight, attn.nq.bias), (attn.nkv.weight, attn.nkv.bias)


def _fold(W: torch.Tensor, b: torch.Tensor | None, g: torch.Tensor, beta: torch.Tensor):
    """Linear(W, b) after LayerNorm affine (g, beta): n -> n @ W' + b' with W' (Din, Dout)."""
    Wp = (W * g[None, :]).T.contiguous()
    bp = beta @ W.T + (b if b is not None else 0)
    return Wp, bp


def _reason(e: Exception) -> str:
    """'Type: first line of the message' (at most 200 characters), for a compiler failure;
    some raise with an empty message, which then leaves just the type."""
    lines = str(e).strip().splitlines()
    return f"{type(e).__name__}: {lines[0][:200]}" if lines else type(e).__name__


class FastDenoiser:
    """Same semantics as `UMSDNet.step_window`, for short streaming windows (see module doc)."""

    def __init__(self, model: UMSDNet, trace: bool = True, compile: bool = False):
        """trace: run each input shape through a torch.jit.trace of `_core` (traced on the shape's
        first call, ~0.1-0.3 s; ~20 % less per-call overhead afterwards). False: plain eager ops.
        compile: shapes first seen inside `compiling()` (the runtime's warm-up), of at most
        COMPILE_MAX_ROWS rows, become inductor graphs with the C++ wrapper instead (`_compile`);
        shapes first seen later are traced, so a new batch shape mid-stream costs a trace
        (~0.2 s), never a compilation (15-30 s).
        (torch.compile with inductor's default Python wrapper was tried before and dropped: no
        faster than the trace at the whole-step level. The C++ wrapper removes the per-op Python
        dispatch, which is most of this graph's cost: ~1000 ops of a few microseconds each.)"""
        c = model.config
        if c.norm != "layer":
            raise ValueError(f"FastDenoiser supports norm='layer' only (streamable); this model has norm={c.norm!r}")
        if c.residual:  # the folded graph returns the head's output as x0; a residual student needs c + s z0
            raise ValueError("FastDenoiser does not support residual networks yet (config residual = true)")
        self.model = model
        self.version = 0
        self.jit = trace
        self.compile = compile and trace
        self._compiling = False
        self.compiled_keys: set = set()  # shapes whose graph is a compiled one (the rest are traced)
        self.compile_error: str | None = None  # why compilation was given up (then everything traces)
        self.aot_error: str | None = None  # why AOTInductor was given up (then torch.compile is used)
        self.compiled_with: str | None = None  # "aoti" or "torch.compile": what made the last graph
        self.refresh()

    @contextmanager
    def compiling(self):
        """New shapes inside this block are compiled (when compile=True), not traced."""
        prev, self._compiling = self._compiling, True
        try:
            yield self
        finally:
            self._compiling = prev

    # ------------------------------------------------------------------ weight snapshot
    @torch.no_grad()
    def refresh(self) -> None:
        """Re-fold every constant from the model's current weights; FastStyles made before are stale."""
        m, c = self.model, self.model.config
        self.version += 1
        p0 = next(m.parameters())
        self.dtype, self.device = p0.dtype, p0.device
        D, nh = c.d_model, c.n_heads
        hd = D // nh
        self.D, self.nh, self.hd = D, nh, hd
        sc = 1.0 / math.sqrt(hd)
        a = m.attn
        self.eps = a.c1.nq.eps
        # --- style side (prepare_style): c1 k/v (c1.nkv), s1 q (s1.nq), one matmul after one LN
        (_, _), (g, be) = _ln_affine(a.c1)
        Wk1, bk1 = _fold(a.c1.kv.weight, a.c1.kv.bias, g, be)  # (D, 2D)
        (g, be), _ = _ln_affine(a.s1)
        Wq1s, bq1s = _fold(a.s1.q.weight * sc, a.s1.q.bias * sc, g, be)
        self.W_style = torch.cat((Wk1, Wq1s), 1)  # (D, 3D)
        self.b_style = torch.cat((bk1, bq1s))
        # --- window content tokens: zc1 = cw @ Wc + bc + pos
        self.Wc, self.bc = a.content_in.weight.T.contiguous(), a.content_in.bias.clone()
        self._pos: dict[int, torch.Tensor] = {}
        # one LN of zc1 feeds c1's query (c1.nq), s1's keys (s1.nkv) and s1's values folded with
        # s1's output projection per head, centred over channels (Uc), and Uc @ s2's q|k|v weights
        (g, be), _ = _ln_affine(a.c1)
        Wq1, bq1 = _fold(a.c1.q.weight * sc, a.c1.q.bias * sc, g, be)
        _, (g, be) = _ln_affine(a.s1)
        Wkv, bkv = _fold(a.s1.kv.weight, a.s1.kv.bias, g, be)  # (D, 2D)
        Wks, bks = Wkv[:, :D], bkv[:D]
        Wvs, bvs = Wkv[:, D:], bkv[D:]
        Wo = a.s1.o.weight  # (D, D): head j reads input columns j*hd:(j+1)*hd
        Cn = torch.eye(D, dtype=self.dtype, device=self.device) - 1.0 / D  # centring over channels
        Fv = [Wvs[:, j * hd:(j + 1) * hd] @ Wo[:, j * hd:(j + 1) * hd].T @ Cn for j in range(nh)]  # (D, D) each
        bu = [bvs[j * hd:(j + 1) * hd] @ Wo[:, j * hd:(j + 1) * hd].T @ Cn for j in range(nh)]  # (D,) each
        bo = a.s1.o.bias
        self.cbo_s1 = bo - bo.mean()  # s1's output bias, centred over channels (goes into FastStyle.zb)
        # s2 (self-attention over the style stream) on LayerNorm(Z_s2): q (scaled), k, v
        (g, be), _ = _ln_affine(a.s2)
        W_s2, c_s2 = _fold(torch.cat((a.s2.q.weight * sc, a.s2.kv.weight)),
                           torch.cat((a.s2.q.bias * sc, a.s2.kv.bias)), g, be)  # (D, 3D), (3D,)
        # channels reordered per head [q_h k_h v_h]: the channels-first (3D, S) projection then views
        # as (B*nh, 3, hd, S) and every head's q, k, v feed bmm without a copy
        perm = torch.arange(3 * D, device=self.device).view(3, nh, hd).transpose(0, 1).reshape(-1)
        self.W_s2, self.c_s2 = W_s2[:, perm].contiguous(), c_s2[perm, None].contiguous()  # (D, 3D), (3D, 1)
        self.Wo_s2, self.bo_s2 = a.s2.o.weight.T.contiguous(), a.s2.o.bias.clone()
        FvW = [f @ self.W_s2 for f in Fv]  # (D, 3D) each
        buW = [u @ self.W_s2 for u in bu]
        # W >= 2 columns: [c1 q | s1 k | Uc per head (nh*D) | Uc @ W_qkv(s2) per head (nh*3D)]
        self.W_zc1 = torch.cat((Wq1, Wks, *Fv, *FvW), 1).contiguous()
        self.b_zc1 = torch.cat((bq1, bks, *bu, *buW))
        # W = 1: s1's softmax has one key (P = 1), so only the sum over heads of Uc matters
        self.W_zc1_1 = torch.cat((Wq1, sum(Fv), sum(FvW)), 1).contiguous()  # (D, 5D)
        self.b_zc1_1 = torch.cat((bq1, sum(bu), sum(buW)))
        # c1 output, c2 (window self-attention; W = 1: one key, the attention is its value)
        self.Wo_c1, self.bo_c1 = a.c1.o.weight.T.contiguous(), a.c1.o.bias.clone()
        (g, be), _ = _ln_affine(a.c2)
        self.W_c2, self.b_c2 = _fold(torch.cat((a.c2.q.weight * sc, a.c2.kv.weight)),
                                     torch.cat((a.c2.q.bias * sc, a.c2.kv.bias)), g, be)
        self.Wo_c2, self.bo_c2 = a.c2.o.weight.T.contiguous(), a.c2.o.bias.clone()
        self.W1_c2 = (self.W_c2[:, 2 * D:] @ self.Wo_c2).contiguous()
        self.b1_c2 = self.b_c2[2 * D:] @ self.Wo_c2 + self.bo_c2
        # c3: queries back-projected through the keys, values+output+eq.5 folded per head
        (gq, bq_), (gk, bk_) = _ln_affine(a.c3)
        Wq3, bq3 = _fold(a.c3.q.weight * sc, a.c3.q.bias * sc, gq, bq_)  # (D, D), (D,)
        Wk = a.c3.kv.weight[:D]  # (D, D) rows = key channels
        Wv, bv = a.c3.kv.weight[D:], a.c3.kv.bias[D:]
        Wo3, bo3 = a.c3.o.weight, a.c3.o.bias
        Wout, bout = a.out.weight, a.out.bias
        Qk, bqk, G = [], [], []
        for j in range(nh):
            s = slice(j * hd, (j + 1) * hd)
            Qk.append(Wq3[:, s] @ Wk[s] * gk[None])  # (D, D)
            bqk.append(bq3[s] @ Wk[s] * gk)
            G.append((Wv[s] * gk[None]).T @ Wo3[:, s].T @ Wout.T)  # (D, D)
        self.W_q3, self.b_q3 = torch.cat(Qk, 1).contiguous(), torch.cat(bqk)  # (D, nh*D)
        self.G3 = torch.cat(G, 0).contiguous()  # (nh*D, D)
        self.g3 = ((bk_ @ Wv.T + bv) @ Wo3.T + bo3) @ Wout.T + bout  # (D,)
        self.Wout = Wout.T.contiguous()  # eq. 5's Linear on Z_c3 (c3's inner residual)
        # --- denoiser input: lin0 and lin_res as one matmul; the time columns go to a per-t bias
        dm, dt = c.d_motion, c.d_time
        W01 = torch.cat((m.lin0.weight, m.lin_res.weight))  # (2D, d_in)
        self.W_in = torch.cat((W01[:, :dm], W01[:, dm + dt:]), 1).T.contiguous()  # (88 + D, 2D)
        self.W_tin = W01[:, dm:dm + dt].T.contiguous()
        self.b_in = torch.cat((m.lin0.bias, m.lin_res.bias))
        self.time_mlp = [(l.weight.clone(), l.bias.clone()) for l in (m.time_mlp[0], m.time_mlp[2])]
        self.d_time = dt
        self.sqrt_ab = m.sqrt_ab.to(self.dtype).clone()
        self._tbias: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}
        self._traced: dict = {}
        self.compiled_keys = set()
        self._plans: dict = {}  # sample_window: key -> (time-bias tensors, window function)
        # --- MSM iterations: fwd and bwd blocks stacked on a leading axis of 2
        self.msm = []
        for it in m.msm:
            f, b = it.fwd, it.bwd
            E, N, R, K = f.d_inner, f.d_state, f.dt_rank, f.d_conv
            # columns [x_f, x_b, z_f, z_b, skip]: the gates of both blocks are one slice in window time
            W_in = torch.cat((f.in_proj.weight[:E], b.in_proj.weight[:E], f.in_proj.weight[E:],
                              b.in_proj.weight[E:], it.skip.weight)).T.contiguous()  # (D, 4E+D)
            b_in = torch.cat((f.in_proj.bias[:E], b.in_proj.bias[:E], f.in_proj.bias[E:], b.in_proj.bias[E:],
                              it.skip.bias))
            convw = torch.stack((f.conv_weight, b.conv_weight))[:, None, None]  # (2, 1, 1, E, K)
            convb = torch.stack((f.conv_bias, b.conv_bias))[:, None, None]  # (2, 1, 1, E)
            Wx = []
            for blk in (f, b):
                xp = blk.x_proj.weight  # (R + 2N, E)
                Wx.append(torch.cat((blk.dt_proj.weight @ xp[:R], xp[R:])).T)  # (E, E + 2N): dt folded
            Wx = torch.stack(Wx).contiguous()  # (2, E, E + 2N)
            bx = torch.zeros(2, 1, E + 2 * N, dtype=self.dtype, device=self.device)
            bx[0, 0, :E], bx[1, 0, :E] = f.dt_proj.bias, b.dt_proj.bias
            A = -torch.exp(torch.stack((f.A_log, b.A_log)))[:, None, None]  # (2, 1, 1, E, N)
            Dk = torch.stack((f.Dskip, b.Dskip))[:, None, None]  # (2, 1, 1, E)
            W_out = torch.cat((f.out_proj.weight, b.out_proj.weight), 1).T.contiguous()  # (2E, D)
            b_out = f.out_proj.bias + b.out_proj.bias
            ln = (it.norm_s.ln.weight.clone(), it.norm_s.ln.bias.clone(), it.norm_r.ln.weight.clone(),
                  it.norm_r.ln.bias.clone(), it.norm_s.ln.eps)
            fwd_only = torch.tensor([1.0, 0.0], dtype=self.dtype, device=self.device).view(2, 1, 1, 1)
            self.msm.append(dict(E=E, N=N, K=K, W_in=W_in, b_in=b_in, convw=convw, convb=convb, Wx=Wx, bx=bx,
                                 fwd_only=fwd_only,
                                 A=A, Dk=Dk, W_out=W_out, b_out=b_out, ln=ln))
        # --- after the MSM stack: lin_a + lin_b, the window MHA, ffn, head
        self.W_ab = torch.cat((m.lin_a.weight, m.lin_b.weight)).T.contiguous()  # (D, 2D)
        self.b_ab = torch.cat((m.lin_a.bias, m.lin_b.bias))
        self.ln_a = (m.norm_a.ln.weight.clone(), m.norm_a.ln.bias.clone())
        (g, be), _ = _ln_affine(m.mha)
        self.W_mha, self.b_mha = _fold(torch.cat((m.mha.q.weight * sc, m.mha.kv.weight)),
                                       torch.cat((m.mha.q.bias * sc, m.mha.kv.bias)), g, be)
        self.Wo_mha, self.bo_mha = m.mha.o.weight.T.contiguous(), m.mha.o.bias.clone()
        self.W1_mha = (self.W_mha[:, 2 * D:] @ self.Wo_mha).contiguous()  # W = 1: attention = its value
        self.b1_mha = self.b_mha[2 * D:] @ self.Wo_mha + self.bo_mha
        # ffn's exact GELU as u * (1 + erf(u)) with u = pre-activation / sqrt(2): the 1/sqrt(2) goes into
        # the first Linear, the remaining 1/sqrt(2) into the folded head (F.gelu costs ~6 us per call here)
        r2 = math.sqrt(0.5)
        self.W_f1, self.b_f1 = (m.ffn[0].weight.T * r2).contiguous(), m.ffn[0].bias * r2
        Wh, bh = m.head.weight, m.head.bias
        self.W_f2h = (Wh @ m.ffn[2].weight * r2).T.contiguous()  # (ff*D, 88): ffn out folded into head
        self.W_h = Wh.T.contiguous()
        self.b_h = m.ffn[2].bias @ Wh.T + bh
        self.ln_o = (m.norm_o.ln.weight.clone(), m.norm_o.ln.bias.clone())

    # ------------------------------------------------------------------ per style / per t / per W
    @torch.no_grad()
    def prepare_style(self, cache: StyleCache) -> FastStyle:
        """StyleCache (B, S, D) from UMSDNet.encode_style -> FastStyle (once per style clip)."""
        z = cache.z.to(self.dtype)
        B, S, D = z.shape
        if D != self.D:
            raise ValueError(f"style cache width {D} does not match the model's d_model {self.D}")
        n = F.layer_norm(z, (D,), eps=self.eps)
        p = torch.addmm(self.b_style, n.reshape(B * S, D), self.W_style).view(B, S, 3, self.nh, self.hd)
        p = p.permute(2, 0, 3, 1, 4)  # (3, B, nh, S, hd)
        mask = cache.mask.bool()
        bias = torch.zeros(B, self.nh, 1, S, dtype=self.dtype, device=z.device).masked_fill(
            ~mask[:, None, None], -math.inf)
        zb = z - z.mean(-1, keepdim=True) + self.cbo_s1  # (B, S, D)
        yb = (zb.reshape(B * S, D) @ self.W_s2).view(B, S, 3 * D)
        zb, yb = zb.transpose(1, 2).contiguous(), yb.transpose(1, 2).contiguous()  # channels first
        return FastStyle(p[0].contiguous(), p[1].contiguous(), p[2].transpose(2, 3).contiguous(), zb, yb,
                         mask, bias, self.version)

    cat_styles = staticmethod(FastStyle.cat)

    def _time_bias(self, t: int) -> tuple[torch.Tensor, torch.Tensor]:
        """t -> (lin0|lin_res bias row incl. the time MLP (2D,), sqrt(alpha_bar_t) scalar tensor)."""
        got = self._tbias.get(t)
        if got is None:
            e = sinusoid(torch.tensor([float(t)], dtype=self.dtype, device=self.device), self.d_time)
            (W1, b1), (W2, b2) = self.time_mlp
            e = F.linear(F.silu(F.linear(e, W1, b1)), W2, b2)  # (1, d_time), as time_mlp computes it
            got = self._tbias[t] = ((e @ self.W_tin)[0] + self.b_in, self.sqrt_ab[t])
        return got

    def _pos_bias(self, W: int, B: int) -> torch.Tensor:
        """content_in's bias + the window's position encodings 0..W-1, tiled for B rows: (B*W, D)."""
        got = self._pos.get((W, B))
        if got is None:
            pos = sinusoid(torch.arange(W, dtype=self.dtype, device=self.device), self.D)
            got = self._pos[(W, B)] = (self.bc + pos).repeat(B, 1)
        return got

    # ------------------------------------------------------------------ one window
    @torch.no_grad()
    def step_window(self, x_t: torch.Tensor, t: torch.Tensor, content_window: torch.Tensor, fast_style: FastStyle,
                    state: DenoiserState) -> tuple[torch.Tensor, DenoiserState]:
        """x_t (B, h, 88), t (B,), content_window (B, h + l, 88), fast_style from prepare_style,
        state from the previous window -> x0_hat (B, h, 88), new state (inputs not modified)."""
        B, h, dm = x_t.shape
        cw = content_window
        W = cw.shape[1]
        self._check(B, h, cw, fast_style)
        ts = t.tolist()
        if all(v == ts[0] for v in ts):
            tb, sab = self._time_bias(int(ts[0]))  # (2D,), scalar
        else:
            rows = [self._time_bias(int(v)) for v in ts]
            tb = torch.stack([r[0] for r in rows]).repeat_interleave(W, 0)  # (BW, 2D)
            sab = torch.stack([r[1] for r in rows]).view(B, 1, 1)
        fs = fast_style
        # made here, not in _core: under the tracer shapes are tensors, the (W, B) cache would miss
        # and the sinusoid would be recomputed inside the graph on every call
        pos = self._pos_bias(W, B)
        args = (x_t.to(self.dtype), cw.to(self.dtype), tb, sab, fs.k1, fs.v1, fs.q1t, fs.zb, fs.yb, fs.bias,
                *[a for st in state.ssm for a in (st.h, st.conv)])
        if self.jit:
            # every argument's shape follows from these (state shapes are fixed by the config)
            key = (B, h, W, fs.k1.shape[2], x_t.dtype, tb.dim(), sab.dim())
            out = self._graph(key, lambda *a: self._core(B, h, W, pos, *a), args, B)(*args)
        else:
            out = self._core(B, h, W, pos, *args)
        n = len(self.msm)
        return out[0], DenoiserState(tuple(SSMState(out[1 + 2 * i], out[2 + 2 * i]) for i in range(n)))

    @torch.no_grad()
    def sample_window(self, x_t: torch.Tensor, content_window: torch.Tensor, fast_style: FastStyle,
                      states: list[DenoiserState], timesteps: list[int],
                      coefs: list[tuple[float, float]]) -> tuple[torch.Tensor, list[DenoiserState]]:
        """All K sampling steps of one window in one graph (K `step_window` calls with the
        deterministic DDIM update x <- c_x0 * x0 + c_x * x between them, coefs from
        DDIMScheduler.step_coefficients): x_t (B, h, 88) initial noise, states[k] the step-k
        states -> final x0 (B, h, 88), new states. One graph call instead of K saves the
        per-call dispatch."""
        B, h, dm = x_t.shape
        cw = content_window
        W = cw.shape[1]
        K = len(timesteps)
        self._check(B, h, cw, fast_style)
        if len(states) != K or len(coefs) != K:
            raise ValueError(f"sample_window: {len(states)} states and {len(coefs)} coefficients for {K} steps")
        fs = fast_style
        key = ("K", B, h, W, fs.k1.shape[2], tuple(timesteps), tuple(coefs))
        plan = self._plans.get(key)  # the per-step time-bias tensors and the graph, made once per key
        if plan is None:
            tb_flat = tuple(v for t in timesteps for v in self._time_bias(int(t)))
            co = tuple((float(a), float(b)) for a, b in coefs)
            ts = tuple(int(t) for t in timesteps)
            plan = self._plans[key] = (tb_flat, self._window_fn(B, h, W, ts, co, self._pos_bias(W, B)))
        tb_flat, run = plan
        args = (x_t.to(self.dtype), cw.to(self.dtype), *tb_flat, fs.k1, fs.v1, fs.q1t, fs.zb, fs.yb, fs.bias,
                *[a for st in states for s in st.ssm for a in (s.h, s.conv)])
        out = self._graph(key, run, args, B)(*args) if self.jit else run(*args)
        n = len(self.msm)
        news = [DenoiserState(tuple(SSMState(out[1 + 2 * (k * n + i)], out[2 + 2 * (k * n + i)]) for i in range(n)))
                for k in range(K)]
        return out[0], news

    def _check(self, B: int, h: int, cw: torch.Tensor, fs: FastStyle) -> None:
        if cw.shape[0] != B or cw.shape[1] < h:
            raise ValueError(f"content_window {tuple(cw.shape)} must cover the window's {h} frames")
        if fs.version != self.version:
            raise ValueError("FastStyle was prepared before FastDenoiser.refresh(); prepare it again")
        if fs.k1.shape[0] != B:
            raise ValueError(f"fast_style has {fs.k1.shape[0]} rows, the window {B}")

    def _window_fn(self, B: int, h: int, W: int, ts: tuple, co: tuple, pos: torch.Tensor):
        """The K-step window computation on plain tensors (traceable), for `sample_window`: the
        package's K-step loop (diffusion.sample_loop) over timesteps ts with the fused DDIM steps co."""
        K, per = len(ts), 2 * len(self.msm)

        def run(*a):
            x, cw_, rest = a[0], a[1], a[2:]
            tb_sab, style, flat = rest[:2 * K], rest[2 * K:2 * K + 6], rest[2 * K + 6:]
            # the UMSD attention's content half depends on the content window and the style only, not
            # on x_t or t: computed once for all K steps (explicitly; the graph optimiser's CSE would
            # merge the K copies only while no view-returning op like split sits in between)
            zc = self._content(B, W, pos, cw_, *style)

            def denoise(k, t, x, st):  # t enters through the step's precomputed time bias
                out = self._denoise(B, h, W, zc, x, cw_, tb_sab[2 * k], tb_sab[2 * k + 1], *st)
                return out[0], out[1:]

            states = [flat[k * per:(k + 1) * per] for k in range(K)]
            _, x0, new = sample_loop(denoise, lambda x0, k, x: fused_step(x0, x, co[k]), x, ts, states)
            return (x0, *[v for st in new for v in st])
        return run

    def _graph(self, key, fn, args, rows: int):
        """The graph of fn for this input shape (traced, or compiled under `compiling()` when the
        batch has at most COMPILE_MAX_ROWS rows), made on first use."""
        g = self._traced.get(key)
        if g is None:
            if len(self._traced) >= MAX_TRACED:  # shapes churn (rows come and go): start over
                self._traced.clear()
                self.compiled_keys.clear()
            g = self._compile(fn, args) if self.compile and self._compiling and rows <= COMPILE_MAX_ROWS else None
            if g is not None:
                self.compiled_keys.add(key)
            else:
                with warnings.catch_warnings():  # trace is deprecated in favour of compile; it pays here
                    warnings.simplefilter("ignore")
                    g = torch.jit.trace(fn, args, check_trace=False)
            self._traced[key] = g
        return g

    def _compile(self, fn, args):
        """fn as an inductor graph for exactly these shapes, compiled now: first as an
        AOTInductor package (aot_window.py: no per-call guards, cached on disk), else through
        torch.compile (static, whole graph, C++ wrapper); None (and everything traces from then
        on) when the machine cannot compile at all (no C++ compiler, an inductor error)."""
        if self.aot_error is None:
            try:
                g = compile_window(fn, args)
                g(*args)
                self.compiled_with = "aoti"
                return g
            except Exception as e:  # noqa: BLE001 - export or AOT compile failed: torch.compile next
                self.aot_error = _reason(e)
                warnings.warn(f"FastDenoiser: AOTInductor failed, using torch.compile ({self.aot_error})")
        try:
            import torch._dynamo

            # every window function is a closure of the same code object, and dynamo keeps one
            # cache entry per (code object, guards): each shape and each FastDenoiser is one more
            # entry. Past recompile_limit (8) dynamo would silently run the function eagerly, the
            # slowest path of all (the benchmark alone compiles ~12 shapes in one process)
            cfg = torch._dynamo.config
            cfg.recompile_limit = max(cfg.recompile_limit, COMPILE_LIMIT)
            cfg.accumulated_recompile_limit = max(cfg.accumulated_recompile_limit, 4 * COMPILE_LIMIT)
            g = torch.compile(fn, dynamic=False, fullgraph=True, options={"cpp_wrapper": True})
            g(*args)
            self.compiled_with = "torch.compile"
            return g
        except Exception as e:  # noqa: BLE001 - any compiler failure falls back to the trace
            self.compile, self.compile_error = False, _reason(e)
            warnings.warn(f"FastDenoiser: torch.compile failed, tracing instead ({self.compile_error})")
            return None

    def _core(self, B: int, h: int, W: int, pos: torch.Tensor, x_t, cw, tb, sab, k1, v1, q1s, zb, yb, sbias, *st):
        """The window computation on plain tensors (traceable): -> (x0 (B, h, 88), h_0, conv_0, ...).
        B, h, W as Python ints (under the tracer a tensor's shape is a traced value and every
        size and product would become graph ops); slices as narrow / split / unbind, one graph op
        each (an indexing slice traces one op per indexed dimension)."""
        return self._denoise(B, h, W, self._content(B, W, pos, cw, k1, v1, q1s, zb, yb, sbias), x_t, cw, tb, sab, *st)

    def _content(self, B: int, W: int, pos, cw, k1, v1, q1s, zb, yb, sbias):
        """UMSD attention, content half of Z_out (attention.py), window of W frames: -> (BW, D)."""
        zc1 = torch.addmm(pos, cw.reshape(B * W, cw.shape[-1]), self.Wc)  # (BW, D); pos: _pos_bias(W, B)
        return self._zout(zc1, B, W, k1, v1, q1s, zb, yb, sbias)

    def _denoise(self, B: int, h: int, W: int, zc, x_t, cw, tb, sab, *st):
        """One denoiser step given the content half zc (BW, D): -> (x0 (B, h, 88), h_0, conv_0, ...)."""
        D, nh, hd, eps = self.D, self.nh, self.hd, self.eps
        dm = cw.shape[-1]
        BW = B * W
        # ---- denoiser input (eq. 6): lookahead frames get sqrt(alpha_bar_t) * content
        xw = torch.cat((x_t, sab * cw.narrow(1, h, W - h)), 1).reshape(BW, dm)
        d, d_lin_res = torch.addmm(tb, torch.cat((xw, zc), 1), self.W_in).split(D, 1)  # (BW, D) each: lin0, lin_res
        new_ssm = []
        for i, lay in enumerate(self.msm):
            d, s_new = self._msm(lay, d, SSMState(st[2 * i], st[2 * i + 1]), B, W, h)
            new_ssm += [s_new.h, s_new.conv]
        d_res = d_lin_res + d
        a_, b_ = torch.addmm(self.b_ab, d_res, self.W_ab).view(B, W, 2 * D).split(D, 2)  # lin_a, lin_b
        # eq. 8: the window MHA (queries: the h hop frames only; keys: all W frames)
        if W == 1:  # one key: the attention is its value
            mha = torch.addmm(self.b1_mha, F.layer_norm(b_.reshape(B, D), (D,), eps=eps), self.W1_mha)
        else:
            qkv = (F.layer_norm(b_, (D,), eps=eps) @ self.W_mha + self.b_mha).view(B, W, 3, nh, hd)
            q, k, v = qkv.permute(2, 0, 3, 1, 4).unbind(0)  # (B, nh, W, hd) each
            # matmul + softmax: SDPA's kernel costs more than the whole (h x W) attention here
            mha = torch.softmax(q.narrow(2, 0, h) @ k.transpose(-1, -2), -1) @ v  # (B, nh, h, hd)
            mha = torch.addmm(self.bo_mha, mha.transpose(1, 2).reshape(B * h, D), self.Wo_mha)
        sigma = F.layer_norm(a_.narrow(1, 0, h).reshape(B * h, D), (D,), *self.ln_a, eps) + mha
        # eq. 9 and the head: head(ffn(sigma) + LN(sigma)), ffn's last Linear folded into the head
        u = torch.addmm(self.b_f1, sigma, self.W_f1)  # pre-activation / sqrt(2)
        f1 = torch.addcmul(u, u, torch.erf(u))  # sqrt(2) * gelu(pre-activation)
        x0 = torch.addmm(self.b_h, f1, self.W_f2h)
        x0 = torch.addmm(x0, F.layer_norm(sigma, (D,), *self.ln_o, eps), self.W_h)
        return (x0.view(B, h, dm), *new_ssm)

    def _zout(self, zc1, B, W, k1, v1, q1s, zb, yb, sbias):
        """UMSD attention's content half (attention.py's forward, inner residuals): zc1 (BW, D) -> Z_out (BW, D)."""
        D, nh, hd, eps = self.D, self.nh, self.hd, self.eps
        BW = B * W
        S = q1s.shape[3]
        n1 = F.layer_norm(zc1, (D,), eps=eps)
        # ---- s1 (style queries the window) in mixing form: Z_s2 - mean = zb + sum P Uc, and its
        # s2 projection (before the 1/sigma scaling) yb + sum P (Uc @ W_qkv)
        # (channels first: (B, D, S), so s2's heads come out as (hd, S) slices that bmm takes as they are)
        if W == 1:  # one key: P = 1 for every head
            q1, uc, uw = torch.addmm(self.b_zc1_1, n1, self.W_zc1_1).split((D, D, 3 * D), 1)  # c1 q | sum Uc | sum Uc @ W_qkv
            zs2 = zb + uc.unsqueeze(2)  # (B, D, S) Z_s2 - mean
            base = yb + uw.unsqueeze(2)  # (B, 3D, S)
        else:
            q1, ks, uc, uw = torch.addmm(self.b_zc1, n1, self.W_zc1).view(B, W, 2 * D + 4 * nh * D).split(
                (D, D, nh * D, 3 * nh * D), 2)
            ks = ks.reshape(B, W, nh, hd).transpose(1, 2)  # (B, nh, W, hd) s1 keys
            # softmax over the W window frames (on dim 2: a softmax over a last dim of 2 is ~10x slower)
            P = torch.softmax(ks @ q1s, 2)  # (B, nh, W, S)
            Pm = P.transpose(1, 2).reshape(B, W * nh, S)  # (B, W*nh, S), rows (frame, head)
            Uc = uc.reshape(B, W * nh, D).transpose(1, 2)  # (B, D, W*nh)
            UW = uw.reshape(B, W * nh, 3 * D).transpose(1, 2)  # (B, 3D, W*nh)
            zs2 = torch.baddbmm(zb, Uc, Pm)  # (B, D, S) Z_s2 - mean
            base = torch.baddbmm(yb, UW, Pm)  # (B, 3D, S) W_qkv(s2)^T (Z_s2 - mean)
        rs = torch.rsqrt(zs2.square().mean(1, keepdim=True) + eps)  # (B, 1, S) 1/sigma of LayerNorm(Z_s2)
        # ---- s2: style self-attention, Z_s3 = Z_s2 + s2(Z_s2) (the row means cancel in LayerNorm(Z_s3))
        q2, k2, v2 = torch.addcmul(self.c_s2, base, rs).view(B * nh, 3, hd, S).unbind(1)  # per head, (hd, S) each
        att = torch.softmax(torch.baddbmm(sbias.reshape(B * nh, 1, S), q2.transpose(1, 2), k2), -1)
        # values as (S, hd): the transposed operand is the small one, never the (S, S) attention
        y2 = torch.bmm(att, v2.transpose(1, 2)).view(B, nh, S, hd).transpose(1, 2).reshape(B, S, D)
        zs3 = torch.baddbmm(torch.add(zs2.transpose(1, 2), self.bo_s2), y2, self.Wo_s2.expand(B, D, D))  # (B, S, D)
        n3 = F.layer_norm(zs3, (D,), eps=eps)  # (B, S, D) LayerNorm(Z_s3), affine folded into c3
        # ---- c1: the window queries the style (cached keys / values), Z_c2 = Z_c1 + c1(.)
        q1 = q1.reshape(B, W, nh, hd).transpose(1, 2).reshape(B * nh, W, hd)
        a1 = torch.softmax(torch.baddbmm(sbias.reshape(B * nh, 1, S), q1, k1.view(B * nh, S, hd).transpose(1, 2)), -1)
        y1 = torch.bmm(a1, v1.view(B * nh, S, hd)).view(B, nh, W, hd).transpose(1, 2).reshape(BW, D)
        zc2 = torch.addmm(zc1 + self.bo_c1, y1, self.Wo_c1)
        # ---- c2: window self-attention, Z_c3 = Z_c2 + c2(.)
        n2 = F.layer_norm(zc2, (D,), eps=eps)
        if W == 1:  # one key: the attention is its value
            zc3 = torch.addmm(zc2 + self.b1_c2, n2, self.W1_c2)
        else:
            q, k, v = torch.addmm(self.b_c2, n2, self.W_c2).view(B, W, 3, nh, hd).permute(2, 0, 3, 1, 4).unbind(0)
            y = torch.softmax(q @ k.transpose(-1, -2), -1) @ v  # (B, nh, W, hd), no mask
            zc3 = torch.addmm(zc2 + self.bo_c2, y.transpose(1, 2).reshape(BW, D), self.Wo_c2)
        # ---- c3 with keys folded onto the queries (rows (frame, head)), values + output + eq. 5's
        # Linear folded (G3); Z_out = Z_c1 + Linear(Z_c3 + c3(.))
        qk = torch.addmm(self.b_q3, F.layer_norm(zc3, (D,), eps=eps), self.W_q3).view(B, W * nh, D)
        p3 = torch.softmax(torch.baddbmm(sbias.select(1, 0), qk, n3.transpose(1, 2)), -1)  # (B, W*nh, S)
        pooled = torch.bmm(p3, n3).view(BW, nh * D)
        zo = torch.addmm(zc1 + self.g3, pooled, self.G3)
        return torch.addmm(zo, zc3, self.Wout)  # (BW, D) content half of Z_out

    def _msm(self, lay: dict, d: torch.Tensor, st: SSMState, B: int, W: int, h: int):
        """One MSM iteration (eq. 7) on d (BW, D): fwd SSM from the carried state, bwd SSM over the
        window reversed from zero; returns the new d and the fwd state after hop frame h-1."""
        E, N, K = lay["E"], lay["N"], lay["K"]
        xf, xb, zg, skip = torch.addmm(lay["b_in"], d, lay["W_in"]).view(B, W, 4 * E + self.D).split(
            (E, E, 2 * E, self.D), 2)  # x_f, x_b, [z_f | z_b], skip
        # causal conv inputs: carried tail then the window (fwd); zeros then the reversed window (bwd,
        # which runs in its own reversed time)
        xp = torch.stack((torch.cat((st.conv.transpose(1, 2), xf), 1),
                          F.pad(xb.flip(1), (0, 0, K - 1, 0))))  # (2, B, K-1+W, E)
        xc = F.silu(torch.add((xp.unfold(2, K, 1) * lay["convw"]).sum(-1), lay["convb"]))  # (2, B, W, E)
        dpre, Bm, Cm = torch.baddbmm(lay["bx"], xc.reshape(2, B * W, E), lay["Wx"]).view(
            2, B, W, E + 2 * N).split((E, N, N), 3)
        delta = F.softplus(dpre)  # (2, B, W, E)
        dA = torch.exp(torch.clamp(delta.unsqueeze(4) * lay["A"], min=-DA_MAX))  # (2, B, W, E, N)
        bx = (delta * xc).unsqueeze(4) * Bm.unsqueeze(3)
        hcur = st.h * lay["fwd_only"]  # (2, B, E, N): the carried state (fwd), zeros (bwd)
        hs = []
        for dA_s, bx_s in zip(dA.unbind(2), bx.unbind(2)):  # the closed-form per-frame recurrence (ssm.py's step)
            hcur = torch.addcmul(bx_s, dA_s, hcur)
            hs.append(hcur)
        y = torch.addcmul((torch.stack(hs, 2) * Cm.unsqueeze(3)).sum(4), lay["Dk"], xc)  # (2, B, W, E)
        yf, yb = y.unbind(0)
        g = torch.cat((yf, yb.flip(1)), 2) * F.silu(zg)  # bwd back to window time, gated
        out = torch.addmm(lay["b_out"], g.view(B * W, 2 * E), lay["W_out"])  # Phi+ + Phi-
        gs, bs, gr, br, e = lay["ln"]
        d_new = F.layer_norm(skip.reshape(B * W, self.D), (self.D,), gs, bs, e) + \
            F.layer_norm(out, (self.D,), gr, br, e)
        new = SSMState(hs[h - 1].select(0, 0), xp.select(0, 0).narrow(1, h, K - 1).transpose(1, 2))
        return d_new, new
