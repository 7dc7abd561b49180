"""FastDenoiser (model/net/fast_step.py) == its reference twin UMSDNet.step_window, window by window."""
import pytest
import torch
import torch.nn.functional as F

from umsd_live.model.net.attention import StyleCache
from umsd_live.model.net.config import UMSDConfig
from umsd_live.model.net.denoiser import UMSDNet
from umsd_live.model.net.fast_step import FastDenoiser, FastStyle

from floats import assert_same_bits, same_bits

torch.set_num_threads(1)
TOL = {torch.float64: 1e-8, torch.float32: 1e-4}
TINY = dict(d_model=16, d_state=4, n_heads=2, d_time=8, chunk=4)
DEFAULT = dict()  # configs/default.toml's network: d_model 96, d_state 16, 3 MSM, 4 heads


def _net(size: dict, dtype, seed=0) -> UMSDNet:
    torch.manual_seed(seed)
    m = UMSDNet(UMSDConfig(**size)).to(dtype).eval()
    with torch.no_grad():  # non-trivial LayerNorm affines, so folding them into the projections is tested
        for mod in m.modules():
            if isinstance(mod, torch.nn.LayerNorm):
                mod.weight.normal_(1.0, 0.3)
                mod.bias.normal_(0.0, 0.3)
    return m


def _padded(caches: list[StyleCache]) -> StyleCache:
    """Rows of differing S padded with zeros (what the runtime's batching does)."""
    S = max(c.z.shape[1] for c in caches)
    return StyleCache(torch.cat([F.pad(c.z, (0, 0, 0, S - c.z.shape[1])) for c in caches]),
                      torch.cat([F.pad(c.mask, (0, S - c.mask.shape[1])) for c in caches]))


def _styles(m, lengths, dtype, g):
    return [m.encode_style(torch.randn(1, s, 63, generator=g, dtype=dtype)) for s in lengths]


def _max_state_diff(a, b) -> float:
    return max(max((x.h - y.h).abs().max().item(), (x.conv - y.conv).abs().max().item()) for x, y in zip(a.ssm, b.ssm))


def _stream(m, fd, B, H, L, lengths, dtype, jit, T=9, t_rows=None, seed=1):
    """Feed a T-frame clip window by window through both paths (the last windows have l < L and
    h < H, as at the end of a stream); return the worst output and state differences."""
    g = torch.Generator().manual_seed(seed)
    caches = _styles(m, lengths, dtype, g)
    ref_cache = _padded(caches)
    fs = FastStyle.cat([fd.prepare_style(c) for c in caches])
    x = torch.randn(B, T, 88, generator=g, dtype=dtype)
    content = torch.randn(B, T, 88, generator=g, dtype=dtype)
    st_r = st_f = m.zero_state(B, dtype)
    fd.jit = jit
    worst_y = worst_s = 0.0
    n = 0
    for a in range(0, T, H):
        h = min(H, T - a)
        cw = content[:, a:min(T, a + h + L)]
        t = torch.tensor(t_rows) if t_rows else torch.full((B,), [999, 666, 333][n % 3])
        with torch.no_grad():
            y_r, st_r = m.step_window(x[:, a:a + h], t, cw, ref_cache, st_r)
        y_f, st_f = fd.step_window(x[:, a:a + h], t, cw, fs, st_f)
        assert y_f.shape == y_r.shape == (B, h, 88) and y_f.dtype == dtype
        worst_y = max(worst_y, (y_f - y_r).abs().max().item())
        worst_s = max(worst_s, _max_state_diff(st_f, st_r))
        n += 1
    assert n >= 3  # the state was carried over several windows
    return worst_y, worst_s


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("B,H,L,lengths", [
    (1, 1, 0, [9]),  # causal mode
    (1, 1, 1, [9]),  # the runtime's default window
    (2, 2, 1, [5, 9]),  # two rows, padded style caches with different masks
    (3, 3, 2, [4, 11, 7]),
    (2, 4, 5, [6, 3]),  # lookahead longer than the hop; the tail windows have l < L
])
@pytest.mark.parametrize("jit", [False, True])
def test_tiny_matches_step_window(dtype, B, H, L, lengths, jit):
    m = _net(TINY, dtype)
    fd = FastDenoiser(m)
    dy, ds = _stream(m, fd, B, H, L, lengths, dtype, jit)
    assert dy < TOL[dtype] and ds < TOL[dtype], (dy, ds)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("B,H,L,lengths", [(1, 1, 0, [90]), (1, 1, 1, [90]), (2, 2, 1, [90, 40])])
def test_default_size_matches_step_window(dtype, B, H, L, lengths):
    m = _net(DEFAULT, dtype)
    fd = FastDenoiser(m)
    dy, ds = _stream(m, fd, B, H, L, lengths, dtype, jit=dtype == torch.float32, T=5)
    assert dy < TOL[dtype] and ds < TOL[dtype], (dy, ds)


@pytest.mark.parametrize("jit", [False, True])
def test_rows_with_different_timesteps(jit):
    m = _net(TINY, torch.float64)
    dy, ds = _stream(m, FastDenoiser(m), 3, 2, 1, [5, 8, 6], torch.float64, jit=jit, t_rows=[999, 10, 500])
    assert dy < 1e-8 and ds < 1e-8


def test_prepare_padded_cache_equals_cat_of_rows():
    m = _net(TINY, torch.float64)
    fd = FastDenoiser(m)
    g = torch.Generator().manual_seed(3)
    caches = _styles(m, [4, 9], torch.float64, g)
    a = fd.prepare_style(_padded(caches))
    b = FastStyle.cat([fd.prepare_style(c) for c in caches])
    assert_same_bits(a.mask, b.mask)  # booleans
    assert a.k1.shape == b.k1.shape == (2, 2, 9, 8)
    assert a.zb.shape == b.zb.shape == (2, 16, 9) and a.yb.shape == b.yb.shape == (2, 48, 9)
    st = m.zero_state(2, torch.float64)
    x, cw, t = torch.randn(2, 1, 88, generator=g, dtype=torch.float64), \
        torch.randn(2, 2, 88, generator=g, dtype=torch.float64), torch.tensor([500, 500])
    ya, sa = fd.step_window(x, t, cw, a, st)
    yb, sb = fd.step_window(x, t, cw, b, st)
    assert (ya - yb).abs().max() < 1e-12 and _max_state_diff(sa, sb) < 1e-12


def test_padding_changes_nothing_for_real_rows():
    """A row's output must not depend on how much padding its style row got in a batch."""
    m = _net(TINY, torch.float64)
    fd = FastDenoiser(m)
    g = torch.Generator().manual_seed(4)
    short, long_ = _styles(m, [3, 12], torch.float64, g)
    x, cw = torch.randn(1, 1, 88, generator=g, dtype=torch.float64), torch.randn(1, 2, 88, generator=g, dtype=torch.float64)
    t = torch.tensor([700])
    alone, _ = fd.step_window(x, t, cw, fd.prepare_style(short), m.zero_state(1, torch.float64))
    both, _ = fd.step_window(x.repeat(2, 1, 1), t.repeat(2), cw.repeat(2, 1, 1),
                             FastStyle.cat([fd.prepare_style(short), fd.prepare_style(long_)]),
                             m.zero_state(2, torch.float64))
    assert (both[0] - alone[0]).abs().max() < 1e-12
    assert (both[1] - both[0]).abs().max() > 1e-3  # the other style does change its own row


def test_inputs_not_mutated_and_state_is_carried():
    m = _net(TINY, torch.float64)
    fd = FastDenoiser(m)
    g = torch.Generator().manual_seed(5)
    fs = fd.prepare_style(_styles(m, [6], torch.float64, g)[0])
    st0 = m.zero_state(1, torch.float64)
    x, cw, t = torch.randn(1, 1, 88, generator=g, dtype=torch.float64), \
        torch.randn(1, 2, 88, generator=g, dtype=torch.float64), torch.tensor([999])
    keep = [(s.h.clone(), s.conv.clone()) for s in st0.ssm], fs.k1.clone(), x.clone(), cw.clone(), \
        fs.zb.clone(), fs.yb.clone()
    y1, st1 = fd.step_window(x, t, cw, fs, st0)
    # copied bits: an input left alone keeps the bits of its clone
    assert all(same_bits(s.h, h) and same_bits(s.conv, c) for s, (h, c) in zip(st0.ssm, keep[0]))
    assert same_bits(fs.k1, keep[1]) and same_bits(x, keep[2]) and same_bits(cw, keep[3])
    assert same_bits(fs.zb, keep[4]) and same_bits(fs.yb, keep[5])
    y2, _ = fd.step_window(x, t, cw, fs, st1)
    assert (y2 - y1).abs().max() > 1e-6  # same window input, different carried state -> different output
    assert st1.ssm[0].h.shape == (1, 16, 4) and st1.ssm[0].conv.shape == (1, 16, 3)


def test_refresh_after_weight_change():
    m = _net(TINY, torch.float64)
    fd = FastDenoiser(m)
    g = torch.Generator().manual_seed(6)
    cache = _styles(m, [5], torch.float64, g)[0]
    fs = fd.prepare_style(cache)
    x, cw, t = torch.randn(1, 1, 88, generator=g, dtype=torch.float64), \
        torch.randn(1, 2, 88, generator=g, dtype=torch.float64), torch.tensor([300])
    st = m.zero_state(1, torch.float64)
    before, _ = fd.step_window(x, t, cw, fs, st)
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=g, dtype=p.dtype))
    stale, _ = fd.step_window(x, t, cw, fs, st)  # the snapshot: old weights until refresh()
    assert (stale - before).abs().max() < 1e-12
    fd.refresh()
    with pytest.raises(ValueError, match="refresh"):
        fd.step_window(x, t, cw, fs, st)
    cache = m.encode_style(torch.randn(1, 5, 63, generator=g, dtype=torch.float64))
    with torch.no_grad():
        ref, _ = m.step_window(x, t, cw, cache, st)
    got, _ = fd.step_window(x, t, cw, fd.prepare_style(cache), st)
    assert (got - ref).abs().max() < 1e-8


def test_bad_inputs_raise_clear_errors():
    m = _net(TINY, torch.float64)
    fd = FastDenoiser(m)
    fs = fd.prepare_style(m.encode_style(torch.randn(1, 4, 63, dtype=torch.float64)))
    st = m.zero_state(1, torch.float64)
    with pytest.raises(ValueError, match="content_window"):
        fd.step_window(torch.zeros(1, 2, 88, dtype=torch.float64), torch.tensor([1]),
                       torch.zeros(1, 1, 88, dtype=torch.float64), fs, st)
    with pytest.raises(ValueError, match="rows"):
        fd.step_window(torch.zeros(2, 1, 88, dtype=torch.float64), torch.tensor([1, 1]),
                       torch.zeros(2, 1, 88, dtype=torch.float64), fs, m.zero_state(2, torch.float64))
    with pytest.raises(ValueError, match="no styles"):
        FastStyle.cat([])
    with pytest.raises(ValueError, match="norm='layer'"):
        FastDenoiser(UMSDNet(UMSDConfig(**TINY, norm="instance")))


@pytest.mark.parametrize("size,dtype", [(TINY, torch.float64), (DEFAULT, torch.float32)])
def test_one_frame_window_depends_on_style(size, dtype):
    """With the inner residuals of UMSD attention (attention.py, config version 2) a one-frame
    window (causal mode h = 1, l = 0) keeps each style token's own value through s1, so the
    output depends on the style clip, in the reference and in the fast path alike (the old
    model's output did not: difference 5e-7, i.e. float noise). Both differences must be far
    above float noise and equal to each other."""
    m = _net(size, dtype)
    fd = FastDenoiser(m)
    g = torch.Generator().manual_seed(7)
    a, b = _styles(m, [5, 9], dtype, g)
    x, st, t = torch.randn(1, 1, 88, generator=g, dtype=dtype), m.zero_state(1, dtype), torch.tensor([400])
    cw = torch.randn(1, 1, 88, generator=g, dtype=dtype)
    with torch.no_grad():
        ya_r, yb_r = (m.step_window(x, t, cw, c, st)[0] for c in (a, b))
    for jit in (False, True):
        fd.jit = jit
        ya_f, yb_f = (fd.step_window(x, t, cw, fd.prepare_style(c), st)[0] for c in (a, b))
        d_ref, d_fast = (ya_r - yb_r).abs().max().item(), (ya_f - yb_f).abs().max().item()
        assert d_ref > 1e-2 and d_fast > 1e-2, (d_ref, d_fast)  # float noise is <= 1e-6 here
        assert abs(d_ref - d_fast) < TOL[dtype] and (ya_f - ya_r).abs().max() < TOL[dtype]


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.parametrize("B,H,L,K", [(1, 1, 1, 2), (2, 2, 0, 4), (1, 4, 2, 1)])
def test_sample_window_equals_k_step_windows(jit, B, H, L, K):
    """FastDenoiser.sample_window (all K steps in one graph) == K step_window calls with the
    DDIM update between them (its reference twin), over several windows with carried states."""
    from umsd_live.model.net.diffusion import DDIMScheduler, NoiseSchedule, default_timesteps

    m = _net(TINY, torch.float32)
    fd = FastDenoiser(m, trace=jit)
    sched = DDIMScheduler(NoiseSchedule(1000, "cosine")).set_timesteps(timesteps=default_timesteps(K, 1000))
    ts = [int(t) for t in sched.timesteps]
    coefs = [sched.step_coefficients(k) for k in range(K)]
    g = torch.Generator().manual_seed(3)
    fs = FastStyle.cat([fd.prepare_style(c) for c in _styles(m, [20] * B, torch.float32, g)])
    st_ref = [m.zero_state(B) for _ in range(K)]
    st_got = [m.zero_state(B) for _ in range(K)]
    for w in range(3):
        z = torch.randn(B, H, 88, generator=g)
        cw = torch.randn(B, H + L, 88, generator=g)
        x = z
        for k in range(K):
            x0, st_ref[k] = fd.step_window(x, torch.full((B,), ts[k]), cw, fs, st_ref[k])
            x = sched.step(x0, k, x).prev_sample
        got, st_got = fd.sample_window(z, cw, fs, st_got, ts, coefs)
        assert (got - x0).abs().max().item() < 1e-4
        assert max(_max_state_diff(a, b) for a, b in zip(st_got, st_ref)) < 1e-4
