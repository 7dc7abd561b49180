"""StylizerPool (runtime/workers.py): worker threads over shards of the streams give the same
frames as one Stylizer, keep bad input to its own stream, and really use the other workers."""
import threading

import numpy as np
import pytest
import torch

from model.motion.bvh import read_bvh
from model.motion.resample import resample_motion
from model.motion.skeleton import canonical_from_bvh
from model.net.config import UMSDConfig
from model.net.denoiser import UMSDNet
from model.net.losses import Normalizer
from runtime.frames import PoseFrames
from runtime.stream import StreamInputError, StreamSettings, Stylizer
from runtime.workers import StylizerPool


@pytest.fixture(scope="module")
def sty():
    torch.manual_seed(0)
    model = UMSDNet(UMSDConfig(d_model=32, d_state=8, d_time=16, n_heads=4)).eval()
    g = torch.Generator().manual_seed(1)
    stats = Normalizer(torch.randn(88, generator=g) * 0.1, torch.rand(88, generator=g) + 0.5,
                       torch.randn(63, generator=g) * 10, torch.rand(63, generator=g) * 20 + 5)
    bank = {"a": torch.randn(20, 63) * 10, "b": torch.randn(31, 63) * 10}
    return Stylizer(model, stats, bank, settings=StreamSettings(hop=1, lookahead=1))


@pytest.fixture(scope="module")
def walk60(data_dir):
    c = resample_motion(canonical_from_bvh(read_bvh(data_dir / "bandai/dataset-1/dataset-1_walk_normal_001.bvh")), 60)
    n = 90
    return PoseFrames(np.arange(n) / 60.0, c.rot[:n].astype(np.float32), c.root_pos[:n].astype(np.float32))


def _run(stepper, sty, walk, n_streams, chunk=3):
    """n streams (seed i, styles alternating) fed `chunk` frames per call -> per stream the frames."""
    states = [sty.init_state(style="ab"[i % 2], seed=i) for i in range(n_streams)]
    outs = [[] for _ in range(n_streams)]
    for a in range(0, len(walk), chunk):
        res = stepper([(walk.slice(a, a + chunk), st) for st in states])
        for i, (fr, _) in enumerate(res):
            outs[i].append(fr)
    return [PoseFrames.concat(o) for o in outs]


def test_shard_bounds_cover_every_stream_once(sty):
    pool = StylizerPool(sty, 3)
    try:
        for n in (1, 2, 3, 7, 16):
            b = pool.shard_bounds(n)
            assert b[0][0] == 0 and b[-1][1] == n and len(b) == min(3, n)
            assert all(x[1] == y[0] for x, y in zip(b, b[1:])) and all(x[1] > x[0] for x in b)
    finally:
        pool.close()


def test_pool_equals_one_stylizer(sty, walk60):
    ref = _run(sty.step_many, sty, walk60, 5)
    pool = StylizerPool(sty, 2)
    seen = set()
    orig = pool.shards[1].step_many

    def spy(items, first_index=0):  # which thread runs the second shard
        seen.add(threading.current_thread().name)
        return orig(items, first_index)

    pool.shards[1].step_many = spy
    try:
        got = _run(pool.step_many, sty, walk60, 5)
    finally:
        pool.close()
    assert any(name.startswith("umsd-worker") for name in seen)  # the second shard ran on the worker
    for r, g in zip(ref, got):
        assert len(g) == len(r) > 60
        np.testing.assert_allclose(g.t, r.t)
        assert np.abs(g.rot - r.rot).max() < 1e-5
        assert np.abs(g.root_pos - r.root_pos).max() < 1e-3
    # and the streams differ from each other (seeds and styles differ), so the check has teeth
    assert np.abs(got[0].rot - got[1].rot).max() > 1e-3


def test_bad_stream_in_another_shard_is_named_and_isolated(sty, walk60):
    pool = StylizerPool(sty, 2)
    try:
        states = [sty.init_state(seed=1) for _ in range(4)]
        chunk = walk60.slice(0, 8)
        broken = PoseFrames(chunk.t.copy(), chunk.rot.copy(), chunk.root_pos.copy())
        broken.root_pos[5, 1] = np.inf
        res = pool.step_many([(chunk, states[0]), (chunk, states[1]), (chunk, states[2]), (broken, states[3])])
    finally:
        pool.close()
    # stream 3 sits in the second shard: its message carries its number in the whole list
    assert isinstance(res[3], StreamInputError) and "stream 3" in str(res[3]) and "frame 5" in str(res[3])
    assert states[3].frames_in == 0 and states[3].rejected == 1
    for r in res[:3]:
        assert np.abs(r[0].rot - res[0][0].rot).max() < 1e-5 and len(r[0]) > 0


def test_workers_validate(sty):
    for bad in (0, -1, 2.5, 17):
        with pytest.raises(ValueError, match="workers"):
            StylizerPool(sty, bad)
