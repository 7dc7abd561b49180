"""Rollout fine-tuning of the streaming student: train the K-step chain it actually runs.

`umsd distill` (model/net/distill.py) teaches each sampling step on its own: step k sees the
point x_tk a *perfect* K-step run would pass through. At run time step k sees the student's
own step k-1 result instead, and in the block-causal regime each hop-1 frame's x0 is an
independent guess from its own noise. The errors of those per-frame guesses do not cancel
from one frame to the next: streamed with the filter off, the distilled student's output has
3.7x the input's jerk (docs/eval/README.md), which the runtime then low-passes away, taking
some style with it.

`rollout_loss` runs the whole K-step DDIM chain from the pool's noise z, block-causal with
(hop, lookahead), exactly as runtime/engine.py's `reference_clip` (the streaming golden twin)
does, with gradients through every step, and scores the final x0 against the teacher's:
  L1 on normalised features + L1 on FK joint positions (dm) + L1 on joint velocities (m/s)
  + acc_weight * L1 on joint accelerations (m/s^2),
the last one against frame-to-frame jitter, the thing the runtime's filter exists for.
Decisions:
  - K is drawn from {1, 2, 4} as in distillation: the runtime offers all three.
  - hop 1 (every frame its own window, the runtime's default and the case where the jitter
    lives) is drawn half the time, hops 2, 4, 8 the rest; lookahead uniform over {0, 1, 2, 4}.
  - The loss compares against the teacher's offline sample from the same z, so the student
    still learns the teacher's (guided) transfer, not a smoothed copy of the content.
"""
from __future__ import annotations

import numpy as np
import torch

from .diffusion import DDIMScheduler, NoiseSchedule
from .losses import MODEL_FPS, motion_positions

ROLLOUT_HOPS = (1, 1, 1, 2, 4, 8)  # hop 1 half the time (see the docstring)


def _vel(p: torch.Tensor) -> torch.Tensor:
    """(B, T, J, 3) cm -> (B, T-1, J, 3) m/s"""
    return (p[:, 1:] - p[:, :-1]) * (MODEL_FPS / 100.0)


def _acc(p: torch.Tensor) -> torch.Tensor:
    """(B, T, J, 3) cm -> (B, T-2, J, 3) m/s^2"""
    return (p[:, 2:] - 2 * p[:, 1:-1] + p[:, :-2]) * (MODEL_FPS ** 2 / 100.0)


def rollout_x0(student, batch: dict, timesteps: list[int], hop: int, lookahead: int) -> torch.Tensor:
    """The student's K-step DDIM chain from batch["z"] (B, W, 88), block-causal -> x0 (B, W, 88),
    differentiable. Same math as runtime/engine.py's reference_clip, batched."""
    cfg = student.config
    sched = DDIMScheduler(NoiseSchedule(cfg.diffusion_steps, cfg.schedule))
    sched.set_timesteps(timesteps=timesteps)
    B = batch["z"].shape[0]
    cache = student.encode_style(batch["style"], batch["style_mask"])
    x = batch["z"]
    x0 = x
    for k in range(len(timesteps)):
        t = torch.full((B,), int(sched.timesteps[k]), dtype=torch.long)
        x0 = student(x, t, batch["content"], cache, hop=hop, lookahead=lookahead)
        x = sched.step(x0, k, x).prev_sample
    return x0


def rollout_loss(student, norm, batch: dict, timesteps: dict[str, list[int]], rng: np.random.Generator,
                 acc_weight: float) -> tuple[torch.Tensor, dict]:
    K = str(int(rng.choice(sorted(int(k) for k in timesteps))))
    hop = int(rng.choice(ROLLOUT_HOPS))
    la = int(rng.choice((0, 1, 2, 4)))
    pred = rollout_x0(student, batch, timesteps[K], hop, la)
    l_feat = (pred - batch["x0"]).abs().mean()
    pos_p, _ = motion_positions(norm.denorm_motion(pred))
    with torch.no_grad():
        pos_t, _ = motion_positions(norm.denorm_motion(batch["x0"]))
    l_pos = (pos_p - pos_t).abs().mean() / 10.0
    l_vel = (_vel(pos_p) - _vel(pos_t)).abs().mean()
    l_acc = (_acc(pos_p) - _acc(pos_t)).abs().mean()
    loss = l_feat + l_pos + l_vel + acc_weight * l_acc
    return loss, {"feat": l_feat.item(), "pos": l_pos.item(), "vel": l_vel.item(), "acc": l_acc.item(),
                  "K": int(K), "hop": hop, "lookahead": la}
