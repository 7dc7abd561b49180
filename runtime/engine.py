"""The window engine: few-step diffusion sampling over a stream of model-rate frames.

A stream's normalised content features arrive a few frames at a time. Every `hop` frames
(plus `lookahead` frames of look-ahead content) the engine denoises one window with K
sampling steps. Each step index k keeps its own forward-SSM state per style slot
(`DenoiserState`), carried from window to window: the step-k computation of window w needs
only the step-k inputs of windows <= w, so carrying per-step states reproduces running the
whole clip through the block-causal network K times (`reference_clip`, the golden twin).

Style slots: a stream holds one or more style conditionings (a crossfade or a blend keeps
two). All slots of a stream share one sample x; their x0 predictions are mixed per frame by
the slots' weights before each DDIM step (mixing in x0 space keeps one trajectory, so
switching style never makes the output jump).

Glossary: B rows (stream x slot), h frames in this window's hop, l lookahead frames present,
D = 88 feature width, K steps.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import torch

from umsd_live.model.net.attention import StyleCache
from umsd_live.model.net.denoiser import DenoiserState, UMSDNet
from umsd_live.model.net.diffusion import DDIMScheduler, NoiseSchedule, default_timesteps  # noqa: F401 (re-export)
from umsd_live.model.net.diffusion import fused_step, sample_loop
from umsd_live.model.net.fast_step import FastDenoiser, FastStyle
from umsd_live.model.net.rollout import sample_chain
from umsd_live.model.net.ssm import SSMState

NOISE_SALT = 1_000_003
_NO_FRAMES = torch.zeros(0, 88)  # shared, read-only: "no frames completed" for a stream


def frame_noise(seed: int, f0: int, n: int, d: int) -> torch.Tensor:
    """Initial noise for model frames f0..f0+n-1: (n, d), a pure function of (seed, frame),
    so any windowing of a clip sees the same noise."""
    out = torch.empty(n, d)
    for i in range(n):
        g = torch.Generator().manual_seed(seed * NOISE_SALT + f0 + i)
        out[i] = torch.randn(d, generator=g)
    return out


@dataclass(frozen=True)
class StyleSlot:
    """One style conditioning of a stream (frozen: a window returns new slots)."""

    name: str
    cache: StyleCache  # (1, S, D)
    den: tuple[DenoiserState, ...]  # per step index k, batch 1
    weight: float = 1.0  # current weight
    target: float = 1.0  # weight it ramps to
    rate: float = 0.0  # weight change per model frame (0 = fixed)

    def weights(self, h: int) -> tuple[torch.Tensor, "StyleSlot"]:
        """(h,) per-frame weights of the next h frames, and the slot with its ramp advanced
        past them (this slot is not changed)."""
        if self.rate == 0.0:
            return torch.full((h,), self.weight), self
        sign = 1.0 if self.target > self.weight else -1.0
        w = self.weight + sign * self.rate * torch.arange(1, h + 1, dtype=torch.float32)
        w = w.clamp(max=self.target) if sign > 0 else w.clamp(min=self.target)
        weight = float(w[-1])
        return w, replace(self, weight=weight, rate=0.0 if weight == self.target else self.rate)


@dataclass(frozen=True)
class EngineState:
    """Per-stream state of the window engine (frozen; every engine call returns a new one)."""

    seed: int
    slots: tuple[StyleSlot, ...]
    buf: torch.Tensor = field(default_factory=lambda: torch.zeros(0, 88))  # (n, D) not yet output
    frames_done: int = 0  # model frames already output

    def __post_init__(self) -> None:
        if not isinstance(self.slots, tuple):  # callers may pass a list; the state holds a tuple
            object.__setattr__(self, "slots", tuple(self.slots))


def _cat_states(states: list[DenoiserState]) -> DenoiserState:
    n = len(states[0].ssm)
    return DenoiserState(tuple(SSMState(torch.cat([s.ssm[i].h for s in states]),
                                        torch.cat([s.ssm[i].conv for s in states])) for i in range(n)))


def _split_state(state: DenoiserState, n: int) -> list[DenoiserState]:
    return [DenoiserState(tuple(SSMState(s.h[r:r + 1], s.conv[r:r + 1]) for s in state.ssm)) for r in range(n)]


def _cat_caches(caches: list[StyleCache]) -> StyleCache:
    S = max(c.z.shape[1] for c in caches)
    z = torch.cat([torch.nn.functional.pad(c.z, (0, 0, 0, S - c.z.shape[1])) for c in caches])
    m = torch.cat([torch.nn.functional.pad(c.mask, (0, S - c.mask.shape[1])) for c in caches])
    return StyleCache(z, m)


class WindowEngine:
    """Stateless driver of one model; all per-stream data lives in EngineState."""

    def __init__(self, model: UMSDNet, timesteps: list[int], hop: int, lookahead: int, fast: bool = True,
                 compile: bool = False):
        """fast=True runs windows through FastDenoiser (model/net/fast_step.py, tested against
        UMSDNet.step_window, its reference twin); fast=False through step_window itself.
        compile: FastDenoiser compiles the shapes it meets inside its `compiling()` block."""
        if hop < 1 or lookahead < 0:
            raise ValueError(f"hop must be >= 1 and lookahead >= 0, got hop={hop}, lookahead={lookahead}")
        self.model = model
        self.fast = FastDenoiser(model, compile=compile) if fast and model.config.norm == "layer" else None
        self._fast_styles: dict[int, tuple[StyleCache, FastStyle]] = {}
        self._batch: tuple[list[FastStyle], FastStyle] | None = None  # last rows' styles and their cat
        self.hop, self.lookahead = hop, lookahead
        # the sampling plan, derived here once: the K timesteps and their fused DDIM (eta 0) steps
        self.sched = DDIMScheduler(NoiseSchedule(model.config.diffusion_steps, model.config.schedule))
        self.sched.set_timesteps(timesteps=timesteps)
        self.ts = [int(t) for t in self.sched.timesteps]
        self.K = len(self.ts)
        self.coefs = self.sched.fused_coefficients()

    def _fast_style(self, cache: StyleCache) -> FastStyle:
        got = self._fast_styles.get(id(cache))
        if got is None or got[0] is not cache:
            if len(self._fast_styles) >= 64:  # styles come and go (eval, live style paths): stay bounded
                self._fast_styles.clear()
            got = self._fast_styles[id(cache)] = (cache, self.fast.prepare_style(cache))
        return got[1]

    def _batch_style(self, rows) -> FastStyle:
        """The rows' FastStyles as one batch. The same avatars with the same styles come window
        after window, so the padded concatenation is kept until the rows' styles change."""
        styles = [self._fast_style(slot.cache) for _, slot in rows]
        if len(styles) == 1:
            return styles[0]
        if self._batch is None or len(self._batch[0]) != len(styles) or \
                any(a is not b for a, b in zip(self._batch[0], styles)):
            self._batch = (styles, FastStyle.cat(styles))
        return self._batch[1]

    def new_slot(self, name: str, cache: StyleCache, weight: float = 1.0) -> StyleSlot:
        return StyleSlot(name, cache, tuple(self.model.zero_state(1) for _ in range(self.K)), weight, weight)

    def push(self, st: EngineState, feats: torch.Tensor) -> EngineState:
        """The state with feats (n, D) appended to its buffer (a new tensor; st is not changed)."""
        return replace(st, buf=torch.cat((st.buf, feats.to(st.buf.dtype))))

    def ready(self, st: EngineState, final: bool = False) -> tuple[int, int] | None:
        """(h, l) of the next window, or None when not enough frames have arrived."""
        n = st.buf.shape[0]
        if n >= self.hop + self.lookahead:
            return self.hop, self.lookahead
        if final and n > 0:
            h = min(self.hop, n)
            return h, min(self.lookahead, n - h)
        return None

    def run(self, states: list[EngineState], final: bool = False) -> tuple[list[torch.Tensor], list[EngineState]]:
        """Denoise every ready window of every stream, batching streams whose windows have the
        same shape. Returns per stream the x0 of all frames completed now, (n_i, D) normalised,
        and the streams' new states (the given states are not changed)."""
        if not any(self.ready(st, final) for st in states):  # most 60 fps ticks: no window, no torch
            return [_NO_FRAMES] * len(states), list(states)
        with torch.no_grad():
            return self._run(list(states), final)

    def _run(self, states: list[EngineState], final: bool) -> tuple[list[torch.Tensor], list[EngineState]]:
        outs: list[list[torch.Tensor]] = [[] for _ in states]
        while True:
            groups: dict[tuple[int, int], list[int]] = {}
            for i, st in enumerate(states):
                hl = self.ready(st, final)
                if hl is not None:
                    groups.setdefault(hl, []).append(i)
            if not groups:
                break
            for (h, l), idx in groups.items():
                x0s, news = self._window([states[i] for i in idx], h, l)
                for i, x0, new in zip(idx, x0s, news):
                    outs[i].append(x0)
                    states[i] = new
        return [(o[0] if len(o) == 1 else torch.cat(o)) if o else _NO_FRAMES for o in outs], states

    def _window(self, sts: list[EngineState], h: int, l: int) -> tuple[tuple[torch.Tensor, ...], list[EngineState]]:
        rows = [(si, slot) for si, st in enumerate(sts) for slot in st.slots]
        if len(rows) == 1:  # one stream, one style: views, no copies
            cw = sts[0].buf[: h + l][None]  # (1, h+l, D)
            x = frame_noise(sts[0].seed, sts[0].frames_done, h, cw.shape[-1])[None]  # (1, h, D)
        else:
            cw = torch.stack([sts[si].buf[: h + l] for si, _ in rows])  # (R, h+l, D)
            x = torch.stack([frame_noise(st.seed, st.frames_done, h, cw.shape[-1]) for st in sts])  # (B, h, D)
        # one slot per stream at full weight (the common case): no per-frame mixing of slots
        plain = len(rows) == len(sts) and all(slot.rate == 0.0 and slot.weight == 1.0 for _, slot in rows)
        if plain and self.fast is not None:
            x0, new_rows = self._sample_fused(rows, x, cw)
        else:
            x0, new_rows = self._sample_steps(rows, len(sts), h, x, cw, plain)
        slots: list[list[StyleSlot]] = [[] for _ in sts]
        for (si, _), slot in zip(rows, new_rows):
            slots[si].append(slot)
        news = []
        for st, ss in zip(sts, slots):
            kept = tuple(s for s in ss if not (s.rate == 0.0 and s.weight == 0.0)) or tuple(ss[:1])
            news.append(replace(st, buf=st.buf[h:], frames_done=st.frames_done + h, slots=kept))
        return x0.unbind(0), news

    def _sample_fused(self, rows, x: torch.Tensor, cw: torch.Tensor) -> tuple[torch.Tensor, list[StyleSlot]]:
        """All K steps in one graph call (FastDenoiser.sample_window); one row per stream.
        -> x0 (B, h, D) and the rows' slots with their new per-step states."""
        style = self._batch_style(rows)
        ts = self.ts
        if len(rows) == 1:  # no state cat/split for a single stream
            slot = rows[0][1]
            x0, den = self.fast.sample_window(x, cw, style, list(slot.den), ts, self.coefs)
            return x0, [replace(slot, den=tuple(den))]
        dens = [_cat_states([slot.den[k] for _, slot in rows]) for k in range(self.K)]
        x0, news = self.fast.sample_window(x, cw, style, dens, ts, self.coefs)
        return x0, _with_dens([slot for _, slot in rows], news)

    def _sample_steps(self, rows, B: int, h: int, x: torch.Tensor, cw: torch.Tensor,
                      plain: bool) -> tuple[torch.Tensor, list[StyleSlot]]:
        """K single-step calls; the slots' x0 predictions are mixed per frame by their weights
        (crossfades, blends) before each DDIM step. x (B, h, D) -> x0 (B, h, D), and the rows'
        slots with their new per-step states and ramps."""
        R = len(rows)
        slots = [slot for _, slot in rows]
        if self.fast is not None:
            style = self._batch_style(rows)
            denoise = self.fast.step_window
        else:
            style = _cat_caches([slot.cache for _, slot in rows])
            denoise = self.model.step_window
        if not plain:
            ramps = [slot.weights(h) for slot in slots]  # the ramps advanced in the new slots
            w = torch.stack([wt for wt, _ in ramps])  # (R, h)
            slots = [s for _, s in ramps]
            row_stream = torch.tensor([si for si, _ in rows])
            wsum = torch.zeros(B, h).index_add_(0, row_stream, w).clamp_min(1e-8)

        def step(k: int, t: int, x: torch.Tensor, den: DenoiserState):
            tt = torch.full((R,), t, dtype=torch.long)
            x0_rows, den_new = denoise(x if plain else x[row_stream], tt, cw, style, den)  # (R, h, D)
            if plain:
                return x0_rows, den_new
            # mix the slots' predictions per frame (x0 space), then one DDIM step per stream
            return torch.zeros_like(x).index_add_(0, row_stream, x0_rows * w[..., None]) / wsum[..., None], den_new

        dens = [_cat_states([slot.den[k] for _, slot in rows]) for k in range(self.K)]
        # fused_step with coefs[k] == self.sched.step(x0, k, x).prev_sample
        _, x0, news = sample_loop(step, lambda x0, k, x: fused_step(x0, x, self.coefs[k]), x, self.ts, dens)
        return x0, _with_dens(slots, news)


def _with_dens(slots: list[StyleSlot], news: list[DenoiserState]) -> list[StyleSlot]:
    """Per step k a batched state over the rows -> each row's slot with its own K states."""
    per_row = [_split_state(dn, len(slots)) for dn in news]  # [k][row]
    return [replace(slot, den=tuple(per_row[k][r] for k in range(len(news)))) for r, slot in enumerate(slots)]


@torch.no_grad()
def reference_clip(model: UMSDNet, content: torch.Tensor, style: StyleCache, timesteps: list[int],
                   hop: int, lookahead: int, seed: int) -> torch.Tensor:
    """Golden twin: the same K-step sampling over a whole clip at once with the block-causal
    forward (hop, lookahead), from the streams' per-frame noise (the chain rollout fine-tuning
    trains, model/net/rollout.py). content (T, D) normalised -> x0 (T, D)."""
    T, D = content.shape
    return sample_chain(model, frame_noise(seed, 0, T, D)[None], content[None], style, timesteps, hop, lookahead)[0]
