"""The pose the model sees (model/motion/condition.py) and the stream's indifference to how an
input writes its rotations: quaternion signs, joint rotations no training clip reaches, and
the rig a walk was recorded on."""
from __future__ import annotations

import numpy as np
import pytest

from umsd_live.model.motion import ground as gnd
from umsd_live.model.motion import quat_np as qn
from umsd_live.model.motion.condition import MARGIN_DEG, condition, condition_ref
from umsd_live.model.motion.reader import read_canonical
from umsd_live.model.motion.skeleton import JOINTS, NUM_JOINTS, Motion

from floats import assert_same_bits

HANDS = [JOINTS.index("Hand_L"), JOINTS.index("Hand_R")]


@pytest.fixture(scope="module")
def limits():
    lim = gnd.load_limits()
    assert lim is not None, "model/checkpoints/limits.json is committed"
    return lim


def _box_excess(rot: np.ndarray, lim) -> np.ndarray:
    """(N, J-1) how far (rad) each joint's log map lies outside the data's box (0 inside)."""
    r = gnd.qlog(qn.mul(qn.conj(lim.mean)[None, 1:], rot[:, 1:]))
    return np.maximum(r - lim.hi[None, 1:], lim.lo[None, 1:] - r).max(-1).clip(0)


def test_condition_leaves_real_motion_alone(bandai_d1, bandai_d2, limits):
    """The walks, runs and waves of both datasets: under 1 % of the joint rotations move, and
    those only onto the box's margin; the Hips and every joint inside come back bit for bit."""
    files = sorted(bandai_d1.glob("*walk*_00[12].bvh"))[:12] + sorted(bandai_d2.glob("*_001.bvh"))
    moved = total = 0
    for p in files:
        rot = read_canonical(p).rot
        out, n = condition(rot, limits)
        # 1e-9 rad either side of the margin: a joint on the boundary may go either way on
        # another CPU's arctan2; every other joint is decided, and an untouched one is copied bits
        excess = _box_excess(rot, limits)
        inside, outside = excess < np.radians(MARGIN_DEG) - 1e-9, excess > np.radians(MARGIN_DEG) + 1e-9
        assert_same_bits(out[:, 0], rot[:, 0], p.name)  # copies: the Hips and every joint inside
        assert_same_bits(out[:, 1:][inside], rot[:, 1:][inside], p.name)
        assert (out[:, 1:][outside] != rot[:, 1:][outside]).any(-1).all()
        assert int(outside.sum()) <= n <= int((~inside).sum())
        moved, total = moved + n, total + rot.shape[0] * (NUM_JOINTS - 1)
    assert moved / total < 0.01


def test_condition_brings_another_rigs_twisted_joints_into_the_box(other_skeletons, limits):
    """mt19's retargeted collars and knees carry its rig's axes (outside the data's box and its
    margin in most frames, where Bandai's are in under 1 %): conditioned, every joint is within
    the margin, the same rotation up to the part outside, and in the hemisphere it came in."""
    rot = read_canonical(other_skeletons / "mt19_walk_angry.bvh").rot
    out, n = condition(rot, limits)
    assert n > 0.1 * rot.shape[0] * (NUM_JOINTS - 1)
    collars = [JOINTS.index("Shoulder_L") - 1, JOINTS.index("Shoulder_R") - 1]
    assert (_box_excess(rot, limits)[:, collars] > np.radians(MARGIN_DEG)).mean() > 0.5
    assert _box_excess(out, limits).max() <= np.radians(MARGIN_DEG) + 1e-9
    assert ((out * rot).sum(-1) > 0).all()
    assert np.abs(np.linalg.norm(out, axis=-1) - 1).max() < 1e-12


@pytest.mark.parametrize("name", ["mt19_walk_angry.bvh", "mt19_run_fast.bvh", "mt19_walk_sad.bvh", "twisted"])
def test_condition_matches_its_reference_twin(other_skeletons, bandai_d2, limits, name):
    """The stream's float loop against the NumPy twin, frame by frame and as a whole clip, on
    another rig's captures and on a Bandai walk with its wrists twisted 90 deg (float32 in, as the
    stream feeds it): the same joints moved, the same rotations."""
    if name == "twisted":
        rot = read_canonical(bandai_d2 / "dataset-2_walk_normal_008.bvh").rot.copy()
        rot[:, HANDS] = qn.mul(rot[:, HANDS], np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]))
    else:
        rot = read_canonical(other_skeletons / name).rot
    rot = rot.astype(np.float32)
    ref, n_ref = condition_ref(rot, limits)
    fast, n = condition(rot, limits)
    # the counts may differ by a joint on the box's boundary (the two compute its log map
    # differently in the last bits), whose move is then below 1e-12 anyway
    assert n_ref > 0 and abs(n - n_ref) <= 2
    assert np.abs(np.asarray(fast, np.float64) - ref).max() < 1e-12
    by_frame = [condition(rot[i:i + 1], limits) for i in range(0, len(rot), 7)]
    assert abs(sum(k for _, k in by_frame) - int((ref[::7] != rot[::7].astype(np.float64)).any(-1).sum())) <= 2
    assert max(np.abs(np.asarray(o, np.float64) - ref[i * 7:i * 7 + 1]).max() for i, (o, _) in enumerate(by_frame)) < 1e-12


def _positions(m: Motion) -> np.ndarray:
    return m.positions()


@pytest.fixture(scope="module")
def walk(bandai_d2) -> Motion:
    m = read_canonical(bandai_d2 / "dataset-2_walk_normal_008.bvh")
    return Motion(m.rot[:240].copy(), m.root_pos[:240].copy(), m.fps)


def _styled(walk: Motion, rot: np.ndarray, condition_on: bool = True) -> np.ndarray:
    from umsd_live.runtime.stream import StreamSettings, Stylizer
    from umsd_live.runtime.stream_cli import stream_clip

    sty = Stylizer.from_checkpoint(settings=StreamSettings(condition=condition_on))
    return _positions(stream_clip(sty, sty.init_state(), Motion(rot, walk.root_pos, walk.fps)))


def test_stream_is_free_of_the_input_signs(walk):
    """The same walk with four joints' quaternions negated (as a retargeted rig or a VMC sender
    may write them) streams to the same motion."""
    flip = walk.rot.copy()
    flip[:, [JOINTS.index(n) for n in ("Neck", "Hand_L", "UpperLeg_R", "Foot_R")]] *= -1
    a, b = _styled(walk, walk.rot), _styled(walk, flip)
    assert np.abs(a - b).max() < 1e-3  # cm


def test_stream_is_free_of_the_input_quaternions_lengths(walk):
    """The same walk with every quaternion scaled (0.7 to 1.6, a sender that does not normalise)
    streams to the same motion: the stylizer normalises what it accepts."""
    scale = np.random.default_rng(2).uniform(0.7, 1.6, walk.rot.shape[:2] + (1,))
    a, b = _styled(walk, walk.rot), _styled(walk, walk.rot * scale)
    assert np.abs(a - b).max() < 1e-3  # cm


def test_stream_keeps_the_body_when_the_wrists_come_twisted(walk):
    """Both wrists turned 90 deg (a leaf joint: no joint position changes, but no training clip
    holds such a wrist): the styled body moves by under 3 cm on average from the untwisted
    walk's (the model fed the twist as it comes: 8.3 cm, up to 52 cm, the arms swung up)."""
    tw = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])
    rot = walk.rot.copy()
    rot[:, HANDS] = qn.mul(rot[:, HANDS], tw)
    body = [j for j in range(NUM_JOINTS) if j not in HANDS]
    a, b = _styled(walk, walk.rot)[:, body], _styled(walk, rot)[:, body]
    d = np.linalg.norm(a - b, axis=-1)  # (T, J-2) cm
    assert d.mean() < 3.0 and np.percentile(d, 99) < 10.0


@pytest.mark.parametrize("rig", ["cmu31", "vrm", "mt19"])
def test_a_walk_through_another_rig_streams_to_the_same_motion(bandai_d2, rig):
    """A Bandai walk retargeted onto another rig (other joint names, rest pose, local axes, bone
    lengths, and for mt19 no toes), then read back as a user's file would be: the styled body
    relative to its Hips matches the original walk's styled body within 0.5 cm on average."""
    from umsd_live.model.motion.bvh import read_bvh
    from umsd_live.model.retarget import retarget_bvh
    from umsd_live.model.retarget.api import any_to_canonical

    src = bandai_d2 / "dataset-2_walk_normal_008.bvh"
    m = read_bvh(src)
    other = any_to_canonical(retarget_bvh(m, rig).motion)
    walk = read_canonical(src)
    T = 150
    base = Motion(walk.rot[:T].copy(), walk.root_pos[:T].copy(), walk.fps)
    moved = Motion(other.rot[:T].copy(), other.root_pos[:T].copy(), other.fps)
    pa = _styled(base, base.rot)
    pb = _styled(moved, moved.rot)
    # relative to the Hips: the root path is scaled by the ratio of the rigs' leg lengths
    d = np.linalg.norm((pa - pa[:, :1]) - (pb - pb[:, :1]), axis=-1)
    assert d.mean() < 0.5, d.mean()


def test_the_stream_counts_the_joints_it_conditioned(other_skeletons, walk):
    """StreamState.conditioned (the server's `conditioned_share`), one frame a call as live:
    mt19's collars and knees count, Bandai's walk barely does."""
    from umsd_live.model.motion.frames import PoseFrames
    from umsd_live.runtime.stream import Stylizer

    sty = Stylizer.from_checkpoint()
    shares = {}
    for name, mo in (("mt19", read_canonical(other_skeletons / "mt19_walk_angry.bvh")), ("bandai", walk)):
        fr = PoseFrames(np.arange(mo.num_frames) / mo.fps, mo.rot.astype(np.float32), mo.root_pos.astype(np.float32))
        st = sty.init_state()
        for a in range(mo.num_frames):
            _, st = sty.step(fr.slice(a, a + 1), st)
        shares[name] = st.conditioned / (st.frames_done * (NUM_JOINTS - 1))
    assert shares["mt19"] > 0.1 and shares["bandai"] < 0.01
