"""Whole-clip sampling loop: shapes, unit quaternions, determinism, and streaming == offline structure choice."""
import pytest
import torch

from umsd_live.model.net.config import UMSDConfig
from umsd_live.model.net.denoiser import UMSDNet
from umsd_live.model.net.losses import Normalizer
from umsd_live.model.net.sample import sample_clip

from floats import assert_close_ulps, assert_same_bits

torch.set_num_threads(1)


def _setup():
    torch.manual_seed(0)
    m = UMSDNet(UMSDConfig(d_model=16, d_state=4, n_heads=2, d_time=8)).eval()
    st = Normalizer(torch.zeros(88), torch.ones(88), torch.zeros(63), torch.ones(63))
    g = torch.Generator().manual_seed(1)
    return m, st, torch.randn(2, 20, 88, generator=g), torch.randn(2, 9, 63, generator=g)


@pytest.mark.parametrize("sampler,hop,la", [("ddim", None, 0), ("ddpm", 8, 4)])
def test_sample_clip(sampler, hop, la):
    m, st, c, s = _setup()
    a = sample_clip(m, st, c, s, steps=3, sampler=sampler, hop=hop, lookahead=la, generator=torch.Generator().manual_seed(5))
    b = sample_clip(m, st, c, s, steps=3, sampler=sampler, hop=hop, lookahead=la, generator=torch.Generator().manual_seed(5))
    # one seed, the same ops: identical on one CPU; 64 float32 ulps of the output's size leave
    # room for MKL's alignment-dependent gemm (another noise would change it by O(1))
    assert a.shape == (2, 20, 88)
    assert_close_ulps(a, b, 64)
    q = a[..., :84].reshape(2, 20, 21, 4)
    assert torch.allclose(q.norm(dim=-1), torch.ones(2, 20, 21), atol=1e-5)
    other = sample_clip(m, st, c, s, steps=3, sampler=sampler, hop=hop, lookahead=la, generator=torch.Generator().manual_seed(6))
    assert (a - other).abs().max() > 1e-3  # another seed, another sample


def test_sample_bad_inputs():
    m, st, c, s = _setup()
    with pytest.raises(ValueError, match="style clip has no frames"):
        sample_clip(m, st, c, s[:, :0], steps=2)
    with pytest.raises(ValueError, match="num_inference_steps"):
        sample_clip(m, st, c, s, steps=0)


def test_style_guidance():
    """w = 0 is plain sampling; w > 0 extrapolates away from the content-as-its-own-style result."""
    from umsd_live.model.net.sample import guided_styles

    m, st, c, s = _setup()
    c = c.clone()
    c[..., :84] = c[..., :84].reshape(2, 20, 21, 4).div(c[..., :84].reshape(2, 20, 21, 4).norm(dim=-1, keepdim=True)).reshape(2, 20, 84)
    g = lambda: torch.Generator().manual_seed(5)  # noqa: E731
    plain = sample_clip(m, st, c, s, steps=3, generator=g())
    assert_close_ulps(sample_clip(m, st, c, s, steps=3, generator=g(), guidance=0.0), plain, 64)  # as above
    guided = sample_clip(m, st, c, s, steps=3, generator=g(), guidance=1.5)
    assert guided.shape == plain.shape and (guided - plain).abs().max() > 1e-3
    rows, mask = guided_styles(c, s, None)
    assert rows.shape == (4, 20, 63) and mask.shape == (4, 20)
    assert mask[:2, :9].all() and not mask[:2, 9:].any() and mask[2:].all()
    assert_same_bits(rows[:2, :9], s)  # copied bits: the style rows are s itself
    # with the content itself as the style example both conditionings agree: guidance changes nothing
    own = rows[2:]
    same = sample_clip(m, st, c, own, steps=3, generator=g())
    assert (sample_clip(m, st, c, own, steps=3, generator=g(), guidance=2.0) - same).abs().max() < 1e-4
