"""Whole-clip sampling with a trained UMSD network: the loop that the scheduler interface leaves to the caller.

    x_T ~ N(0, I);  for i, t in enumerate(sched.timesteps):
        x0_hat = net(x_t, t, content, style_cache, hop, lookahead)       # x0 prediction
        x_t    = sched.step(x0_hat, i, x_t, noise_i).prev_sample
Raw (de-normalised) features in and out; quaternions of the result are re-normalised.
hop=None is the offline (bidirectional) model; hop=H, lookahead=L gives the numbers the
streaming runtime computes window by window (the golden reference of issue #4).
"""
from __future__ import annotations

import torch

from model.motion.features import D_ROT

from .denoiser import UMSDNet
from .diffusion import NoiseSchedule, make_scheduler


@torch.no_grad()
def sample_clip(model: UMSDNet, stats, content: torch.Tensor, style_pos: torch.Tensor, steps: int = 20,
                sampler: str = "ddim", hop: int | None = None, lookahead: int = 0,
                generator: torch.Generator | None = None, style_mask: torch.Tensor | None = None) -> torch.Tensor:
    """content (B, T, 88) raw motion features, style_pos (B, S, 63) raw style positions -> stylised (B, T, 88) raw.

    stats: the checkpoint's Normalizer (or a NormStats). K = `steps` network calls.
    """
    if content.dim() != 3 or style_pos.dim() != 3:
        raise ValueError(f"content (B, T, 88) and style (B, S, 63) expected, got {tuple(content.shape)}, "
                         f"{tuple(style_pos.shape)}")
    if content.shape[1] < 1:
        raise ValueError("content clip has no frames")
    if style_pos.shape[1] < 1:
        raise ValueError("style clip has no frames")
    c = model.config
    dev, dt = content.device, next(model.parameters()).dtype
    cn = stats.normalize_motion(content.to(dt))
    cache = model.encode_style(stats.normalize_style(style_pos.to(dt)), style_mask)
    sched = make_scheduler(sampler, NoiseSchedule(c.diffusion_steps, c.schedule)).set_timesteps(steps)
    x = torch.randn(cn.shape, generator=generator, dtype=dt).to(dev)
    B = cn.shape[0]
    for i, t in enumerate(sched.timesteps.tolist()):
        tt = torch.full((B,), t, dtype=torch.long, device=dev)
        x0 = model(x, tt, cn, cache, hop=hop, lookahead=lookahead)
        noise = torch.randn(cn.shape, generator=generator, dtype=dt).to(dev)
        x = sched.step(x0, i, x, noise).prev_sample
    raw = stats.denormalize_motion(x)
    q = raw[..., :D_ROT].reshape(*raw.shape[:-1], -1, 4)
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    return torch.cat((q.reshape(*raw.shape[:-1], D_ROT), raw[..., D_ROT:]), -1)
