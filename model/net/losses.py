"""Training objectives (paper eqs. 10-12): L_dcc, L_dsc, L_pos, L_vel, L_foot, each logged separately.

Decisions:
- A batch mixes two kinds of pairs (PairBatch.kind: 0 = dcc, 1 = dsc). Both condition on
  C = U(content_clean, style_pos_clean):
    dcc (eq. 10): content and style clip share the style; the denoised sequence is the
      content clip, target = content;
    dsc (eq. 11): content and style clip share the content, styles differ; the denoised
      sequence is the style clip's motion (cut to the same window W, so it aligns frame by
      frame with the content tokens), target = style_motion.
  L_dcc / L_dsc are L1 on the normalised 88-vector (quats + root track) over each kind's rows.
- L_pos, L_vel, L_foot are on positions from differentiable FK of the de-normalised output
  with unit-normalised quaternions (model.motion.features.local_positions), against the FK of
  the target, for all rows. Units, so that the weights of eq. 12 (all 1) mean something:
  positions in decimetres (a 1 cm error costs 0.1), velocities in m/s.
- L_foot: the speed (m/s) of the foot joints in the world (the root track integrated over
  the window, so a planted foot must stay still while the body travels), on frames where the
  data's contact label (model.motion.contacts) says the joint is planted.
- L_xfer (not in the paper): the same L1 on the transfer pairs of model.motion.sampler
  (content A, style example C, target B = A's content in C's style, time-warped onto A).
- Padding frames (masks) count nowhere.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from umsd_live.model.motion.features import from_vector, integrate_root, local_positions
from umsd_live.model.motion.quat import quat_rotate
from umsd_live.model.motion.skeleton import FOOT_JOINTS, yaw_quat

from .diffusion import NoiseSchedule

from umsd_live.model.motion.resample import MODEL_FPS  # noqa: E402


@dataclass
class Normalizer:
    """Dataset mean/std as tensors (saved in the checkpoint as plain lists)."""

    motion_mean: torch.Tensor  # (88,)
    motion_std: torch.Tensor
    style_mean: torch.Tensor  # (63,)
    style_std: torch.Tensor

    @staticmethod
    def from_dict(d: dict) -> "Normalizer":
        try:
            return Normalizer(*(torch.tensor(d[k], dtype=torch.float32) for k in
                                ("motion_mean", "motion_std", "style_mean", "style_std")))
        except KeyError as e:
            raise ValueError(f"normalisation stats lack {e}") from None

    def to_dict(self) -> dict:
        return {k: [float(v) for v in getattr(self, k)] for k in ("motion_mean", "motion_std", "style_mean", "style_std")}

    def norm_motion(self, x):
        return (x - self.motion_mean.to(x)) / self.motion_std.to(x)

    def denorm_motion(self, x):
        return x * self.motion_std.to(x) + self.motion_mean.to(x)

    def norm_style(self, x):
        return (x - self.style_mean.to(x)) / self.style_std.to(x)

    # the names model.motion.dataset.NormStats uses, so either object can be passed around
    normalize_motion, denormalize_motion, normalize_style = norm_motion, denorm_motion, norm_style


@dataclass
class LossOutput:
    total: torch.Tensor
    terms: dict[str, float]  # dcc, dsc, pos, vel, foot, total (python floats for the log)


def _masked_mean(x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """x (B, T, ...) weighted by w (B, T): mean over weighted entries (0 when none)."""
    w = w.to(x.dtype).view(*w.shape, *([1] * (x.dim() - w.dim())))
    n = (w * torch.ones_like(x)).sum()
    return (x * w).sum() / n.clamp_min(1.0)


def motion_positions(x_raw: torch.Tensor):
    """Raw (de-normalised) vectors (B, T, 88) -> root-relative positions (B, T, J, 3) cm, root track (B, T, 4)."""
    rot, root = from_vector(x_raw)
    return local_positions(rot, root[..., 3]), root


def joint_velocity(p: torch.Tensor) -> torch.Tensor:
    """Positions (B, T, J, 3) cm -> frame-to-frame velocities (B, T-1, J, 3) m/s."""
    return (p[:, 1:] - p[:, :-1]) * (MODEL_FPS / 100.0)


def joint_acceleration(p: torch.Tensor) -> torch.Tensor:
    """Positions (B, T, J, 3) cm -> second differences (B, T-2, J, 3) m/s^2."""
    return (p[:, 2:] - 2 * p[:, 1:-1] + p[:, :-2]) * (MODEL_FPS ** 2 / 100.0)


def match_teacher(norm: "Normalizer", pred: torch.Tensor, x0: torch.Tensor) -> dict[str, torch.Tensor]:
    """A student's x0 against its teacher's, both (B, T, 88) normalised: L1 on the features, on
    FK joint positions (dm), on joint velocities (m/s) and on joint accelerations (m/s^2).
    Distillation sums the first three; rollout fine-tuning adds the fourth (model/net/rollout.py)."""
    pos_p, _ = motion_positions(norm.denorm_motion(pred))
    with torch.no_grad():
        pos_t, _ = motion_positions(norm.denorm_motion(x0))
    return {"feat": (pred - x0).abs().mean(),
            "pos": (pos_p - pos_t).abs().mean() / 10.0,
            "vel": (joint_velocity(pos_p) - joint_velocity(pos_t)).abs().mean(),
            "acc": (joint_acceleration(pos_p) - joint_acceleration(pos_t)).abs().mean()}


def world_feet(pos: torch.Tensor, root: torch.Tensor) -> torch.Tensor:
    """Root-relative positions (B, T, J, 3), root track (B, T, 4) -> foot joints in the window's world (B, T, 4, 3)."""
    yaw, hips = integrate_root(root)  # (B, T), (B, T, 3)
    feet = quat_rotate(yaw_quat(yaw)[..., None, :], pos[..., FOOT_JOINTS, :])
    ground = torch.stack((hips[..., 0], torch.zeros_like(hips[..., 0]), hips[..., 2]), -1)
    return feet + ground[..., None, :]


def umsd_loss(model, batch, norm: Normalizer, schedule: NoiseSchedule, hop: int | None, lookahead: int,
              weights: dict[str, float] | None = None, generator: torch.Generator | None = None,
              residual_scale: float | None = None) -> LossOutput:
    """One training loss (eq. 12) on a PairBatch; hop/lookahead pick the streaming structure.
    residual_scale: the config's residual_scale for a residual network (None: x0 is diffused)."""
    w = {"dcc": 1.0, "dsc": 1.0, "xfer": 1.0, "pos": 1.0, "vel": 1.0, "foot": 1.0, **(weights or {})}
    kind = batch.kind  # (B,) 0 dcc, 1 dsc, 2 xfer
    target = batch.target.float()  # (B, W, 88) raw: content (dcc) or style_motion (dsc, xfer)
    mask = batch.target_mask.bool()  # (B, W)
    B = target.shape[0]
    x0 = norm.norm_motion(target)
    # drawn on the CPU generator (the same numbers on any device), then moved
    t = torch.randint(0, schedule.num_train_timesteps, (B,), generator=generator).to(x0.device)
    noise = torch.randn(x0.shape, generator=generator).to(x0.device)
    content = norm.norm_motion(batch.content.float())
    # residual networks (config residual) diffuse z0 = (x0 - content) / s and still return x0_hat
    z0 = x0 if residual_scale is None else (x0 - content) / residual_scale
    x_t = schedule.q_sample(z0, t, noise)
    style = norm.norm_style(batch.style_pos.float())
    pred = model(x_t, t, content, style, hop=hop, lookahead=lookahead, style_mask=batch.style_mask.bool())

    err = (pred - x0).abs()  # (B, W, 88)
    l_dcc = _masked_mean(err, mask & (kind == 0)[:, None])  # eq. 10
    l_dsc = _masked_mean(err, mask & (kind == 1)[:, None])  # eq. 11
    l_xfer = _masked_mean(err, mask & (kind == 2)[:, None])  # transfer pairs (sampler.py)

    pos_p, root_p = motion_positions(norm.denorm_motion(pred))
    with torch.no_grad():
        pos_t, _ = motion_positions(target)
    l_pos = _masked_mean((pos_p - pos_t).abs() / 10.0, mask)  # decimetres
    vel_scale = MODEL_FPS / 100.0  # cm/frame -> m/s
    m2 = mask[:, 1:] & mask[:, :-1]
    l_vel = _masked_mean((joint_velocity(pos_p) - joint_velocity(pos_t)).abs(), m2)
    feet = world_feet(pos_p, root_p)  # (B, W, 4, 3)
    speed = ((feet[:, 1:] - feet[:, :-1]).pow(2).sum(-1) + 1e-8).sqrt() * vel_scale  # (B, W-1, 4), safe at 0
    contact = batch.contacts[:, :-1].bool() & m2[..., None]
    l_foot = (speed * contact).sum() / contact.sum().clamp_min(1)

    total = w["dcc"] * l_dcc + w["dsc"] * l_dsc + w["xfer"] * l_xfer + w["pos"] * l_pos + w["vel"] * l_vel + w["foot"] * l_foot
    terms = {"total": total.item(), "dcc": l_dcc.item(), "dsc": l_dsc.item(), "xfer": l_xfer.item(), "pos": l_pos.item(),
             "vel": l_vel.item(), "foot": l_foot.item()}
    return LossOutput(total, terms)
