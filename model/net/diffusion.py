"""Diffusion process (paper eq. 1, T = 1000) and samplers behind one scheduler interface.

Decisions:
- Schedule: cosine (Nichol & Dhariwal 2021), as MDM uses for motion. A linear beta schedule
  destroys the signal early (alpha_bar is ~0 for the last ~third of the steps), so those
  steps teach nothing and few-step DDIM lands on poorly trained noise levels; the cosine
  one spreads the noise levels evenly in log-SNR. "linear" stays selectable.
- The network predicts x0 directly (paper 3.4, Ramesh et al.), so both samplers take the
  predicted x0 as `model_output_x0`.
- Interface (diffusers style): `set_timesteps(n)` or `set_timesteps(timesteps=[...])`, then
  for i, t in enumerate(sched.timesteps): x = sched.step(x0_hat, i, x, noise).prev_sample.
  The scheduler keeps no step counter: the caller passes the index. Few-step sampling (and
  the distilled student later) is the same interface with a short explicit timestep list.
- One K-step loop, `sample_loop`, for every caller: whole-clip sampling (sample.py), the
  teacher's pool (distill.py), the rollout chain (rollout.py), the window engine's per-step
  path (runtime/engine.py) and the fused window graph (fast_step.py's `sample_window`). The
  caller gives the network call and the update: `sched.step`, or on the streaming hot path
  `fused_step` with the deterministic DDIM step's two coefficients (`fused_coefficients`).
- The distilled student's sampling travels in its checkpoint as a `StudentConfig` (the K it
  offers and each K's timestep list), typed, instead of a dict keyed by str(K).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import torch


def make_alpha_bar(steps: int = 1000, schedule: str = "cosine") -> torch.Tensor:
    """alpha_bar_t for t = 0..steps-1 (float64, decreasing from ~1)."""
    if schedule == "cosine":
        s = 0.008
        f = lambda t: math.cos((t / steps + s) / (1 + s) * math.pi / 2) ** 2  # noqa: E731
        betas = torch.tensor([min(1 - f(i + 1) / f(i), 0.999) for i in range(steps)], dtype=torch.float64)
    elif schedule == "linear":
        scale = 1000 / steps
        betas = torch.linspace(scale * 1e-4, scale * 0.02, steps, dtype=torch.float64)
    else:
        raise ValueError(f"unknown noise schedule {schedule!r} (cosine | linear)")
    return torch.cumprod(1 - betas, 0)


def default_timesteps(k: int, T: int = 1000) -> list[int]:
    """K evenly spaced noise levels from T-1 down, without the useless t = 0 step: the short
    explicit timestep list of few-step sampling (the distilled student and the runtime)."""
    return [int(round((T - 1) * (1 - i / k))) for i in range(k)]


class NoiseSchedule:
    """The forward process q(x_t | x_0) = N(sqrt(ab_t) x0, (1 - ab_t) I)."""

    def __init__(self, steps: int = 1000, schedule: str = "cosine"):
        self.num_train_timesteps = steps
        self.alpha_bar = make_alpha_bar(steps, schedule)  # (T,) float64

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x0 (B, ..., D), t (B,) long, noise like x0 -> x_t."""
        ab = self.alpha_bar.to(x0.device)[t].to(x0.dtype).view(-1, *([1] * (x0.dim() - 1)))
        return ab.sqrt() * x0 + (1 - ab).sqrt() * noise


@dataclass
class StepOutput:
    prev_sample: torch.Tensor  # x_{t_prev}
    pred_x0: torch.Tensor


class _Scheduler:
    def __init__(self, schedule: NoiseSchedule):
        self.schedule = schedule
        self.timesteps = torch.empty(0, dtype=torch.long)

    def set_timesteps(self, num_inference_steps: int | None = None, timesteps: Sequence[int] | None = None):
        """Evenly spaced descending steps (t_0 = T-1 ... ), or an explicit descending list."""
        T = self.schedule.num_train_timesteps
        if timesteps is not None:
            ts = [int(t) for t in timesteps]
            if not ts or any(not 0 <= t < T for t in ts) or any(a <= b for a, b in zip(ts, ts[1:])):
                raise ValueError(f"timesteps must be strictly decreasing integers in [0, {T}), got {ts}")
        else:
            n = int(num_inference_steps or 0)
            if not 1 <= n <= T:
                raise ValueError(f"num_inference_steps must be in 1..{T}, got {num_inference_steps}")
            ts = torch.linspace(T - 1, 0, n).round().long().tolist()
        self.timesteps = torch.tensor(ts, dtype=torch.long)
        return self

    def _abs(self, i: int, dtype, device):
        ab = self.schedule.alpha_bar
        t = int(self.timesteps[i])
        prev = int(self.timesteps[i + 1]) if i + 1 < len(self.timesteps) else -1
        a_t = ab[t]
        a_p = ab[prev] if prev >= 0 else torch.tensor(1.0, dtype=torch.float64)
        return a_t.to(dtype=dtype, device=device), a_p.to(dtype=dtype, device=device)


class DDPMScheduler(_Scheduler):
    """Ancestral sampling (Ho et al. 2020, eq. 6-7), respaced to the chosen timesteps."""

    def step(self, model_output_x0: torch.Tensor, t_index: int, sample: torch.Tensor,
             noise: torch.Tensor | None = None) -> StepOutput:
        a_t, a_p = self._abs(t_index, sample.dtype, sample.device)
        beta = 1 - a_t / a_p  # respaced beta between t and t_prev
        x0 = model_output_x0
        # posterior mean of q(x_{t_prev} | x_t, x0)
        mean = (a_p.sqrt() * beta / (1 - a_t)) * x0 + ((1 - beta).sqrt() * (1 - a_p) / (1 - a_t)) * sample
        if t_index + 1 >= len(self.timesteps):
            return StepOutput(x0, x0)  # last step: the posterior collapses to x0
        var = beta * (1 - a_p) / (1 - a_t)
        if noise is None:
            raise ValueError("DDPM step needs noise (pass a tensor shaped like the sample)")
        return StepOutput(mean + var.sqrt() * noise, x0)


class DDIMScheduler(_Scheduler):
    """DDIM (Song et al. 2021, eq. 12); eta = 0 is deterministic and ignores `noise`."""

    def __init__(self, schedule: NoiseSchedule, eta: float = 0.0):
        super().__init__(schedule)
        self.eta = eta

    def step(self, model_output_x0: torch.Tensor, t_index: int, sample: torch.Tensor,
             noise: torch.Tensor | None = None) -> StepOutput:
        a_t, a_p = self._abs(t_index, sample.dtype, sample.device)
        x0 = model_output_x0
        if t_index + 1 >= len(self.timesteps):
            return StepOutput(x0, x0)
        eps = (sample - a_t.sqrt() * x0) / (1 - a_t).sqrt()
        sigma = self.eta * ((1 - a_p) / (1 - a_t) * (1 - a_t / a_p)).sqrt()
        prev = a_p.sqrt() * x0 + (1 - a_p - sigma ** 2).clamp_min(0).sqrt() * eps
        if self.eta > 0:
            if noise is None:
                raise ValueError("DDIM with eta > 0 needs noise")
            prev = prev + sigma * noise
        return StepOutput(prev, x0)

    def step_coefficients(self, t_index: int) -> tuple[float, float]:
        """eta = 0: `step(x0, i, x).prev_sample == c_x0 * x0 + c_x * x` (same math, two ops instead
        of ~15 for the streaming hot path; tests check it against `step`)."""
        if self.eta != 0:
            raise ValueError("step_coefficients is the deterministic (eta = 0) step only")
        if t_index + 1 >= len(self.timesteps):
            return 1.0, 0.0
        a_t, a_p = (float(v) for v in self._abs(t_index, torch.float64, "cpu"))
        c_x = math.sqrt(1 - a_p) / math.sqrt(1 - a_t)
        return math.sqrt(a_p) - c_x * math.sqrt(a_t), c_x

    def fused_coefficients(self) -> list[tuple[float, float]]:
        """`step_coefficients` of every step index: the K (c_x0, c_x) pairs `fused_step` takes."""
        return [self.step_coefficients(k) for k in range(len(self.timesteps))]


def fused_step(x0: torch.Tensor, x: torch.Tensor, coef: tuple[float, float]) -> torch.Tensor:
    """The deterministic DDIM step (eq. 12, eta = 0) as c_x0 * x0 + c_x * x, coef from
    `DDIMScheduler.step_coefficients`; the last step (c_x = 0) hands x0 on as it is."""
    c0, c1 = coef
    return x0 if c1 == 0.0 else torch.add(x0 * c0, x, alpha=c1)


def sample_loop(denoise: Callable[[int, int, torch.Tensor, Any], tuple[torch.Tensor, Any]],
                update: Callable[[torch.Tensor, int, torch.Tensor], torch.Tensor], x: torch.Tensor,
                timesteps: Sequence[int],
                states: Sequence[Any] | None = None) -> tuple[torch.Tensor, torch.Tensor, list]:
    """The K-step sampling loop (the one of the package; module doc):

        for k, t in enumerate(timesteps):
            x0_k, state_k = denoise(k, t, x, state_k)   # network call: x0 prediction at t
            x = update(x0_k, k, x)                      # scheduler step to the next level

    x (B, T, D) the start sample (x_T, noise); states: per step index k whatever `denoise`
    carries for that step (the streaming forward-SSM states), or None. Returns (x after the
    last step, the last x0 prediction, the K new states). Plain Python around tensor ops:
    the fused window graph traces through it unchanged."""
    K = len(timesteps)
    if states is not None and len(states) != K:
        raise ValueError(f"sample_loop: {len(states)} states for {K} steps")
    x0, new = x, []
    for k, t in enumerate(timesteps):
        x0, s = denoise(k, int(t), x, states[k] if states is not None else None)
        new.append(s)
        x = update(x0, k, x)
    return x, x0, new


@dataclass(frozen=True)
class StudentConfig:
    """The few-step student's sampling, saved in its checkpoint ("student", `to_dict`): which
    K it was distilled for and each K's descending timestep list (default_timesteps), over the
    noise schedule of its network (UMSDConfig.diffusion_steps / schedule)."""

    timesteps: tuple[tuple[int, ...], ...]  # one descending list per K offered, K = len(list)
    diffusion_steps: int = 1000
    schedule: str = "cosine"

    def __post_init__(self) -> None:
        ts = tuple(tuple(int(t) for t in row) for row in self.timesteps)
        object.__setattr__(self, "timesteps", ts)
        ks = [len(r) for r in ts]
        if not ts or 0 in ks or len(set(ks)) != len(ks):
            raise ValueError(f"StudentConfig: one non-empty timestep list per K expected, got {ts}")
        for r in ts:
            if any(not 0 <= t < self.diffusion_steps for t in r) or any(a <= b for a, b in zip(r, r[1:])):
                raise ValueError(f"StudentConfig: timesteps must be strictly decreasing in "
                                 f"[0, {self.diffusion_steps}), got {r}")
        if self.schedule not in ("cosine", "linear"):
            raise ValueError(f"StudentConfig: schedule must be 'cosine' or 'linear', got {self.schedule!r}")

    @property
    def ks(self) -> tuple[int, ...]:
        """The K (sampling steps) offered, ascending."""
        return tuple(sorted(len(r) for r in self.timesteps))

    def timesteps_for(self, K: int) -> list[int] | None:
        """K's timestep list, None when the student was not distilled for K."""
        return next((list(r) for r in self.timesteps if len(r) == K), None)

    @classmethod
    def default(cls, ks: Sequence[int], diffusion_steps: int = 1000, schedule: str = "cosine") -> "StudentConfig":
        return cls(tuple(tuple(default_timesteps(k, diffusion_steps)) for k in sorted(ks)), diffusion_steps, schedule)

    def to_dict(self) -> dict:
        """Plain python (lists, ints, str): loadable with torch.load(weights_only=True)."""
        return {"timesteps": [list(r) for r in self.timesteps], "diffusion_steps": self.diffusion_steps,
                "schedule": self.schedule}

    @classmethod
    def from_dict(cls, d: dict) -> "StudentConfig":
        return cls(tuple(tuple(r) for r in d["timesteps"]), int(d["diffusion_steps"]), str(d["schedule"]))

    @classmethod
    def from_legacy(cls, by_k: dict, diffusion_steps: int = 1000, schedule: str = "cosine") -> "StudentConfig":
        """The older checkpoints' `student_timesteps` extra ({str(K): [t, ...]}) -> StudentConfig."""
        bad = [k for k, r in by_k.items() if int(k) != len(r)]
        if bad:
            raise ValueError(f"student_timesteps: K {bad} do not match their lists' lengths")
        return cls(tuple(tuple(by_k[k]) for k in sorted(by_k, key=int)), diffusion_steps, schedule)


def make_scheduler(kind: str, schedule: NoiseSchedule, **kw) -> _Scheduler:
    if kind == "ddpm":
        return DDPMScheduler(schedule)
    if kind == "ddim":
        return DDIMScheduler(schedule, **kw)
    raise ValueError(f"unknown sampler {kind!r} (ddpm | ddim)")
