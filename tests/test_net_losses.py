"""Losses of eq. 10-12 on real clips: zero for a perfect prediction, each term reacts to its own error."""
import os
from pathlib import Path

import pytest
import torch

from umsd_live.model.motion.dataset import convert_clip, data_root
from umsd_live.model.motion.sampler import PairBatch
from umsd_live.model.net.diffusion import NoiseSchedule
from umsd_live.model.net.losses import Normalizer, umsd_loss

torch.set_num_threads(1)
W = 40


@pytest.fixture(scope="module")
def clips():
    root = data_root() / "bandai" / "dataset-2"
    return [convert_clip(root / f"dataset-2_walk_{s}_001.bvh") for s in ("normal", "elderly")]


def _batch(clips, kind=(0, 1)):
    a, b = clips
    t = lambda x: torch.from_numpy(x[:W].copy())  # noqa: E731
    kinds = torch.tensor(kind)
    content = torch.stack([t(a.motion)] * 2)
    sm = torch.stack([t(b.motion)] * 2)
    contacts = torch.stack([t(a.contacts) if k == 0 else t(b.contacts) for k in kind])
    ones = torch.ones(2, W, dtype=torch.bool)
    target = torch.where(kinds[:, None, None].bool(), sm, content)
    z = torch.zeros(2, dtype=torch.long)
    return PairBatch(content, ones, sm, torch.stack([t(b.style_pos)] * 2), ones.clone(), contacts, target, ones.clone(),
                     z, z, kinds, z, z, z, z)


def _norm(clips):
    m = torch.cat([torch.from_numpy(c.motion) for c in clips])
    s = torch.cat([torch.from_numpy(c.style_pos) for c in clips])
    return Normalizer(m.mean(0), m.std(0).clamp_min(1e-2), s.mean(0), s.std(0).clamp_min(1e-2))


class Oracle(torch.nn.Module):
    """Returns the true x0 plus an optional perturbation (in raw units) applied by `fn`."""

    def __init__(self, x0, norm, fn=None):
        super().__init__()
        self.x0, self.norm, self.fn = x0, norm, fn

    def forward(self, x_t, t, content, style, hop=None, lookahead=0, style_mask=None):
        raw = self.norm.denorm_motion(self.x0)
        if self.fn is not None:
            raw = self.fn(raw.clone())
        return self.norm.norm_motion(raw)


def _loss(clips, fn=None, kind=(0, 1)):
    b = _batch(clips, kind)
    norm = _norm(clips)
    x0 = norm.norm_motion(b.target)
    return umsd_loss(Oracle(x0, norm, fn), b, norm, NoiseSchedule(), 8, 4, generator=torch.Generator().manual_seed(0)).terms


def test_perfect_prediction(clips):
    t = _loss(clips)
    assert t["dcc"] < 1e-5 and t["dsc"] < 1e-5 and t["pos"] < 1e-4 and t["vel"] < 1e-4
    assert t["foot"] < 0.15  # real planted feet barely move (m/s); the labels come from the data


def test_each_term_reacts(clips):
    base = _loss(clips)

    def tilt_knee(r):  # rotate LowerLeg_L (joint 14) quaternion: positions change
        r[..., 14 * 4 + 1] += 0.3
        return r

    def slide(r):  # add forward root speed: the world feet skate during contact
        r[..., 84 + 1] += 2.0  # vz + 2 cm/frame = 0.6 m/s
        return r

    k = _loss(clips, tilt_knee)
    assert k["pos"] > 0.01 and k["pos"] > 100 * base["pos"] and k["dcc"] > 0.01 and k["dsc"] > 0.01
    s = _loss(clips, slide)
    assert s["foot"] > base["foot"] + 0.4 and s["pos"] < 1e-4  # root-relative positions unchanged


def test_kinds_separate_dcc_and_dsc(clips):
    only_dcc = _loss(clips, lambda r: r + 0.5, kind=(0, 0))
    assert only_dcc["dsc"] == 0.0 and only_dcc["dcc"] > 0  # exact: a mean over no rows is defined as 0
    only_dsc = _loss(clips, lambda r: r + 0.5, kind=(1, 1))
    assert only_dsc["dcc"] == 0.0 and only_dsc["dsc"] > 0


def test_padding_frames_do_not_count(clips):
    b = _batch(clips)
    b.content_mask[:, 30:] = False
    b.style_mask[:, 30:] = False
    b.target_mask[:, 30:] = False  # the loss masks by the target's frames
    norm = _norm(clips)
    x0 = norm.norm_motion(b.target)

    def junk_tail(r):
        r[:, 30:] += 5.0
        return r

    t = umsd_loss(Oracle(x0, norm, junk_tail), b, norm, NoiseSchedule(), None, 0,
                  generator=torch.Generator().manual_seed(0)).terms
    assert t["dcc"] < 1e-5 and t["dsc"] < 1e-5 and t["pos"] < 1e-4 and t["vel"] < 1e-4
