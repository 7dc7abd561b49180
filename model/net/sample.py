"""Whole-clip sampling with a trained UMSD network, through the package's one K-step loop
(diffusion.sample_loop):

    x_T ~ N(0, I);  for i, t in enumerate(sched.timesteps):
        x0_hat = net(x_t, t, content, style_cache, hop, lookahead)       # x0 prediction
        x_t    = sched.step(x0_hat, i, x_t, noise_i).prev_sample
Raw (de-normalised) features in and out; quaternions of the result are re-normalised.
A residual network (config residual) diffuses z = (x0 - content) / s: the loop steps z with
z0_hat = model.to_diffused(x0_hat, content) and returns content + s * z (denoiser.py).
hop=None is the offline (bidirectional) model; hop=H, lookahead=L gives the numbers the
streaming runtime computes window by window (the golden reference of issue #4).

Style guidance (not in the paper; decision): classifier-free guidance needs an
"unconditional" style, which this model never saw. It did learn (L_dcc) that a style example
in the content's own style means "reproduce the content", so the content's own joint
positions serve as the negative condition:
    x0 = x0(style) + w * (x0(style) - x0(content as its own style))
w = 0 is plain sampling; w > 0 pushes the result away from the input's style, towards the
example's. Both conditionings run as one batch of 2B rows.
"""
from __future__ import annotations

import torch

from umsd_live.model.motion.features import D_ROT, from_vector, local_positions

from .denoiser import UMSDNet
from .diffusion import NoiseSchedule, make_scheduler, sample_loop


@torch.no_grad()
def sample_clip(model: UMSDNet, stats, content: torch.Tensor, style_pos: torch.Tensor, steps: int = 20,
                sampler: str = "ddim", hop: int | None = None, lookahead: int = 0,
                generator: torch.Generator | None = None, style_mask: torch.Tensor | None = None,
                guidance: float = 0.0) -> torch.Tensor:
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
    if guidance:
        style_pos, style_mask = guided_styles(content.to(dt), style_pos.to(dt), style_mask)
    cache = model.encode_style(stats.normalize_style(style_pos.to(dt)), style_mask)
    sched = make_scheduler(sampler, NoiseSchedule(c.diffusion_steps, c.schedule)).set_timesteps(steps)
    x = torch.randn(cn.shape, generator=generator, dtype=dt).to(dev)

    def update(x0, i, x):  # each step's noise is drawn after its network call, as ever
        noise = torch.randn(cn.shape, generator=generator, dtype=dt).to(dev)
        return sched.step(model.to_diffused(x0, cn), i, x, noise).prev_sample

    x, _, _ = sample_loop(lambda i, t, x, _: (guided_x0(model, x, t, cn, cache, guidance, hop, lookahead), None),
                          update, x, sched.timesteps.tolist())
    raw = stats.denormalize_motion(model.from_diffused(x, cn))
    q = raw[..., :D_ROT].reshape(*raw.shape[:-1], -1, 4)
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    return torch.cat((q.reshape(*raw.shape[:-1], D_ROT), raw[..., D_ROT:]), -1)


def guided_x0(model: UMSDNet, x: torch.Tensor, t: int, content: torch.Tensor, cache, guidance: float = 0.0,
              hop: int | None = None, lookahead: int = 0) -> torch.Tensor:
    """One x0 prediction at timestep t: x (B, T, 88) and content (B, T, 88) normalised. With
    guidance w > 0 the style cache holds the 2B rows of `guided_styles`, both conditionings run
    as one batch and x0 = x0(style) + w (x0(style) - x0(own style))."""
    B = x.shape[0]
    if not guidance:
        return model(x, torch.full((B,), t, dtype=torch.long, device=x.device), content, cache,
                     hop=hop, lookahead=lookahead)
    tt = torch.full((2 * B,), t, dtype=torch.long, device=x.device)
    x0c, x0n = model(torch.cat((x, x)), tt, torch.cat((content, content)), cache, hop=hop,
                     lookahead=lookahead).chunk(2)
    return x0c + guidance * (x0c - x0n)


def guided_styles(content: torch.Tensor, style_pos: torch.Tensor, style_mask: torch.Tensor | None,
                  content_mask: torch.Tensor | None = None):
    """Raw content (B, T, 88) and style (B, S, 63) -> the 2B style rows of style guidance
    ([style; content's own positions], padded to a common length) and their mask (2B, S');
    content_mask (B, T) marks the content's padding frames, which the own-style rows leave out."""
    B, T = content.shape[:2]
    rot, root = from_vector(content)
    own = local_positions(rot, root[..., 3]).reshape(B, T, -1).to(style_pos.dtype)  # (B, T, 63)
    S = style_pos.shape[1]
    L = max(S, T)
    dev = style_pos.device
    m_s = style_mask if style_mask is not None else torch.ones(B, S, dtype=torch.bool, device=dev)
    m_c = content_mask if content_mask is not None else torch.ones(B, T, dtype=torch.bool, device=dev)
    pad = lambda x, n: torch.nn.functional.pad(x, (0, 0, 0, n - x.shape[1]))  # noqa: E731
    rows = torch.cat((pad(style_pos, L), pad(own, L)))
    mask = torch.zeros(2 * B, L, dtype=torch.bool, device=dev)
    mask[:B, :S] = m_s
    mask[B:, :T] = m_c
    return rows, mask
