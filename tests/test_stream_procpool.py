"""ProcessPool (runtime/procpool.py): the stylizer in worker processes gives the same frames as
in-process, keeps bad input and a dead worker to their own streams, and forwards controls."""
import numpy as np
import pytest

from umsd_live.model.motion.frames import PoseFrames
from umsd_live.runtime.bench import demo_frames
from umsd_live.runtime.procpool import ProcessPool
from umsd_live.runtime.stream import StreamInputError, Stylizer, student_checkpoint_path

from floats import assert_close_ulps

pytestmark = pytest.mark.skipif(not student_checkpoint_path().is_file(), reason="no committed student checkpoint")


@pytest.fixture(scope="module", params=[True, False], ids=["local-share", "all-spawned"])
def pool(request):
    p = ProcessPool(workers=2, local=request.param)
    assert (p._procs[0] is None) == request.param  # share 0 in this process, or in a spawned one
    yield p
    p.close()


def _feed(stepper, states, fr):
    """Frame by frame -> (per stream the frames out, the final states)."""
    outs = [[] for _ in states]
    for i in range(len(fr)):
        res = stepper([(fr.slice(i, i + 1), s) for s in states])
        states = [r[1] for r in res]  # the new states (a pool's: new handles with the workers' counters)
        for k, r in enumerate(res):
            outs[k].append(r[0])
    return [PoseFrames.concat(o) for o in outs], states


def test_pool_equals_in_process_stylizer(pool):
    fr = demo_frames(1.5)
    remote = [pool.init_state(style=s, seed=i) for i, s in enumerate(("old", "angry", "proud"))]
    assert {st.worker for st in remote} == {0, 1}  # the streams are spread over both workers
    got, remote = _feed(pool.step_many, remote, fr)
    sty = Stylizer.from_checkpoint()
    local = [sty.init_state(style=s, seed=i) for i, s in enumerate(("old", "angry", "proud"))]
    ref, _ = _feed(sty.step_many, local, fr)
    for g, r, st in zip(got, ref, remote):
        assert len(g) == len(r) > 80 and st.frames_out == len(g) and st.frames_done > 40
        np.testing.assert_allclose(g.t, r.t)
        assert np.abs(g.rot - r.rot).max() < 1e-5 and np.abs(g.root_pos - r.root_pos).max() < 1e-3
    assert np.abs(got[0].rot - got[1].rot).max() > 1e-3  # different styles: the check has teeth


def test_the_pool_mirrors_the_conditioned_count(pool):
    """The demo with both wrists turned 90 deg (outside every range the data reaches): the
    workers' streams count the joints the model saw moved into range, as in-process ones do."""
    from umsd_live.model.motion import quat_np as qn
    from umsd_live.model.motion.skeleton import JOINTS

    fr = demo_frames(1.0)
    hands = [JOINTS.index("Hand_L"), JOINTS.index("Hand_R")]
    rot = fr.rot.copy()
    rot[:, hands] = qn.mul(rot[:, hands], np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])).astype(np.float32)
    fr = PoseFrames(fr.t, rot, fr.root_pos)
    _, remote = _feed(pool.step_many, [pool.init_state(style="old", seed=0), pool.init_state(style="old", seed=1)], fr)
    sty = Stylizer.from_checkpoint()
    _, local = _feed(sty.step_many, [sty.init_state(style="old", seed=0)], fr)
    assert local[0].conditioned > local[0].frames_done  # more than one joint a model frame
    assert [st.conditioned for st in remote] == [local[0].conditioned] * 2


def test_bad_input_and_controls(pool):
    fr = demo_frames(1.0)
    a, b = pool.init_state(seed=1), pool.init_state(seed=2)
    assert a.worker != b.worker
    broken = PoseFrames(fr.t[:3].copy(), fr.rot[:3].copy(), fr.root_pos[:3].copy())
    broken.rot[2, 4, 1] = np.nan
    res = pool.step_many([(fr.slice(0, 3), a), (broken, b)])
    assert isinstance(res[1], StreamInputError) and str(res[1]).startswith("stream 1: frame 2")
    assert res[1].state.rejected == 1 and res[1].state.frames_in == 0 and b.rejected == 0  # returned, not written
    assert not isinstance(res[0], Exception) and res[0][1].frames_in == 3 and a.frames_in == 0
    with pytest.raises(ValueError, match="unknown style"):
        pool.set_style(a, "no-such-style")
    with pytest.raises(ValueError, match="strength"):
        pool.set_strength(a, 7.0)
    # strength 0 in the worker: the input comes back
    c = pool.init_state(seed=3, strength=0.0)
    out = _feed(pool.step_many, [c], fr)[0][0]
    n = len(out)
    assert n > 50 and np.abs(np.abs((out.rot * fr.rot[:n]).sum(-1)) - 1).max() < 1e-4


def test_a_dead_worker_leaves_the_others_running():
    p = ProcessPool(workers=2)
    try:
        fr = demo_frames(0.5)
        a, b = p.init_state(seed=1), p.init_state(seed=2)
        assert p._procs[a.worker] is None and p._procs[b.worker] is not None  # a local, b spawned
        (_, a), (_, b) = p.step_many([(fr.slice(0, 1), a), (fr.slice(0, 1), b)])
        p._procs[b.worker].kill()
        p._procs[b.worker].join(5)
        res = p.step_many([(fr.slice(1, 2), a), (fr.slice(1, 2), b)])
        assert isinstance(res[1], RuntimeError) and "worker" in str(res[1])
        assert not isinstance(res[0], Exception)
        res = p.step_many([(fr.slice(2, 3), res[0][1])])  # and it keeps going
        assert not isinstance(res[0], Exception) and res[0][1].frames_in == 3
    finally:
        p.close()


def test_a_closed_stream_is_an_error_for_itself_only(pool):
    fr = demo_frames(0.5)
    c = pool.init_state(seed=7)
    same = pool.init_state(seed=5)
    while same.worker != c.worker:  # a live stream on the closed one's worker
        same = pool.init_state(seed=5)
    pool.close_state(c)
    res = pool.step_many([(fr.slice(0, 2), same), (fr.slice(0, 2), c)])
    assert isinstance(res[1], StreamInputError) and "closed" in str(res[1])
    assert not isinstance(res[0], Exception) and res[0][1].frames_in == 2


def test_frames_that_do_not_pack_are_an_error_for_their_stream_only(pool):
    # the pool concatenates a worker's streams into one message: frames with inconsistent
    # shapes (mutated after construction) must not break their neighbours' concatenation
    fr = demo_frames(0.5)
    a = pool.init_state(seed=1)
    b = pool.init_state(seed=2)
    while b.worker != a.worker:
        b = pool.init_state(seed=2)
    bad = fr.slice(0, 2)
    bad.rot = bad.rot[:, :5]
    res = pool.step_many([(fr.slice(0, 2), a), (bad, b)])
    assert isinstance(res[1], StreamInputError) and "stream 1" in str(res[1]) and "rot" in str(res[1])
    assert not isinstance(res[0], Exception) and res[0][1].frames_in == 2 and b.frames_in == 0


def test_warmup_takes_the_live_heap_out_of_full_collections():
    import gc

    sty = Stylizer.from_checkpoint()
    gc.unfreeze()
    assert gc.get_freeze_count() == 0
    sty.warmup(1)
    # what was alive then (torch, the model, the traced graphs) is never traversed again by a
    # full collection, which took 61-91 ms per pass on an 8-stream loop before
    assert gc.get_freeze_count() > 10_000


def test_a_stylizer_built_here_serves_as_the_local_share():
    from umsd_live.runtime.stream import StreamSettings

    sty = Stylizer.from_checkpoint()
    p = ProcessPool(sty.checkpoint_path, settings=sty.settings, workers=1, local=sty)
    try:
        assert p._conns[0].worker.sty is sty and p._procs == [None]  # no process, no second load
        fr = demo_frames(0.5)
        st = p.init_state(seed=4)
        got = _feed(p.step_many, [st], fr)[0][0]
        ref = _feed(sty.step_many, [sty.init_state(seed=4)], fr)[0][0]
        # one stylizer, one seed, the same frames: identical on one CPU; 16 float32 ulps of these
        # unit quaternions leave room for MKL's alignment-dependent kernels (a wrong state or
        # seed moves the pose by degrees, about 10^5 ulps)
        assert len(got) == len(ref) > 20
        assert_close_ulps(got.rot, ref.rot, 16, scale=1.0)
    finally:
        p.close()
    with pytest.raises(ValueError, match="settings"):
        # any setting other than the local Stylizer's is refused (here one frame more lookahead)
        ProcessPool(sty.checkpoint_path, settings=StreamSettings(lookahead=sty.settings.lookahead + 1), workers=1,
                    local=sty)
