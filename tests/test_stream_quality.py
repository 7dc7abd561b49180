"""The committed streaming student on real validation clips: seams, style switches, batching.

These use the checkpoint the runtime ships (model/checkpoints/student.pt), through the real
streaming path (Stylizer.step one frame at a time).
"""
import numpy as np
import pytest
import torch

from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion.skeleton import Motion, canonical_from_bvh
from umsd_live.runtime.stream import StreamSettings, Stylizer, student_checkpoint_path

pytestmark = pytest.mark.skipif(not student_checkpoint_path().is_file(),
                                reason="no committed student checkpoint (model/checkpoints/student.pt)")

# validation clips (take 008 of dataset-2 is held out by the dataset split)
VAL_CLIPS = ["dataset-2_walk_normal_008.bvh", "dataset-2_run_active_008.bvh",
             "dataset-2_walk-turn-left_masculine_008.bvh"]


def _frames(path, n=None):
    c = canonical_from_bvh(read_bvh(path))
    n = n or c.num_frames
    return PoseFrames(np.arange(n) / 30.0, c.rot[:n].astype(np.float32), c.root_pos[:n].astype(np.float32))


def _run(sty, frames, st, switch_at=None, switch_to=None):
    outs = []
    for a in range(len(frames)):
        if switch_at is not None and a == switch_at:
            st = sty.set_style(st, switch_to)
        o, st = sty.step(frames.slice(a, a + 1), st)
        outs.append(o)
    outs.append(sty.flush(st)[0])
    return PoseFrames.concat(outs)


def _world(frames: PoseFrames) -> np.ndarray:
    return Motion(frames.rot.astype(np.float64), frames.root_pos.astype(np.float64), 30.0).positions()


def test_default_stream_is_as_smooth_as_its_input(bandai_d2):
    """At the default hop of 1 every frame is a window boundary, so seams show up as jerk of the
    whole output: it must stay within 1.5x the input's own jerk on validation clips."""
    from umsd_live.model.eval.metrics import mean_jerk

    sty = Stylizer.from_checkpoint()
    ratios = []
    for name in VAL_CLIPS:
        fr = _frames(bandai_d2 / name)
        out = _run(sty, fr, sty.init_state("old"))
        assert len(out) == len(fr)
        r = mean_jerk(_world(out), 30.0) / mean_jerk(_world(fr), 30.0)
        print(f"jerk output/input {name}: {r:.3f}")
        ratios.append(r)
    assert max(ratios) <= 1.5, ratios


def test_window_seams_at_hop_4(bandai_d2):
    """Issue #4's seam check where windows have an inside: hop 4 (lookahead 2), streamed frame by
    frame; mean jerk on the samples that straddle a window boundary within 15% of the rest
    (model/eval/metrics.seam_jerk_ratio, the metric `umsd eval --mode stream` reports)."""
    from umsd_live.model.eval.metrics import seam_jerk_ratio

    sty = Stylizer.from_checkpoint(settings=StreamSettings(hop=4, lookahead=2))
    ratios = []
    for name in VAL_CLIPS:
        fr = _frames(bandai_d2 / name)
        pos = _world(_run(sty, fr, sty.init_state("old")))
        ratios.append(seam_jerk_ratio(pos, list(range(4, len(fr), 4)), 30.0))  # 30 fps in: grid = input
        print(f"seam jerk ratio hop 4 {name}: {ratios[-1]:.3f}")
    assert max(ratios) <= 1.15, ratios


def test_style_switch_has_no_jump(motion_dataset, bandai_d2):
    # the data's 99th percentile of per-frame joint speed (cm/s), over the training clips
    from umsd_live.model.motion.contacts import joint_speed
    from umsd_live.model.motion.features import decode

    speeds = []
    for i in motion_dataset.indices("train")[::6]:
        pos = decode(motion_dataset.features[i]).positions()
        speeds.append(joint_speed(pos, 30.0).ravel())
    p99 = float(np.percentile(np.concatenate(speeds), 99))
    sty = Stylizer.from_checkpoint()
    fr = _frames(bandai_d2 / "dataset-2_walk_normal_008.bvh")
    out = _run(sty, fr, sty.init_state("old"), switch_at=60, switch_to="feminine")
    pos = _world(out)
    step = np.linalg.norm(pos[1:] - pos[:-1], axis=-1) * 30.0  # (T-1, J) cm/s
    # the grounded feet follow the performer's plants and the style's stance and swing, so a
    # style alone may move a toe faster than the input does (feminine's swing peaks above it
    # on this clip). A jump is the switch adding speed: no frame of the switched run, across
    # the switch or anywhere, moves faster than the input, the data's p99 or either style
    # streamed alone does
    src = _world(fr)
    own = float((np.linalg.norm(src[1:] - src[:-1], axis=-1) * 30.0).max())
    alone = []
    for name in ("old", "feminine"):
        p = _world(_run(sty, fr, sty.init_state(name)))
        alone.append(float((np.linalg.norm(p[1:] - p[:-1], axis=-1) * 30.0).max()))
    print(f"max joint speed across the switch {step[50:100].max():.1f} cm/s, whole run {step.max():.1f}, "
          f"data p99 {p99:.1f}, input max {own:.1f}, styles alone {alone[0]:.1f} / {alone[1]:.1f} cm/s")
    bound = max(p99, own, *alone) * (1 + 1e-4)
    assert step[50:100].max() <= bound and step.max() <= bound
    # and the style really changed: the switch is not a no-op
    base = _run(sty, fr, sty.init_state("old"))
    assert np.abs(_world(base)[90:] - pos[90:]).mean() > 0.5


def test_style_bank_and_strength(bandai_d2):
    sty = Stylizer.from_checkpoint()
    assert {"old", "normal", "proud", "angry", "tired"} <= set(sty.styles)
    fr = _frames(bandai_d2 / "dataset-2_walk_normal_008.bvh", 90)
    full = _world(_run(sty, fr, sty.init_state("old", strength=1.0)))
    half = _world(_run(sty, fr, sty.init_state("old", strength=0.5)))
    zero = _world(_run(sty, fr, sty.init_state("old", strength=0.0)))
    src = _world(fr)
    d_full, d_half, d_zero = (np.abs(x - src).mean() for x in (full, half, zero))
    assert d_zero < 1e-3 and d_zero < d_half < d_full


def test_a_punch_restyled_as_its_own_style_keeps_its_guard(bandai_d1):
    """Restyling a normal take as `normal` asks for the take back. The validation punch (a guard
    held up, strikes thrown) through the committed student: its hands stay within 22 cm of the
    performer's on average, in the body frame. The stage-5 student, which had seen punches in
    about 1 identity window in 3000 (the six single-take contents together: 1 in 500), dropped
    the guard: 40.0 cm, elbows unbent by 75-89 deg (benchmarks/content_hold_probe.py; stage 6:
    14.0)."""
    from umsd_live.model.eval.metrics import hand_hold
    from umsd_live.runtime.stream_cli import stream_clip

    m = canonical_from_bvh(read_bvh(bandai_d1 / "dataset-1_punch_normal_002.bvh"))
    sty = Stylizer.from_checkpoint()
    out = stream_clip(sty, sty.init_state("normal"), m)
    d = hand_hold(out.positions(), m.positions())
    print(f"hands from the performer's: mean {d:.1f} cm")
    assert d < 22.0
