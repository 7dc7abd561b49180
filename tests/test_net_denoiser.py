"""The UMSD network: streaming window-by-window == whole-clip block-causal reference; what each frame may see."""
import pytest
import torch

from umsd_live.model.net.config import UMSDConfig
from umsd_live.model.net.denoiser import UMSDNet

from floats import assert_close_ulps

torch.set_num_threads(1)
B, T, S = 2, 23, 9


def _net(dtype=torch.float64, norm="layer", seed=0):
    torch.manual_seed(seed)
    c = UMSDConfig(d_model=16, d_state=4, n_heads=2, d_time=8, norm=norm, chunk=4)
    return UMSDNet(c).to(dtype).eval()


def _inputs(dtype=torch.float64, seed=1):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(B, T, 88, generator=g, dtype=dtype)
    content = torch.randn(B, T, 88, generator=g, dtype=dtype)
    style = torch.randn(B, S, 63, generator=g, dtype=dtype)
    return x, torch.tensor([10, 700]), content, style


def _stream(m, x, t, content, style, H, L):
    cache = m.encode_style(style)
    state = m.zero_state(B, x.dtype)
    outs = []
    for a in range(0, T, H):
        h = min(H, T - a)  # the last window is partial (23 = 5+5+5+5+3 for H = 5)
        y, state = m.step_window(x[:, a:a + h], t, content[:, a:min(T, a + H + L)], cache, state)
        outs.append(y)
    return torch.cat(outs, 1)


@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-6), (torch.float32, 1e-4)])
@pytest.mark.parametrize("H,L", [(5, 0), (5, 3), (8, 4), (4, 8), (23, 0), (30, 2)])
def test_golden_stream_equals_whole_clip(dtype, tol, H, L):
    m = _net(dtype)
    x, t, c, s = _inputs(dtype)
    with torch.no_grad():
        ref = m(x, t, c, s, hop=H, lookahead=L)
        got = _stream(m, x, t, c, s, H, L)
    assert got.shape == ref.shape == (B, T, 88)
    assert (got - ref).abs().max().item() < tol


def test_golden_instance_norm_variant():
    m = _net(norm="instance")
    x, t, c, s = _inputs()
    with torch.no_grad():
        assert (_stream(m, x, t, c, s, 6, 2) - m(x, t, c, s, hop=6, lookahead=2)).abs().max() < 1e-6


def test_state_not_mutated_and_shapes():
    m = _net()
    x, t, c, s = _inputs()
    st = m.zero_state(B, torch.float64)
    with torch.no_grad():
        y, new = m.step_window(x[:, :5], t, c[:, :8], m.encode_style(s), st)
    assert y.shape == (B, 5, 88)
    assert all(float(a.h.abs().max()) == 0.0 for a in st.ssm)  # the input state stays zero (copied bits)
    assert len(new.ssm) == 3 and new.ssm[0].h.shape == (B, 16, 4) and new.ssm[0].conv.shape == (B, 16, 3)
    assert float(new.ssm[0].h.abs().max()) > 0


def test_block_causal_visibility():
    """Window w's output may depend on content up to its lookahead, never beyond; on x_t only in its hop."""
    m = _net()
    x, t, c, s = _inputs()
    H, L = 5, 3
    with torch.no_grad():
        ref = m(x, t, c, s, hop=H, lookahead=L)
        c2 = c.clone()
        c2[:, 13:] += 1.0  # beyond window 1's lookahead (frames 5..9 + 10..12)
        y = m(x, t, c2, s, hop=H, lookahead=L)
        assert (y[:, :10] - ref[:, :10]).abs().max() < 1e-12
        assert (y[:, 10:] - ref[:, 10:]).abs().max() > 1e-3
        c3 = c.clone()
        c3[:, 12] += 1.0  # inside window 1's lookahead: it must matter
        assert (m(x, t, c3, s, hop=H, lookahead=L)[:, 5:10] - ref[:, 5:10]).abs().max() > 1e-4
        x2 = x.clone()
        x2[:, 10:] += 1.0  # noisy frames of later hops: lookahead uses sqrt(ab) * content instead
        assert (m(x2, t, c, s, hop=H, lookahead=L)[:, :10] - ref[:, :10]).abs().max() < 1e-12


def test_offline_is_bidirectional_and_equals_one_window():
    m = _net()
    x, t, c, s = _inputs()
    with torch.no_grad():
        off = m(x, t, c, s)
        # one window of T frames is the offline pass: the same ops (float64), identical on one
        # CPU; 64 ulps of the output's size leave room for alignment-dependent gemm kernels
        assert_close_ulps(off, m(x, t, c, s, hop=T, lookahead=0), 64)
        c2 = c.clone()
        c2[:, -1] += 1.0
        assert (m(x, t, c2, s)[:, 0] - off[:, 0]).abs().max() > 1e-4  # the last frame reaches the first


def test_style_cache_and_style_padding():
    m = _net()
    x, t, c, s = _inputs()
    with torch.no_grad():
        ref = m(x, t, c, s, hop=8, lookahead=4)
        assert_close_ulps(m(x, t, c, m.encode_style(s), hop=8, lookahead=4), ref, 64)  # as above
        pad = torch.cat((s, torch.randn(B, 4, 63, dtype=s.dtype) * 9), 1)
        mask = torch.ones(B, S + 4, dtype=torch.bool)
        mask[:, S:] = False
        assert (m(x, t, c, pad, hop=8, lookahead=4, style_mask=mask) - ref).abs().max() < 1e-10
        assert (m(x, t, c, torch.flip(s, [1]), hop=8, lookahead=4) - ref).abs().max() > 1e-6  # style matters


def test_bad_inputs_raise_clear_errors():
    m = _net()
    x, t, c, s = _inputs()
    with pytest.raises(ValueError, match="content"):
        m(x, t, c[:, :5], s)
    with pytest.raises(ValueError, match="style must be"):
        m(x, t, c, s[..., :60])
    with pytest.raises(ValueError, match="hop"):
        m(x, t, c, s, hop=0)
    with pytest.raises(ValueError, match="cover"):
        m.step_window(x[:, :5], t, c[:, :3], m.encode_style(s), m.zero_state(B, torch.float64))
