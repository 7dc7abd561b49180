"""The three paths of the Mamba block (reference loop, chunked scan, recurrent step) agree."""
import pytest
import torch

from umsd_live.model.net.ssm import DA_MAX, Mamba

from floats import assert_close_ulps

torch.set_num_threads(1)


def _block(chunk=16, seed=0, d=8, n=4, expand=2, big_dt=False):
    torch.manual_seed(seed)
    m = Mamba(d, d_state=n, d_conv=4, expand=expand, chunk=chunk).double()
    if big_dt:  # push the log-decay past the clamp so the clamp path is exercised
        with torch.no_grad():
            m.dt_proj.bias.fill_(3.0)
    return m


@pytest.mark.parametrize("T,chunk,big_dt", [(1, 16, False), (7, 4, False), (33, 16, False), (40, 8, True), (16, 16, True)])
def test_three_paths_agree(T, chunk, big_dt):
    m = _block(chunk, big_dt=big_dt)
    u = torch.randn(3, T, 8, dtype=torch.float64)
    s0 = m.zero_state(3, torch.float64)
    s0.h.normal_()
    s0.conv.normal_()
    y_ref, st_ref = m.forward_ref(u, s0)
    y_ch, st_ch, _ = m(u, s0)
    ys, st = [], s0
    for t in range(T):
        y, st = m.step(u[:, t], st)
        ys.append(y)
    y_st = torch.stack(ys, 1)
    assert (y_ref - y_ch).abs().max() < 1e-5 and (y_ref - y_st).abs().max() < 1e-5
    for a in (st_ch, st):
        assert (a.h - st_ref.h).abs().max() < 1e-5
        assert (a.conv - st_ref.conv).abs().max() < 1e-12
    if big_dt:  # the clamp really acts, and the outputs stay finite
        A = -torch.exp(m.A_log)
        assert (torch.nn.functional.softplus(m.dt_proj.bias)[:, None] * A).min() < -DA_MAX
    assert torch.isfinite(y_ch).all()


@pytest.mark.parametrize("cuts", [[5, 12], [1, 1, 30], [16, 16]])
def test_chunked_with_carried_state_equals_one_pass(cuts):
    m = _block(chunk=8, seed=1)
    u = torch.randn(2, 40, 8, dtype=torch.float64)
    y_one, st_one, _ = m(u)
    pieces, st, a = [], None, 0
    for b in cuts + [40]:
        y, st, _ = m(u[:, a:b], st)
        pieces.append(y)
        a = b
    assert (torch.cat(pieces, 1) - y_one).abs().max() < 1e-10
    assert (st.h - st_one.h).abs().max() < 1e-10
    # the conv state holds in_proj(u)'s last frames: one Linear of d = 8 inputs plus a bias,
    # computed by a gemm of another shape in each piece (another kernel, on some CPUs another
    # summation order): within 4 rounding errors per term of the 9, not bit for bit
    assert_close_ulps(st.conv, st_one.conv, 4 * (8 + 1))


def test_kept_states_resume_exactly():
    m = _block(chunk=16, seed=2)
    u = torch.randn(2, 30, 8, dtype=torch.float64)
    y, _, kept = m(u, keep=torch.tensor([0, 9, 29]))
    for i, k in enumerate([0, 9]):
        from umsd_live.model.net.ssm import SSMState
        s = SSMState(kept.h[:, i], kept.conv[:, i])
        y2, _, _ = m(u[:, k + 1:], s)
        assert (y2 - y[:, k + 1:]).abs().max() < 1e-10


def test_float32_long_sequence_finite_and_close():
    m = _block(chunk=16, seed=3, big_dt=True).float()
    u = torch.randn(2, 200, 8) * 3
    y_ch, _, _ = m(u)
    y_ref, _ = m.forward_ref(u)
    assert torch.isfinite(y_ch).all()
    assert (y_ch - y_ref).abs().max() < 1e-3 * (1 + y_ref.abs().max())


def test_bad_chunk_rejected():
    with pytest.raises(ValueError, match="chunk"):
        Mamba(8, chunk=32)


def test_float32_gradients_finite_under_strong_decay():
    """The chunked scan's gradient must stay finite when a chunk decays by ~e^-64 (float32)."""
    m = _block(chunk=16, seed=4, big_dt=True).float()
    u = torch.randn(2, 48, 8) * 3
    y, _, _ = m(u)
    y.square().sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in m.parameters())
    g_ch = [p.grad.clone() for p in m.parameters()]
    m.zero_grad()
    m.forward_ref(u)[0].square().sum().backward()
    for a, p in zip(g_ch, m.parameters()):
        assert (a - p.grad).abs().max() <= 1e-2 * (1 + p.grad.abs().max())


@pytest.mark.parametrize("T,chunk", [(7, 4), (33, 16), (60, 16)])
def test_training_cumsum_equals_eval_cumsum(T, chunk):
    """The training-mode scan sums each chunk with a triangular matrix product (_chunk_cumsum);
    eval mode keeps torch.cumsum: the same function, values and gradients, to float rounding."""
    m = _block(chunk, seed=5, big_dt=True).float()
    u = torch.randn(3, T, 8) * 2
    outs = []
    for train in (True, False):
        m.train(train)
        m.zero_grad()
        y, st, _ = m(u)
        y.square().sum().backward()
        outs.append((y.detach(), st.h, [p.grad.clone() for p in m.parameters()]))
    (ya, ha, ga), (yb, hb, gb) = outs
    assert (ya - yb).abs().max() <= 1e-5 * (1 + yb.abs().max())
    assert (ha - hb).abs().max() <= 1e-5 * (1 + hb.abs().max())
    for a, b in zip(ga, gb):
        assert (a - b).abs().max() <= 1e-4 * (1 + b.abs().max())
