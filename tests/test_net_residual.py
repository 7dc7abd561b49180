"""The residual UMSD teacher (config residual): x0_hat = content + s * z0_hat, the sampler and the
losses around it, and the DTW-aligned transfer pairs it trains on (model/motion/pairs.py)."""
import dataclasses

import numpy as np
import pytest

from floats import assert_same_bits
import torch

from umsd_live.model.motion.dataset import load_dataset
from umsd_live.model.motion.features import D_ROT
from umsd_live.model.motion.pairs import AlignedPairs, candidate_pairs, path_maps, warp_window
from umsd_live.model.motion.sampler import PairSampler
from umsd_live.model.net.checkpoint import default_checkpoint_path, load_checkpoint
from umsd_live.model.net.config import UMSDConfig
from umsd_live.model.net.denoiser import UMSDNet
from umsd_live.model.net.diffusion import NoiseSchedule
from umsd_live.model.net.losses import Normalizer, umsd_loss
from umsd_live.model.net.sample import sample_clip
from umsd_live.model.net.train import zero_head

from conftest import link_walk_clips, pose_gaps

torch.set_num_threads(1)
B, T, S = 2, 23, 9


def _net(residual=True, scale=1.0, seed=0, zero=False):
    torch.manual_seed(seed)
    c = UMSDConfig(d_model=16, d_state=4, n_heads=2, d_time=8, chunk=4, residual=residual, residual_scale=scale)
    m = UMSDNet(c).double().eval()
    if zero:
        zero_head(m)
    return m


def _inputs(seed=1):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(B, T, 88, generator=g, dtype=torch.float64), torch.tensor([10, 700]),
            torch.randn(B, T, 88, generator=g, dtype=torch.float64),
            torch.randn(B, S, 63, generator=g, dtype=torch.float64))


def test_config_switch_defaults_off_and_committed_checkpoints_load_as_before():
    assert UMSDConfig().residual is False and UMSDConfig().xfer_align == "linear"
    with pytest.raises(ValueError, match="xfer_align"):
        UMSDConfig(xfer_align="cubic")
    with pytest.raises(ValueError, match="residual_scale"):
        UMSDConfig(residual_scale=0.0)
    m, c, _ = load_checkpoint(default_checkpoint_path())
    assert c.residual is False
    x, t, content, _ = _inputs()
    assert_same_bits(m.to_diffused(x.float(), content.float()), x.float(), "x0 network: identity map")


@pytest.mark.parametrize("hop,la", [(None, 0), (5, 0), (5, 3), (8, 4)])
def test_zero_head_returns_the_content_exactly(hop, la):
    m = _net(zero=True)
    x, t, content, style = _inputs()
    # exact by construction on any CPU: a zero head gives content + s * 0, and x + 0.0 == x in IEEE
    assert_same_bits(m(x, t, content, style, hop=hop, lookahead=la), content, "zero head")


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_residual_output_is_content_plus_scaled_head(scale):
    m, ref = _net(scale=scale), _net(residual=False)
    x, t, content, style = _inputs()
    ref.load_state_dict(m.state_dict())
    # the same weights as an x0 network, fed the same z_t: identical features, so the head differs
    # only by the residual's content + s * (.) -- except in lookahead frames, whose stand-in is 0
    out = m(x, t, content, style, hop=None)
    assert torch.allclose(out, content + scale * ref(x, t, content, style, hop=None), atol=1e-12)
    z0 = m.to_diffused(out, content)
    assert torch.allclose(m.from_diffused(z0, content), out, atol=1e-12)


@pytest.mark.parametrize("H,L", [(5, 0), (5, 3), (4, 8)])
def test_residual_stream_equals_whole_clip(H, L):
    m = _net()
    x, t, content, style = _inputs()
    whole = m(x, t, content, style, hop=H, lookahead=L)
    cache, state, outs = m.encode_style(style), m.zero_state(B, x.dtype), []
    for a in range(0, T, H):
        y, state = m.step_window(x[:, a:a + min(H, T - a)], t, content[:, a:min(T, a + H + L)], cache, state)
        outs.append(y)
    assert torch.allclose(torch.cat(outs, 1), whole, atol=1e-10)


def test_sampler_of_a_zero_head_residual_net_returns_the_input():
    m = _net(zero=True).float()
    stats = Normalizer(torch.zeros(88), torch.ones(88) * 2, torch.zeros(63), torch.ones(63))
    g = torch.Generator().manual_seed(0)
    q = torch.randn(1, 40, 21, 4, generator=g)
    content = torch.cat(((q / q.norm(dim=-1, keepdim=True)).reshape(1, 40, D_ROT), torch.randn(1, 40, 4, generator=g)), -1)
    out = sample_clip(m, stats, content, torch.randn(1, 12, 63, generator=g), steps=5, generator=g, guidance=0.5)
    assert torch.allclose(out, content, atol=1e-5)


@pytest.fixture(scope="module")
def walk_ds(tmp_path_factory):
    root = link_walk_clips(tmp_path_factory.mktemp("walks"))
    return load_dataset(root, cache_dir=tmp_path_factory.mktemp("cache"), progress=False)


def test_loss_of_identity_residual_net_is_zero_on_dcc_pairs(walk_ds):
    ds = walk_ds
    norm = Normalizer.from_dict(ds.stats.to_dict())
    c = UMSDConfig(d_model=16, d_state=4, n_heads=2, d_time=8, residual=True)
    m = UMSDNet(c)
    zero_head(m)
    b = PairSampler(ds, "train", 30, seed=0).sample(4, kind="dcc")
    r = umsd_loss(m, b, norm, NoiseSchedule(), 8, 4, generator=torch.Generator().manual_seed(0), residual_scale=1.0)
    assert r.terms["dcc"] < 1e-6 and r.terms["pos"] < 1e-5 and r.terms["vel"] < 1e-5


def test_path_maps_and_warp_window_identity(walk_ds):
    ds = walk_ds
    i = ds.indices("train")[0]
    Tn = int(ds.offsets[i + 1] - ds.offsets[i])
    diag = np.stack([np.arange(Tn), np.arange(Tn)], 1)
    ab, ba = path_maps(diag, Tn, Tn)
    assert np.allclose(ab, np.arange(Tn)) and np.allclose(ba, np.arange(Tn))
    motion, contacts, mask = warp_window(ds, ab, i, 5, 30, Tn)  # a clip on its own timeline: itself
    mo, _, con, m2 = ds.window(i, 5, 30)
    assert np.allclose(motion, mo, atol=1e-6) and (contacts == con).all() and (mask == m2).all()
    # a path twice as slow on the partner: j(i) ~ 2 i in the middle, ends anchored
    two = np.array([(k // 2, k) for k in range(2 * Tn)])
    ab2, ba2 = path_maps(two, Tn, 2 * Tn)
    mid = slice(5, Tn - 5)
    assert np.allclose(ab2[mid], 2 * np.arange(Tn)[mid] + 0.5, atol=1e-4)
    assert np.allclose(ba2[10:-10], np.arange(2 * Tn)[10:-10] // 2, atol=0.51)


def test_dtw_pairs_align_styled_takes_closer_than_the_linear_warp(walk_ds, tmp_path):
    ds = walk_ds
    pairs = candidate_pairs(ds, "train")
    # takes 1, 2 of normal x takes 1, 2 of elderly, one content, one dataset
    assert len(pairs) == 4 and all(ds.clips[a].style == "normal" != ds.clips[b].style for a, b in pairs)
    ap = AlignedPairs.build(ds, "train", cache_dir=tmp_path, progress=False)
    again = AlignedPairs.build(ds, "train", cache_dir=tmp_path, progress=False)  # from the cache file
    assert list(tmp_path.glob("align_*.npz")) and set(again.maps) == set(ap.maps) == {
        p for a, b in pairs for p in ((a, b), (b, a))}
    for (a, b), m in ap.maps.items():
        Ta, Tb = (int(ds.offsets[k + 1] - ds.offsets[k]) for k in (a, b))
        # monotone, inside the partner, and covering most of it (the takes' rest poses at both ends
        # match many partner frames, so the ends sit inside by up to a rest pose's length)
        assert m.shape == (Ta,) and np.all(np.diff(m) >= -1e-4) and 0 <= m.min() and m.max() <= Tb - 1
        assert m[-1] - m[0] > 0.5 * Tb
        assert np.allclose(again.maps[(a, b)], m)

    def err(linear: bool) -> float:  # mean joint distance (cm) of the warped take to its anchor's pose
        d = []
        for (a, b), m in ap.maps.items():
            Ta, Tb = (int(ds.offsets[k + 1] - ds.offsets[k]) for k in (a, b))
            if linear:  # the linear warp of the xfer pairs before (sampler.py)
                m = (np.arange(Ta) * (Tb - 1) / max(Ta - 1, 1)).astype(np.float32)
            d += pose_gaps(ds, a, b, m)
        return float(np.mean(d))
    assert err(False) < 0.9 * err(True)


def test_dtw_sampler_targets_are_on_the_anchor_timeline(walk_ds):
    ds = walk_ds
    s = PairSampler(ds, "train", 30, seed=1, align="dtw")
    assert set(s.xfer_anchors) == {i for p in candidate_pairs(ds, "train") for i in p}
    b = s.sample(8, kind="xfer")
    assert b.target.shape == (8, 30, 88) and bool(b.target_mask.any())
    q = b.target[..., :D_ROT].reshape(8, 30, 21, 4)
    assert torch.allclose(q.norm(dim=-1), torch.ones(8, 30, 21), atol=1e-5)
    assert (b.style_label != torch.tensor([ds.styles.index(ds.clips[int(i)].style) for i in b.content_clip])).all()
    with pytest.raises(ValueError, match="align"):
        PairSampler(ds, "train", 30, align="spline")
    assert dataclasses.is_dataclass(b)
