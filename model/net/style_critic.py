"""A frozen style recogniser whose cross-entropy joins the student's distillation loss (`--style-weight`).

Why (issue "style a person recognises", docs/eval/paired_student.md). The paired student fits
real styled takes with L1 losses; where a content has several plausible styled answers, L1
pulls it to their median, which keeps the posture and loses what tells one style from another
(stage 5: SRA 29.7 %, and about 0 % for dataset-1's own styles on the eval pairs). The paper's
L_dsc asks the output to carry the example's style; this term asks it through a recogniser of
the style, as perceptual losses do in image style transfer: the output should be recognisable
as the target style, on top of matching the aligned take.

It is not the evaluation's classifier (model/eval/classifiers.py), so the eval SRA stays a
measure the student was not trained against: another input (the model's normalised 88-vector,
rotations and root track, and its frame differences, not FK positions), another network
(dilated convolutions, mean and max pooling), its own seed. Trained on random windows of the
training split, style-balanced (dataset-2 has eight takes per pair, dataset-1 one), in about a
minute on one thread; then frozen (requires_grad off), so the student cannot move it.

Glossary: B batch, W frames, S styles.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

D_IN = 88
UPPER = 13 * 4  # the first 13 joints' quaternions (Hips .. Hand_R, skeleton.JOINTS): no legs, no root track


@dataclass
class CriticConfig:
    n_styles: int
    width: int = 96
    steps: int = 1500
    batch: int = 64
    lr: float = 2e-3
    weight_decay: float = 1e-2
    dropout: float = 0.3
    noise: float = 0.05  # Gaussian noise on the normalised input: a margin, so small nudges do not flip it
    seed: int = 11
    body: str = "full"  # "upper": the joints above the legs only, what grounding leaves as the model made it

    def __post_init__(self):
        if self.body not in ("full", "upper"):
            raise ValueError(f"critic body must be 'full' or 'upper', got {self.body!r}")

    @property
    def d_in(self) -> int:
        return D_IN if self.body == "full" else UPPER


class StyleCritic(nn.Module):
    """(B, W, 88) normalised motion -> (B, S) style logits (from the upper body's channels only
    with body="upper")."""

    def __init__(self, cfg: CriticConfig):
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        self.convs = nn.ModuleList([nn.Conv1d(2 * cfg.d_in, w, 3, padding=1),
                                    nn.Conv1d(w, w, 3, padding=2, dilation=2),
                                    nn.Conv1d(w, w, 3, padding=4, dilation=4)])
        self.drop = nn.Dropout(cfg.dropout)
        self.head = nn.Linear(2 * w, cfg.n_styles)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x[..., :self.cfg.d_in]  # (B, W, C) C = 88, or 52 for the upper body
        d = torch.cat((x[:, 1:] - x[:, :-1], x[:, -1:] - x[:, -2:-1]), 1)  # (B, W, C) frame differences
        h = torch.cat((x, d * 10.0), -1).transpose(1, 2)  # (B, 2C, W); differences scaled to the poses' size
        for conv in self.convs:
            h = F.gelu(conv(h)) + (h if h.shape[1] == conv.out_channels else 0.0)
        pooled = torch.cat((h.mean(-1), h.amax(-1)), -1)  # (B, 2w)
        return self.head(self.drop(pooled))


def style_weights(ds, split: str = "train") -> torch.Tensor:
    """(S,) inverse window share of each style in the split's clips (0 for a style it lacks)."""
    frames = np.zeros(len(ds.styles))
    for i in ds.indices(split):
        frames[ds.styles.index(ds.clips[i].style)] += ds.clips[i].num_frames
    w = np.where(frames > 0, 1.0 / np.maximum(frames, 1), 0.0)
    return torch.tensor(w / w[w > 0].mean(), dtype=torch.float32)


def train_critic(ds, norm, window: int, cfg: CriticConfig | None = None, progress: bool = True
                 ) -> tuple[StyleCritic, dict]:
    """Train on random windows of ds's training split -> (frozen critic in eval mode, report).
    The report holds the accuracy on validation windows, per style as well (a sanity check, not a
    target: dataset-2's validation takes are unseen takes of seen pairs)."""
    from tqdm import tqdm

    from umsd_live.model.motion.sampler import WindowSampler

    cfg = cfg or CriticConfig(n_styles=len(ds.styles))
    torch.manual_seed(cfg.seed)
    net = StyleCritic(cfg)
    sampler = WindowSampler(ds, "train", window, seed=cfg.seed)
    cw = style_weights(ds)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    for step in tqdm(range(cfg.steps), desc="style critic", unit="step", disable=not progress):
        for gp in opt.param_groups:
            gp["lr"] = cfg.lr * 0.5 * (1 + np.cos(np.pi * step / cfg.steps))
        b = sampler.sample(cfg.batch)
        keep = b.mask.all(1)  # windows with no padded frame
        x = norm.norm_motion(b.motion[keep])
        x = x + cfg.noise * torch.randn_like(x)
        loss = F.cross_entropy(net.train()(x), b.style_label[keep], weight=cw)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    net.eval().requires_grad_(False)
    return net, {"val": critic_accuracy(net, ds, norm, window), "config": asdict(cfg)}


@torch.no_grad()
def critic_accuracy(net: StyleCritic, ds, norm, window: int, n: int = 1024, seed: int = 5) -> dict:
    from umsd_live.model.motion.sampler import WindowSampler

    if not ds.indices("val"):
        return {"overall": None, "per_style": {}}
    b = WindowSampler(ds, "val", window, seed=seed).sample(n)
    keep = b.mask.all(1)
    pred = net(norm.norm_motion(b.motion[keep])).argmax(-1)
    lab = b.style_label[keep]
    per = {ds.styles[s]: round(float((pred[lab == s] == s).float().mean()), 3)
           for s in lab.unique().tolist()}
    return {"overall": round(float((pred == lab).float().mean()), 3), "per_style": per}


def critic_loss(critic: StyleCritic, pred: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of the critic on the student's normalised x0 (B, W, 88) against the output's
    style (B,) long; rows with label -1 (teacher samples, no label) are left out."""
    keep = label >= 0
    if not bool(keep.any()):
        return pred.sum() * 0.0
    return F.cross_entropy(critic(pred[keep]), label[keep])


def save_critic(path, net: StyleCritic, report: dict) -> None:
    torch.save({"config": asdict(net.cfg), "model": net.state_dict(), "report": report}, path)


def load_critic(path) -> StyleCritic:
    obj = torch.load(path, weights_only=True)
    net = StyleCritic(CriticConfig(**obj["config"]))
    net.load_state_dict(obj["model"])
    return net.eval().requires_grad_(False)


__all__ = ["CriticConfig", "StyleCritic", "critic_accuracy", "critic_loss", "load_critic", "save_critic",
           "style_weights", "train_critic"]
