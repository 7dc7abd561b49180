"""The stream state is taken and returned, never changed in place (issue 21, item 2).

A real stream (the committed checkpoint, a real walk from the shared data) runs with every
stage wrapped: each stage's state arguments are snapshotted (every tensor and array copied)
before the call and compared with the same objects after it. The comparison is exact: the
snapshot holds copies of the very values, so a state that was not written is bit-identical,
and any difference, however small, is a write into a state the stage was given.
"""
from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest
import torch

from umsd_live.model.motion import ground as gnd
from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion.reader import read_canonical
from umsd_live.runtime import stream as stream_mod
from umsd_live.runtime.engine import EngineState, StyleSlot
from umsd_live.runtime.stream import StreamInputError, StreamState, Stylizer
from umsd_live.runtime.stream_io import EncoderState, ResampleState, UpsampleState

from floats import same_bits

FROZEN = (StreamState, EngineState, StyleSlot, ResampleState, EncoderState, UpsampleState, gnd.GroundState)


def snapshot(x):
    """A deep copy of x's values: dataclasses, tuples, lists and dicts walked, tensors and arrays copied."""
    if isinstance(x, torch.Tensor):
        return ("tensor", x.detach().clone())
    if isinstance(x, np.ndarray):
        return ("array", x.copy())
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return (type(x).__name__, {f.name: snapshot(getattr(x, f.name)) for f in dataclasses.fields(x)})
    if isinstance(x, (tuple, list)):
        return (type(x).__name__, [snapshot(v) for v in x])
    if isinstance(x, dict):
        return ("dict", {k: snapshot(v) for k, v in x.items()})
    return ("value", x)


def same(a, b, path="state") -> None:
    """Exact equality of two snapshots (copied values: bit-identical unless written)."""
    assert a[0] == b[0], f"{path}: {a[0]} became {b[0]}"
    kind, va, vb = a[0], a[1], b[1]
    if kind == "tensor":
        assert same_bits(va, vb), f"{path}: tensor written"
    elif kind == "array":
        assert same_bits(va, vb), f"{path}: array written"
    elif kind in ("tuple", "list"):
        assert len(va) == len(vb), f"{path}: length {len(va)} became {len(vb)}"
        for i, (x, y) in enumerate(zip(va, vb)):
            same(x, y, f"{path}[{i}]")
    elif kind == "value":
        assert va == vb or (va != va and vb != vb), f"{path}: {va!r} became {vb!r}"
    else:  # a dataclass or a dict
        assert va.keys() == vb.keys(), f"{path}: fields changed"
        for k in va:
            same(va[k], vb[k], f"{path}.{k}")


class Watch:
    """Wraps stages: snapshots their arguments before each call, checks them after."""

    def __init__(self, monkeypatch) -> None:
        self.mp, self.calls = monkeypatch, {}

    def wrap(self, owner, name: str) -> None:
        fn = getattr(owner, name)

        def watched(*args, **kw):
            before = snapshot((args, kw))
            out = fn(*args, **kw)
            same(before, snapshot((args, kw)), f"{name}'s arguments")
            self.calls[name] = self.calls.get(name, 0) + 1
            return out

        self.mp.setattr(owner, name, watched)


@pytest.fixture(scope="module")
def sty():
    return Stylizer.from_checkpoint()


@pytest.fixture(scope="module")
def walk(data_dir) -> PoseFrames:
    path = sorted(data_dir.glob("bandai/dataset-1/*walk_normal*.bvh"))[0]
    m = read_canonical(path)
    n = min(m.num_frames, 150)
    return PoseFrames(np.arange(n) / 30.0, m.rot[:n].astype(np.float32), m.root_pos[:n].astype(np.float32))


def test_no_stage_changes_the_state_it_is_given(sty, walk, monkeypatch):
    w = Watch(monkeypatch)
    for owner, name in ((sty.resampler, "step"), (sty.upsampler, "step"), (sty.engine, "push"),
                        (sty.engine, "run"), (sty, "_ingest"), (sty, "_finish"), (sty, "_smooth_stages"),
                        (sty, "_ground"), (stream_mod, "encode_frames"), (gnd, "ground_frames")):
        w.wrap(owner, name)
    a, b = sty.init_state("old", seed=1), sty.init_state("angry", seed=2, strength=0.5)
    n = len(walk)
    for i in range(n):
        if i == 40:  # a crossfade: two slots, per-frame weights, the ramps advancing
            a = sty.set_style(a, "proud", crossfade_s=0.3)
        if i == 70:
            b = sty.blend(b, "old", "proud", 0.3)
        if i == 90:
            b = sty.set_strength(sty.set_ground(b, False), 1.5)
        items = [(walk.slice(i, i + 1), a), (walk.slice(i, i + 1), b)]
        before = snapshot(items)
        res = sty.step_many(items)
        same(before, snapshot(items), f"step_many's streams at frame {i}")
        (_, a), (_, b) = res
    assert a.frames_in == b.frames_in == n and a.frames_out > n - 5 and a.frames_done > n - 5
    assert [s.name for s in a.engine.slots] == ["proud"]  # the crossfade finished in the returned states
    assert [s.name for s in b.engine.slots] == ["old", "proud"] and not b.ground_on and b.strength == 1.5
    before = snapshot(a)
    _, a2 = sty.flush(a)
    same(before, snapshot(a), "flush's state")
    assert a2 is not a and a2.frames_out == n
    # every stage ran and was checked
    assert set(w.calls) == {"step", "push", "run", "_ingest", "_finish", "_smooth_stages", "_ground", "encode_frames",
                            "ground_frames"}


def test_a_rejected_stream_keeps_its_state_and_the_error_carries_the_count(sty, walk):
    st = sty.init_state(seed=3)
    _, st = sty.step(walk.slice(0, 4), st)
    bad = PoseFrames(walk.t[4:6].copy(), walk.rot[4:6].copy(), walk.root_pos[4:6].copy())
    bad.rot[1, 2, 0] = np.nan
    before = snapshot(st)
    (err,) = sty.step_many([(bad, st)])
    assert isinstance(err, StreamInputError) and "frame 1" in str(err)
    same(before, snapshot(st), "the rejected stream's state")
    assert st.rejected == 0 and err.state.rejected == 1 and err.state.frames_in == st.frames_in == 4


def test_state_objects_are_frozen_and_picklable(sty, walk):
    st = sty.init_state("old")
    for i in range(20):
        _, st = sty.step(walk.slice(i, i + 1), st)
    parts = [st, st.engine, st.engine.slots[0], st.resample, st.encoder, st.upsample, st.ground]
    assert [type(p) for p in parts] == list(FROZEN)
    for p in parts:
        name = dataclasses.fields(p)[0].name
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(p, name, getattr(p, name))
    # the process pool's workers keep these states; a state still pickles whole
    back = pickle.loads(pickle.dumps(st))
    same(snapshot(st), snapshot(back), "the pickled state")


def test_the_avatar_timeline_is_returned_not_changed(sty, walk):
    """The server's per-avatar timeline (runtime/server_stream.py): input onto the stylizer's clock,
    output matched to its input, the stream going stale, the held pose, the resume crossfade."""
    from umsd_live.runtime.server_stream import (AvatarState, TimelineState, timeline_check_stale,
                                                 timeline_finish, timeline_take)

    av = AvatarState(sty.init_state("old"), TimelineState(fps=30.0))
    t0, published, held, resumed = 1000.0, 0, 0, []

    def checked(fn, *args):
        before = snapshot((av, args))
        out = fn(*args)
        same(before, snapshot((av, args)), f"{fn.__name__}'s arguments")
        return out

    for i in range(len(walk)):
        t = t0 + walk.t[i] + (2.0 if i >= 100 else 0.0)  # the input stops for 2 s after frame 99
        if i == 100:
            for k in range(60):  # the ticks of the gap: stale, then the held pose
                went, pub, tl = checked(timeline_check_stale, av.timeline, t0 + walk.t[99] + k / 30, 0.5, 10.0,
                                        False)
                held += pub
                av = replace_timeline(av, tl)
            assert av.timeline.stale and held > 5
        fr = PoseFrames(np.array([t]), walk.rot[i:i + 1], walk.root_pos[i:i + 1])
        ts, tl = checked(timeline_take, av.timeline, fr, 0.2)
        av = replace_timeline(av, tl)
        out, st = sty.step(ts, av.stream)
        av = dataclasses.replace(av, stream=st)
        poses, tl = checked(timeline_finish, av.timeline, out)
        av = replace_timeline(av, tl)
        published += len(poses)
        if i >= 100 and poses:
            resumed.append(av.timeline.resume_left)
    assert published > len(walk) - 5 and not av.timeline.stale
    assert resumed[0] == av.timeline.resume_total - 1 >= 5 and resumed[-1] == 0  # the crossfade ran down
    assert av.timeline.last_in_shifted < walk.t[-1] + 0.1  # the 2 s gap did not enter the stylizer's clock
    for p in (av, av.timeline):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(p, dataclasses.fields(p)[0].name, None)
    same(snapshot(av), snapshot(pickle.loads(pickle.dumps(av))), "the pickled avatar state")


def replace_timeline(av, tl):
    return dataclasses.replace(av, timeline=tl)


def test_the_model_states_are_frozen_values(sty, walk):
    """Inside a stream's StyleSlot: the denoiser's per-step DenoiserState, its SSMStates and the
    StyleCache. A window returns new ones (the SSM returns SSMState(h, tail), never writes)."""
    from umsd_live.model.net.attention import StyleCache
    from umsd_live.model.net.denoiser import DenoiserState
    from umsd_live.model.net.ssm import SSMState

    st = sty.init_state("old")
    slot = st.engine.slots[0]
    for i in range(20):
        _, st = sty.step(walk.slice(i, i + 1), st)
    new = st.engine.slots[0]
    assert new.cache is slot.cache  # one style's tokens, shared, never copied or written
    assert all(a is not b for a, b in zip(new.den, slot.den))  # windows ran: new states came back
    parts = [new.cache, new.den[0], new.den[0].ssm[0]]
    assert [type(p) for p in parts] == [StyleCache, DenoiserState, SSMState]
    for p in parts:
        name = dataclasses.fields(p)[0].name
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(p, name, getattr(p, name))
    assert not same_bits(new.den[0].ssm[0].h, slot.den[0].ssm[0].h)  # the recurrent state moved on


def test_the_pool_handle_is_returned_not_changed(walk):
    """ProcessPool's RemoteState: each step and flush returns a new handle with the worker's counters."""
    from umsd_live.runtime.procpool import ProcessPool, RemoteState

    pool = ProcessPool(workers=1)
    try:
        st = first = pool.init_state("old")
        for i in range(40):
            before = snapshot(st)
            _, new = pool.step(walk.slice(i, i + 1), st)
            same(before, snapshot(st), f"the handle given at frame {i}")
            assert new is not st and (new.worker, new.sid) == (st.worker, st.sid)
            st = new
        assert (first.frames_in, first.frames_out) == (0, 0)
        assert st.frames_in == 40 and st.frames_out > 30 and st.frames_done > 15
        _, done = pool.flush(st)
        assert done.frames_out >= st.frames_out and st.frames_in == 40
        with pytest.raises(dataclasses.FrozenInstanceError):
            st.frames_in = 0
        assert isinstance(st, RemoteState)
        pool.close_state(done)
    finally:
        pool.close()
