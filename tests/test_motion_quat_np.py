"""NumPy quaternion twins (model/motion/quat_np.py) against their torch references."""
import numpy as np
import pytest
import torch

from umsd_live.model.motion import quat as tq
from umsd_live.model.motion import quat_np as nq
from umsd_live.model.motion.skeleton import heading_angle, yaw_quat

from floats import assert_same_bits


def _q(rng, *shape):
    q = rng.normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


@pytest.mark.parametrize("shape", [(1,), (21,), (3, 21)])
def test_ops_match_torch(shape):
    rng = np.random.default_rng(len(shape))
    a, b = _q(rng, *shape), _q(rng, *shape)
    v = rng.normal(size=(*shape, 3))
    T = torch.from_numpy
    assert np.abs(nq.mul(a, b) - tq.quat_mul(T(a), T(b)).numpy()).max() < 1e-12
    # broadcasting over leading dims (one quaternion against many), as the stream uses it
    assert np.abs(nq.mul(a[:1], b) - tq.quat_mul(T(a[:1]).expand(*shape, 4), T(b)).numpy()).max() < 1e-12
    assert np.abs(nq.rotate(a[:1], v) - tq.quat_rotate(T(a[:1]).expand(*shape, 4), T(v)).numpy()).max() < 1e-12
    assert np.abs(nq.conj(a) - tq.quat_conj(T(a)).numpy()).max() == 0
    assert np.abs(nq.rotate(a, v) - tq.quat_rotate(T(a), T(v)).numpy()).max() < 1e-12
    assert np.abs(nq.normalize(3 * a) - tq.quat_normalize(T(3 * a)).numpy()).max() < 1e-12
    for t in (0.0, 0.3, 1.0, 1.7):
        ref = tq.quat_slerp(T(a), T(b), torch.full((*shape, 1), t, dtype=torch.float64)).numpy()
        assert np.abs(nq.slerp(a, b, t) - ref).max() < 1e-10
    # slerp of a quaternion with itself (the small-angle branch) and a per-row t
    ts = rng.uniform(size=shape)
    ref = tq.quat_slerp(T(a), T(a), T(ts)).numpy()
    assert np.abs(nq.slerp(a, a, ts[..., None]) - ref).max() < 1e-12
    ang = rng.uniform(-4, 4, size=shape)
    assert np.abs(nq.yaw_quat(ang) - yaw_quat(T(ang)).numpy()).max() < 1e-12
    assert np.abs(nq.heading_angle(a) - heading_angle(T(a)).numpy()).max() < 1e-10


def test_toward_picks_the_sign_in_refs_hemisphere():
    rng = np.random.default_rng(1)
    q = nq.normalize(rng.normal(size=(50, 4)))
    ref = nq.normalize(rng.normal(size=(50, 4)))
    out = nq.toward(q, ref)
    assert ((out * ref).sum(-1) >= 0).all()
    # copied bits: toward only flips signs (exact), so out is q's own bits up to the sign
    assert_same_bits(np.abs(out), np.abs(q))  # the same rotation: q or -q, never anything else
    assert_same_bits(nq.toward(-q, ref), out)
    assert nq.toward(q, q[0]).shape == q.shape and ((nq.toward(q, q[0]) * q[0]).sum(-1) >= 0).all()  # one ref broadcasts
