"""The grounding stage's fast path (model/motion/ground_fast.py, scalar per frame) against its
NumPy reference twin (ground.ground_frames_ref) on real clips: the same poses, contacts and
state, to rounding (float64 both: 1e-9 on unit quaternions and on cm is far below anything a
frame shows, and far above the 1e-12 the two orders of operations differ by)."""
from __future__ import annotations

from dataclasses import FrozenInstanceError, fields

import numpy as np
import pytest

from umsd_live.model.motion import ground as G
from umsd_live.model.motion import quat_np as qn
from umsd_live.model.motion.ground_fast import ground_frames_fast

from floats import assert_same_bits

FPS = 30.0
TOL = 1e-9
CLIPS = ["dataset-2_walk_normal_008.bvh", "dataset-2_run_feminine_002.bvh", "dataset-2_walk-turn-left_elderly_003.bvh"]


def _styled(m, shift: int = 5, up: float = 3.0):
    """A styled stand-in the stage has work on: legs out of step with the body (a glide), the
    spine bent, the Hips `up` cm higher (reach: the hips must come down)."""
    from umsd_live.model.motion.skeleton import JOINTS

    rot = m.rot.astype(np.float64).copy()
    rot[:, 13:] = qn.slerp(rot[:, 13:], np.roll(rot[:, 13:], shift, axis=0), 0.5)
    bend = qn.normalize(np.array([1.0, 0.25, 0.0, 0.1]))
    sp = JOINTS.index("Spine")
    rot[:, sp] = qn.mul(np.broadcast_to(bend, rot[:, sp].shape), rot[:, sp])
    return rot, m.root_pos + np.array([0.0, up, 0.0])


def _same(a, b):
    ra, pa, ca, sa = a
    rb, pb, cb, sb = b
    assert np.abs(ra - rb).max() < TOL and np.abs(pa - pb).max() < TOL
    assert (ca == cb).all()
    for k in ("speed", "lock", "ramp", "stance"):
        assert np.abs(np.subtract(getattr(sa, k), getattr(sb, k))).max() < TOL, k
    assert sa.contact == sb.contact
    assert abs(sa.drop - sb.drop) < TOL and abs(sa.floor - sb.floor) < TOL and sa.prev_t == sb.prev_t


@pytest.mark.parametrize("name", CLIPS)
@pytest.mark.parametrize("settings", [None, G.GroundSettings(leg_style=0.5, foot_style=0.5, drop_reach=0.0,
                                                             pole_style=0.3, stance_style=0.5, stance_ahead=0.7,
                                                             floor_y=-0.5)],
                         ids=["default", "other"])
def test_fast_path_matches_the_reference_on_a_whole_clip(bandai_d2, name, settings):
    from umsd_live.model.motion.reader import read_canonical

    m = read_canonical(bandai_d2 / name)
    rot, root = _styled(m)
    t = np.arange(m.num_frames) / FPS
    st = G.init_state(settings)
    ref = G.ground_frames_ref(t, m.rot, m.root_pos, rot, root, st, settings)
    fast = ground_frames_fast(t, m.rot, m.root_pos, rot, root, st, settings)
    _same(ref, fast)
    # the stage did work here (so the match is not of two copies of the input): plants were
    # locked, the legs moved, the hips came down
    assert ref[2].any(0).all()
    assert np.abs(ref[0][:, 13:] - rot[:, 13:]).max() > 0.05 and (ref[1][:, 1] < root[:, 1] - 0.5).any()


@pytest.mark.parametrize("name", CLIPS[:2])
def test_fast_path_matches_the_reference_one_frame_per_call_with_body_limits(bandai_d2, name):
    """As `umsd live` calls it (one frame, the state carried) and with the body limits on
    (strength > 1); the reference fed the same way from its own state."""
    from umsd_live.model.motion.reader import read_canonical

    m = read_canonical(bandai_d2 / name)
    rot, root = _styled(m, shift=9, up=5.0)
    lim = G.load_limits()
    assert lim is not None
    t = np.arange(m.num_frames) / FPS
    st_r = st_f = G.init_state()
    for i in range(0, m.num_frames):
        sl = slice(i, i + 1)
        ref = G.ground_frames_ref(t[sl], m.rot[sl], m.root_pos[sl], rot[sl], root[sl], st_r, None, lim)
        fast = ground_frames_fast(t[sl], m.rot[sl], m.root_pos[sl], rot[sl], root[sl], st_f, None, lim)
        _same(ref, fast)
        st_r, st_f = ref[3], fast[3]
    # the fast path builds its state without the dataclass __init__ (ground_fast._state): still a
    # frozen GroundState with every field, equal to one built the usual way
    assert type(st_f) is G.GroundState and not hasattr(G.GroundState, "__post_init__")
    assert st_f == G.GroundState(**{f.name: getattr(st_f, f.name) for f in fields(G.GroundState)})
    with pytest.raises(FrozenInstanceError):
        st_f.floor = 0.0


def test_ground_frames_is_the_fast_path_and_disabled_returns_the_input(bandai_d2):
    from umsd_live.model.motion.reader import read_canonical

    m = read_canonical(bandai_d2 / CLIPS[0])
    rot, root = _styled(m)
    t = np.arange(40) / FPS
    a = G.ground_frames(t, m.rot[:40], m.root_pos[:40], rot[:40], root[:40], G.init_state())
    b = ground_frames_fast(t, m.rot[:40], m.root_pos[:40], rot[:40], root[:40], G.init_state())
    # exact: ground_frames is this fast path, the same code on the same inputs in one process
    assert_same_bits(a[0], b[0], "rotations")
    assert_same_bits(a[1], b[1], "root")
    off = G.GroundSettings(enabled=False)
    r, p, c, st = ground_frames_fast(t, m.rot[:40], m.root_pos[:40], rot[:40], root[:40], G.init_state(off), off)
    # exact: switched off, the stage returns the styled pose's own values (copied bits)
    assert_same_bits(r, rot[:40], "rotations")
    assert_same_bits(p, root[:40], "root")
    assert not c.any() and st.prev_t is None


def test_fast_body_limits_match_the_reference_where_every_branch_acts(bandai_d2):
    """Poses far past the data, so that each of apply_limits' three corrections acts, and the
    scalar limits (ground_fast._limits) agree with it: every joint's offset from the mean
    doubled and the whole body tipped 70 deg forward (joints clipped, the Hips turned back to the
    torso tilt); then, in a box open to any rotation, the neck bent 100 deg, the head below it (lifted)."""
    from umsd_live.model.motion.ground_fast import _limits
    from umsd_live.model.motion.reader import read_canonical
    from umsd_live.model.motion.skeleton import JOINTS

    lim = G.load_limits()
    m = read_canonical(bandai_d2 / "dataset-2_wave-both-hands_exhausted_001.bvh")
    rot = m.rot[::4].astype(np.float64)

    def about(deg, axis):
        h = np.radians(deg) / 2
        return np.broadcast_to(np.r_[np.cos(h), np.sin(h) * np.asarray(axis, np.float64)], (len(rot), 4))

    def both(pose, limits):
        ref = G.apply_limits(pose, rot, limits)
        poses = pose.tolist()
        outs = [list(p) for p in poses]  # _limits changes its list in place
        moved = [_limits(a, o, limits) for a, o in zip(rot, outs)]  # the input as the array rows it is given
        fast = np.array(outs)
        assert np.abs(ref - fast).max() < TOL
        # the joints it reports moved are exactly those it replaced (the only ones written back)
        for mv, q, p in zip(moved, outs, poses):
            assert sorted(set(mv)) == [j for j in range(len(q)) if q[j] is not p[j]]
        return ref

    wild = qn.mul(rot, qn.mul(qn.conj(lim.mean), rot))
    wild[:, 0] = qn.mul(about(70.0, (1, 0, 0)), rot[:, 0])
    ref = both(wild, lim)
    turned = np.abs(ref[:, 0] - wild[:, 0]).max(-1) > 1e-6
    clipped = np.abs(ref[:, 1:] - wild[:, 1:]).max(-1) > 1e-6
    assert turned.all() and clipped.sum() > len(rot)
    assert (G.torso_tilt(ref, None) <= lim.tilt_max + 1e-6).all()

    neck = JOINTS.index("Neck")
    open_box = G.BodyLimits(lim.mean, np.full_like(lim.lo, -4.0), np.full_like(lim.hi, 4.0), 180.0)
    bent = rot.copy()
    bent[:, neck] = qn.mul(about(100.0, (0, 0, 1)), rot[:, neck])  # the head below the neck
    ref = both(bent, open_box)
    lifted = np.abs(ref[:, neck] - bent[:, neck]).max(-1) > 1e-6
    # exact: the joints before the neck are not corrected here, so they are copied bits
    assert lifted.all()
    assert_same_bits(ref[:, :neck], bent[:, :neck], "joints before the neck")
    P = _world(ref)
    assert (P[:, JOINTS.index("Head"), 1] > P[:, neck, 1]).all()


def _world(rot):
    from umsd_live.model.motion.skeleton import Motion

    return Motion(rot, np.zeros((len(rot), 3)), FPS).positions()


def test_inner_box_lies_inside_each_joints_box_and_spares_most_log_maps():
    """ground_fast._inner_box: every rotation it accepts has its log map inside the data's box
    (the committed limits, rotations drawn about each joint's mean out to and past its box), and
    it accepts most of those inside the box but outside the inscribed ball (the hinges and toes)."""
    from umsd_live.model.motion.ground_fast import _lim_consts

    lim = G.load_limits()
    joints, _ = _lim_consts(lim)
    rng = np.random.default_rng(0)
    accepted = in_box = 0
    for j, mean, ball, lo, hi, (w_in, *LH) in joints:
        lo, hi, L, H = np.array(lo), np.array(hi), np.array(LH[:3]), np.array(LH[3:])
        r = rng.uniform(1.3 * np.minimum(lo, 0), 1.3 * np.maximum(hi, 0), (4000, 3))  # (n, 3) rad, about the mean
        q = qn.mul(np.array(mean)[None], G.qexp(r))  # (n, 4) unit
        p = qn.mul(qn.conj(np.array(mean))[None], q)
        p = np.where(p[:, :1] < 0, -p, p)
        inner = (p[:, 0] >= w_in) & (p[:, 1:] >= L).all(1) & (p[:, 1:] <= H).all(1)
        exact = G.qlog(p)
        inside = (exact >= lo).all(1) & (exact <= hi).all(1)
        assert not (inner & ~inside).any(), f"joint {j}: the inner box accepts a rotation outside the box"
        outside_ball = np.abs(p[:, 0]) <= ball
        accepted += int((inner & inside & outside_ball).sum())
        in_box += int((inside & outside_ball).sum())
    assert accepted > 0.5 * in_box, (accepted, in_box)
