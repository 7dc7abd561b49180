"""Rollout fine-tuning of the streaming student: train the K-step chain it actually runs.

`umsd distill` (model/net/distill.py) teaches each sampling step on its own: step k sees the
point x_tk a *perfect* K-step run would pass through. At run time step k sees the student's
own step k-1 result instead, and in the block-causal regime each hop-1 frame's x0 is an
independent guess from its own noise. The errors of those per-frame guesses do not cancel
from one frame to the next: streamed with the filter off, the distilled student's output has
3.7x the input's jerk (docs/eval/README.md), which the runtime then low-passes away, taking
some style with it.

`rollout_loss` runs the whole K-step DDIM chain from the pool's noise z, block-causal with
(hop, lookahead) (`sample_chain`, which runtime/engine.py's golden twin `reference_clip` runs
under no_grad), with gradients through every step, and scores the final x0 against the
teacher's (losses.match_teacher):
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

from .diffusion import DDIMScheduler, NoiseSchedule, StudentConfig, sample_loop
from .losses import match_teacher

ROLLOUT_HOPS = (1, 1, 1, 2, 4, 8)  # hop 1 half the time (see the docstring)


def sample_chain(model, z: torch.Tensor, content: torch.Tensor, cache, timesteps: list[int], hop: int,
                 lookahead: int) -> torch.Tensor:
    """The K-step DDIM chain over whole clips with the block-causal forward (hop, lookahead):
    z, content (B, T, 88) normalised, cache from encode_style -> x0 (B, T, 88). Differentiable;
    the runtime's golden twin (runtime/engine.py's reference_clip) is this under no_grad."""
    cfg = model.config
    sched = DDIMScheduler(NoiseSchedule(cfg.diffusion_steps, cfg.schedule))
    sched.set_timesteps(timesteps=timesteps)

    def denoise(k, t, x, _):
        tt = torch.full((z.shape[0],), t, dtype=torch.long, device=z.device)
        return model(x, tt, content, cache, hop=hop, lookahead=lookahead), None

    def update(x0, k, x):
        return sched.step(model.to_diffused(x0, content), k, x).prev_sample  # z0 for a residual network

    return sample_loop(denoise, update, z, sched.timesteps.tolist())[1]


def rollout_loss(student, norm, batch: dict, plan: StudentConfig, rng: np.random.Generator,
                 acc_weight: float) -> tuple[torch.Tensor, dict]:
    """One pool batch (distill.build_pool's fields): a random K of the student's plan, hop and
    lookahead, the chain from batch["z"], the teacher-matching terms plus acc_weight * acceleration."""
    K = int(rng.choice(plan.ks))
    hop = int(rng.choice(ROLLOUT_HOPS))
    la = int(rng.choice((0, 1, 2, 4)))
    cache = student.encode_style(batch["style"], batch["style_mask"])
    pred = sample_chain(student, batch["z"], batch["content"], cache, plan.timesteps_for(K), hop, la)
    m = match_teacher(norm, pred, batch["x0"])
    loss = m["feat"] + m["pos"] + m["vel"] + acc_weight * m["acc"]
    return loss, {**{k: v.item() for k, v in m.items()}, "K": K, "hop": hop, "lookahead": la}
