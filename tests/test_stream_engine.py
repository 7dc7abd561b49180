"""Streaming engine and stylizer on tiny random models: golden equality, batching, strength,
bad-input isolation. (Quality checks on the trained student are in test_stream_quality.py.)"""
import numpy as np
import pytest
import torch

from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion.resample import resample_motion
from umsd_live.model.motion.skeleton import canonical_from_bvh
from umsd_live.model.net.config import UMSDConfig
from umsd_live.model.net.denoiser import UMSDNet
from umsd_live.model.net.losses import Normalizer
from umsd_live.runtime.engine import EngineState, WindowEngine, default_timesteps, frame_noise, reference_clip
from umsd_live.runtime.stream import StreamInputError, StreamSettings, Stylizer

from floats import assert_same_bits


@pytest.fixture(scope="module")
def tiny():
    torch.manual_seed(0)
    return UMSDNet(UMSDConfig(d_model=32, d_state=8, d_time=16, n_heads=4)).eval()


@pytest.fixture(scope="module")
def stats():
    g = torch.Generator().manual_seed(1)
    return Normalizer(torch.randn(88, generator=g) * 0.1, torch.rand(88, generator=g) + 0.5,
                      torch.randn(63, generator=g) * 10, torch.rand(63, generator=g) * 20 + 5)


@pytest.fixture(scope="module")
def walk60(data_dir):
    c = canonical_from_bvh(read_bvh(data_dir / "bandai/dataset-1/dataset-1_walk_normal_001.bvh"))
    c = resample_motion(c, 60)
    n = 150
    return PoseFrames(np.arange(n) / 60.0, c.rot[:n].astype(np.float32), c.root_pos[:n].astype(np.float32))


def _stream_features(model, content, cache, ts, hop, L, seed, sizes, fast=True):
    eng = WindowEngine(model, ts, hop, L, fast=fast)
    st = EngineState(seed=seed, slots=[eng.new_slot("s", cache)])
    outs, i, k = [], 0, 0
    while i < content.shape[0]:
        n = sizes[k % len(sizes)]
        k += 1
        st = eng.push(st, content[i:i + n])
        i += n
        (x0,), (st,) = eng.run([st])
        outs.append(x0)
    outs.append(eng.run([st], final=True)[0][0])
    return torch.cat(outs)


@pytest.mark.parametrize("fast", [False, True], ids=["step_window", "fast"])
@pytest.mark.parametrize("hop,lookahead,steps", [(1, 0, 1), (1, 1, 2), (4, 0, 2), (5, 3, 2), (3, 2, 4), (8, 8, 2)])
def test_golden_window_by_window_equals_whole_clip(tiny, hop, lookahead, steps, fast):
    torch.manual_seed(hop * 10 + lookahead)
    T = 41
    content = torch.randn(T, 88)
    cache = tiny.encode_style(torch.randn(1, 23, 63))
    ts = default_timesteps(steps)
    ref = reference_clip(tiny, content, cache, ts, hop, lookahead, seed=5)
    got = _stream_features(tiny, content, cache, ts, hop, lookahead, 5, sizes=[1, 3, 7, 2], fast=fast)
    assert got.shape == ref.shape == (T, 88)
    assert (got - ref).abs().max().item() < 1e-4


@pytest.mark.parametrize("sizes", [[1], [3, 7, 2], [50]])
def test_streaming_encoder_equals_whole_clip_encode(data_dir, sizes):
    from umsd_live.model.motion.features import encode
    from umsd_live.model.motion.skeleton import heading_angle
    from umsd_live.runtime.stream_io import EncoderState, encode_frames

    c = canonical_from_bvh(read_bvh(data_dir / "bandai/dataset-2/dataset-2_walk-turn-left_normal_001.bvh"))
    fr = PoseFrames(np.arange(c.num_frames) / 30.0, c.rot.astype(np.float32), c.root_pos.astype(np.float32))
    ref = encode(c).vector()
    st, parts, yaws, i, k = EncoderState(), [], [], 0, 0
    while i < len(fr):
        n = sizes[k % len(sizes)]
        f, y, st = encode_frames(fr.slice(i, i + n), st)
        parts.append(f)
        yaws.append(y)
        i, k = i + n, k + 1
    got = np.concatenate(parts)
    assert got.shape == ref.shape
    assert np.abs(got[1:] - ref[1:]).max() < 1e-4  # float32 input frames
    assert np.abs(got[0, :84] - ref[0, :84]).max() < 1e-4
    assert np.all(got[0, 84:87] == 0)  # the first frame has no predecessor: no velocity, no yaw rate
    yaw_ref = heading_angle(torch.from_numpy(c.rot[:, 0].astype(np.float32)).double()).numpy()
    assert np.abs(np.concatenate(yaws) - yaw_ref).max() < 1e-6


def test_noise_is_a_function_of_frame_index():
    a = frame_noise(3, 0, 10, 88)
    b = torch.cat([frame_noise(3, 0, 4, 88), frame_noise(3, 4, 6, 88)])
    # same bits: each frame's row is one randn(88) from a generator seeded by (seed, frame), so
    # any split of the frames redraws the very same numbers (no arithmetic on them)
    assert_same_bits(a, b)
    assert (frame_noise(3, 0, 4, 88) - frame_noise(4, 0, 4, 88)).abs().min() > 0  # another seed: other numbers


def test_batched_streams_equal_separate_streams(tiny):
    torch.manual_seed(2)
    ts = default_timesteps(2)
    eng = WindowEngine(tiny, ts, 4, 2)
    contents = [torch.randn(30, 88) for _ in range(3)]
    caches = [tiny.encode_style(torch.randn(1, s, 63)) for s in (10, 17, 25)]  # different lengths: padded
    sep = []
    for i in range(3):
        st = EngineState(seed=i, slots=[eng.new_slot("s", caches[i])])
        st = eng.push(st, contents[i])
        (a,), (st,) = eng.run([st])
        sep.append(torch.cat([a, eng.run([st], final=True)[0][0]]))
    sts = [EngineState(seed=i, slots=[eng.new_slot("s", caches[i])]) for i in range(3)]
    sts = [eng.push(st, c) for st, c in zip(sts, contents)]
    batched, sts = eng.run(sts)
    rest, _ = eng.run(sts, final=True)
    for i in range(3):
        got = torch.cat([batched[i], rest[i]])
        assert (got - sep[i]).abs().max().item() < 1e-5


def test_strength_zero_returns_input(tiny, stats, walk60):
    sty = Stylizer(tiny, stats, {"a": torch.randn(20, 63) * 10}, settings=StreamSettings(hop=2, lookahead=1))
    st = sty.init_state(strength=0.0)
    outs = []
    for a in range(0, len(walk60), 3):
        o, st = sty.step(walk60.slice(a, a + 3), st)
        outs.append(o)
    outs.append(sty.flush(st)[0])
    out = PoseFrames.concat(outs)
    assert len(out) == len(walk60)
    np.testing.assert_allclose(out.t, walk60.t)
    # offsets are identity at strength 0: the input comes back (up to float32 rounding)
    dots = np.abs((out.rot * walk60.rot).sum(-1))
    assert dots.min() > 1 - 1e-5
    assert np.abs(out.root_pos - walk60.root_pos).max() < 1e-3


def test_output_leaves_at_input_timestamps_and_moves(tiny, stats, walk60):
    sty = Stylizer(tiny, stats, {"a": torch.randn(20, 63) * 10}, settings=StreamSettings(hop=3, lookahead=2))
    st = sty.init_state()
    outs = []
    for a in range(0, len(walk60), 5):
        o, st = sty.step(walk60.slice(a, a + 5), st)
        outs.append(o)
    outs.append(sty.flush(st)[0])
    out = PoseFrames.concat(outs)
    np.testing.assert_allclose(out.t, walk60.t)
    assert np.abs(out.rot - walk60.rot).max() > 1e-3  # a random model does change the pose


def test_bad_stream_does_not_touch_others(tiny, stats, walk60):
    sty = Stylizer(tiny, stats, {"a": torch.randn(20, 63) * 10}, settings=StreamSettings(hop=2, lookahead=0))
    good_a, good_b, bad = sty.init_state(seed=1), sty.init_state(seed=1), sty.init_state(seed=2)
    ref = sty.init_state(seed=1)
    chunk = walk60.slice(0, 10)
    broken = PoseFrames(chunk.t.copy(), chunk.rot.copy(), chunk.root_pos.copy())
    broken.rot[4, 3, 0] = np.nan
    res = sty.step_many([(chunk, good_a), (broken, bad), (chunk, good_b)])
    assert isinstance(res[1], StreamInputError) and "frame 4" in str(res[1]) and "NaN" in str(res[1])
    alone, _ = sty.step(chunk, ref)
    for r in (res[0], res[2]):
        assert np.abs(r[0].rot - alone.rot).max() < 1e-5
    assert bad.frames_in == 0 and bad.rejected == 0  # the given state is not changed
    bad = res[1].state  # the rejection carries the stream's new state, the rejection counted
    assert bad.frames_in == 0 and bad.rejected == 1
    # the bad stream recovers with good frames afterwards
    out, _ = sty.step(chunk, bad)
    assert len(out) > 0


def test_controls_validate(tiny, stats):
    sty = Stylizer(tiny, stats, {"a": torch.randn(20, 63), "b": torch.randn(12, 63)})
    st = sty.init_state()
    for bad in (-0.1, float("nan"), "1", 99):
        with pytest.raises(ValueError):
            sty.set_strength(st, bad)
    with pytest.raises(ValueError, match="unknown style"):
        sty.set_style(st, "nope")
    with pytest.raises(ValueError):
        sty.blend(st, "a", "b", 1.5)
    st = sty.blend(st, "a", "b", 0.25)
    assert [s.weight for s in st.engine.slots] == [0.75, 0.25]
    st = sty.set_style(st, "b", crossfade_s=0.1)
    assert st.engine.slots[-1].name == "b" and st.engine.slots[-1].weight == 0.0
