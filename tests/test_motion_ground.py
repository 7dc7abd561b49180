"""The grounding stage (model/motion/ground.py) on real clips: contacts, IK, locks, floor, limits."""
from __future__ import annotations

import numpy as np
import pytest

from floats import same_bits
from umsd_live.model.motion import ground as G
from umsd_live.model.motion import quat_np as qn
from umsd_live.model.motion.contacts import foot_contacts
from umsd_live.model.motion.skeleton import OFFSETS, Motion

FPS = 30.0


def _clip(path):
    from umsd_live.model.motion.reader import read_canonical

    return read_canonical(path)


def _world(rot, root):
    return Motion(np.asarray(rot, np.float64), np.asarray(root, np.float64), FPS).positions()


@pytest.mark.parametrize("name", ["dataset-2_walk_normal_008.bvh", "dataset-2_run_feminine_002.bvh",
                                  "dataset-2_walk-turn-left_elderly_003.bvh"])
def test_contacts_match_labels_from_the_clips_own_foot_speeds(bandai_d2, name):
    """Causal contacts (one frame at a time, hysteresis) against the offline labels of
    model/motion/contacts.py (central-difference speeds over the whole clip)."""
    m = _clip(bandai_d2 / name)
    labels = foot_contacts(m.positions(), FPS)  # (T, 4)
    st, got = G.init_state(), []
    for i in range(m.num_frames):
        _, _, c, st = G.ground_frames(np.array([i / FPS]), m.rot[i:i + 1], m.root_pos[i:i + 1],
                                      m.rot[i:i + 1], m.root_pos[i:i + 1], st)
        got.append(c[0])
    agree = (np.array(got) == labels).mean(0)
    print(name, "agreement per foot joint", agree.round(3), "planted", labels.mean(0).round(2))
    assert (agree >= 0.88).all(), agree
    assert labels.any(0).all()  # every joint plants in these clips: the check is not vacuous


def test_ik_reaches_a_reachable_target_within_1mm_and_keeps_bone_lengths(bandai_d2):
    m = _clip(bandai_d2 / "dataset-2_walk_normal_008.bvh")
    rng = np.random.default_rng(0)
    rot, root = m.rot[::7].astype(np.float64), m.root_pos[::7].astype(np.float64)
    pos, wr = G.leg_fk(rot, root)  # (N, L, 4, 3)
    hip, knee, ankle, toe = (pos[:, :, i] for i in range(4))
    L = G._L1 + G._L2
    # targets anywhere below the hip within 40-90 % of the leg's length (inside the soft zone's start)
    d = rng.normal(size=hip.shape)
    d[..., 1] = -np.abs(d[..., 1]) - 0.5
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    target = hip + d * (L * rng.uniform(0.4, 0.9, hip.shape[:2]))[..., None]
    r1, r2 = G.two_bone_ik(hip, knee, ankle, target, np.broadcast_to(G._L1, hip.shape[:2]),
                           np.broadcast_to(G._L2, hip.shape[:2]), G.knee_pole(hip, knee, ankle, wr[:, :, 0]))
    thigh = qn.mul(r1, wr[:, :, 0])
    shin = qn.mul(r2, qn.mul(r1, wr[:, :, 1]))
    # apply as local rotations and run the skeleton's own FK: the ankle lands on the target
    out = rot.copy()
    for k, (hj, kj, _, _) in enumerate(G.LEGS):
        out[:, hj] = qn.mul(qn.conj(rot[:, 0]), thigh[:, k])
        out[:, kj] = qn.mul(qn.conj(thigh[:, k]), shin[:, k])
    P = _world(out, root)
    err = np.linalg.norm(P[:, [15, 19]] - target, axis=-1)
    print("IK error max (cm)", err.max())
    assert err.max() < 0.1  # 1 mm
    for a, b in ((13, 14), (14, 15), (17, 18), (18, 19)):  # FK on the fixed offsets: lengths by construction,
        np.testing.assert_allclose(np.linalg.norm(P[:, b] - P[:, a], axis=-1),  # checked on the solved pose
                                   np.linalg.norm(OFFSETS[b]), rtol=1e-9)


def test_soft_reach_never_straightens_the_leg():
    L = np.array(80.0)
    d = np.linspace(0, 120, 1001)
    r = G.soft_reach(d, L)
    assert (np.diff(r) >= 0).all() and (r < L).all()
    np.testing.assert_allclose(r[d <= G.SOFT * L], d[d <= G.SOFT * L])  # the identity below the soft zone
    assert L - G.soft_reach(L, L) < (1 - G.SOFT) * L / np.e + 1e-9


def test_whole_clip_equals_frame_by_frame(bandai_d2):
    """The stage's state carries everything: one call over the clip or one call per frame agree."""
    m = _clip(bandai_d2 / "dataset-2_walk_normal_008.bvh")
    rot = m.rot.copy()
    rot[:, 13:] = qn.slerp(rot[:, 13:], np.roll(rot[:, 13:], 5, axis=0), 0.5)  # legs out of step: a glide
    a, pa, ca = G.ground_motion(m.rot, m.root_pos, rot, m.root_pos, FPS)
    st, parts = G.init_state(), []
    t = np.arange(m.num_frames) / FPS
    for i in range(0, m.num_frames, 3):
        parts.append(G.ground_frames(t[i:i + 3], m.rot[i:i + 3], m.root_pos[i:i + 3], rot[i:i + 3], m.root_pos[i:i + 3], st))
        st = parts[-1][3]
    np.testing.assert_allclose(np.concatenate([p[0] for p in parts]), a, atol=1e-9)
    np.testing.assert_allclose(np.concatenate([p[1] for p in parts]), pa, atol=1e-9)
    assert (np.concatenate([p[2] for p in parts]) == ca).all()


def test_state_is_returned_not_changed(bandai_d2):
    m = _clip(bandai_d2 / "dataset-2_walk_normal_008.bvh")
    st = G.init_state()
    _, _, _, st1 = G.ground_frames(np.arange(20) / FPS, m.rot[:20], m.root_pos[:20], m.rot[:20], m.root_pos[:20], st)
    assert st.prev_t is None and not any(st.ramp) and st1.prev_t == pytest.approx(19 / FPS)
    # the state holds tuples (immutable): nothing the next call does can write into them
    assert all(isinstance(getattr(st1, k), tuple) for k in ("speed", "contact", "lock", "ramp", "stance"))
    assert all(isinstance(x, tuple) for x in st1.lock + st1.stance) and any(st1.contact)
    keep = tuple(np.array(getattr(st1, k)) for k in ("lock", "ramp", "speed", "stance"))
    G.ground_frames(np.arange(20, 40) / FPS, m.rot[20:40], m.root_pos[20:40], m.rot[20:40], m.root_pos[20:40], st1)
    for a, k in zip(keep, ("lock", "ramp", "speed", "stance")):
        assert same_bits(a, np.array(getattr(st1, k)))  # copied bits: the state is as it was returned


def test_floor_is_found_or_set_and_no_toe_goes_under_it(bandai_d2):
    m = _clip(bandai_d2 / "dataset-2_walk_normal_008.bvh")
    sunk = m.root_pos.copy()
    sunk[:, 1] -= 8.0  # a styled body 8 cm too low: its feet would go through the floor
    for up, settings in ((0.0, None), (25.0, G.GroundSettings(floor_y=25.0))):
        root_in, root_out = m.root_pos + [0, up, 0], sunk + [0, up, 0]
        r, p, c = G.ground_motion(m.rot, root_in, m.rot, root_out, FPS, settings)
        P = _world(r, p)
        assert P[:, [16, 20], 1].min() >= up + G.TOE_REST - 0.05
        assert P[:, [15, 19], 1].min() >= up + G.ANKLE_REST - 0.05
        assert c.any(0).all()
        # while the input's toe is planted, the output's is on the floor (no hovering)
        toe_planted = c[:, [1, 3]]
        assert np.abs(P[:, [16, 20], 1][toe_planted] - (up + G.TOE_REST)).max() < 3.0


def test_streamed_walk_keeps_each_plant_within_1cm(bandai_d2):
    """Through the real streaming path (the student, one frame per call, grounding on by default):
    a locked toe stays put on the ground plane once its lock is in (after blend_in_s), through
    every contact, at the performer's own toe height (which rises by up to release_height as
    the performer's heel and toe come off the floor before the contact ends)."""
    from umsd_live.model.motion.frames import PoseFrames
    from umsd_live.runtime.stream import Stylizer

    m = _clip(bandai_d2 / "dataset-2_walk_normal_008.bvh")
    T = 180
    fr = PoseFrames(np.arange(T) / FPS, m.rot[:T].astype(np.float32), m.root_pos[:T].astype(np.float32))
    sty = Stylizer.from_checkpoint()
    st = sty.init_state("old")
    outs = []
    for i in range(T):
        o, st = sty.step(fr.slice(i, i + 1), st)
        outs.append(o)
    out = PoseFrames.concat(outs)
    assert out.contacts is not None and len(out) == out.contacts.shape[0] > 150
    P = _world(out.rot, out.root_pos)
    P_in = m.positions()[:T]
    start = int(np.ceil(sty.settings.ground.blend_in_s * FPS)) + 1
    n_seg, worst, worst_y = 0, 0.0, 0.0
    for k, j in ((1, 16), (3, 20)):
        c = out.contacts[:, k]
        edges = np.flatnonzero(np.diff(np.r_[0, c.astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a <= start + 2:
                continue
            seg = P[a + start:b, j]
            worst = max(worst, float(np.linalg.norm((seg - seg[0])[:, [0, 2]], axis=-1).max()))
            worst_y = max(worst_y, float(np.abs(seg[:, 1] - P_in[a + start:b, j, 1]).max()))
            n_seg += 1
    print(f"{n_seg} toe contacts, largest ground-plane movement inside one {worst:.3f} cm, "
          f"largest height off the performer's {worst_y:.3f} cm")
    assert n_seg >= 6 and worst < 1.0 and worst_y < 1.0


def test_knee_hinge_is_the_datas_bent_knee_direction(data_dir):
    """KNEE_HINGE recomputed: the mean direction, in the thigh's world frame, of the knee's offset
    from the hip-ankle line over bent knees (over 8 cm), on every sixth training clip."""
    from umsd_live.model.motion.dataset import parse_name, split_of

    files = sorted((data_dir / "bandai").glob("dataset-*/*.bvh"))
    got = {0: [], 1: []}
    for f in files[::6]:
        d, c, s, _, t = parse_name(f.name)
        if split_of(d, c, s, t) != "train":
            continue
        m = _clip(f)
        pos, wr = G.leg_fk(m.rot, m.root_pos)
        h, k, a = pos[:, :, 0], pos[:, :, 1], pos[:, :, 2]
        u = (a - h) / np.linalg.norm(a - h, axis=-1, keepdims=True)
        off = (k - h) - ((k - h) * u).sum(-1, keepdims=True) * u
        n = np.linalg.norm(off, axis=-1)
        for L in (0, 1):
            bent = n[:, L] > 8.0
            got[L].append(qn.rotate(qn.conj(wr[bent, L, 0]), off[bent, L] / n[bent, L][:, None]))
    for L in (0, 1):
        v = np.concatenate(got[L])
        mean = v.mean(0)
        assert len(v) > 5000 and np.linalg.norm(mean) > 0.95  # concentrated: a hinge
        ang = np.degrees(np.arccos(np.clip(mean / np.linalg.norm(mean) @ G.KNEE_HINGE[L], -1, 1)))
        assert ang < 2.0, (L, ang)


def test_a_kick_streamed_through_the_ik_keeps_its_knees(bandai_d1):
    """A kick (the leg raised straight to 80-110 cm) through the student with grounding, against
    the same without it and the input: no leg joint jumps more than 15 cm a frame past what both
    do at that frame. The knee's side came from the styled leg alone, and where the model had
    put that foot back on the floor, the IK swung the rebuilt knee round the raised leg: 40 cm
    in one frame, 14 frames of the clip over 10 cm (5 after the hinge and the agreement, at most
    11.9 cm). With the stage-6 student the old IK still jumps 23.8 cm (3 frames), the new 8.3 (0)."""
    from umsd_live.model.eval.metrics import TOE_JOINTS, leg_jump_excess
    from umsd_live.model.motion.ground import GroundSettings
    from umsd_live.runtime.stream import StreamSettings, Stylizer
    from umsd_live.runtime.stream_cli import stream_clip

    m = _clip(bandai_d1 / "dataset-1_kick_normal_001.bvh")
    P = {}
    for on in (True, False):
        sty = Stylizer.from_checkpoint(settings=StreamSettings(ground=GroundSettings(enabled=on)))
        P[on] = stream_clip(sty, sty.init_state("normal"), m).positions()[:m.num_frames]
    past = leg_jump_excess(P[True], m.positions(), P[False])  # (T - 1,) cm a frame
    print(f"worst leg joint step past the input's and the raw output's: {past.max():.1f} cm; "
          f"frames over 10 cm: {int((past > 10).sum())}")
    assert m.positions()[:, TOE_JOINTS[1], 1].max() > 80  # the clip does kick
    assert past.max() < 15.0


def test_strength_two_stays_inside_the_body_limits(bandai_d2):
    from umsd_live.model.motion.frames import PoseFrames
    from umsd_live.runtime.stream import Stylizer

    m = _clip(bandai_d2 / "dataset-2_walk_normal_008.bvh")
    T = 120
    fr = PoseFrames(np.arange(T) / FPS, m.rot[:T].astype(np.float32), m.root_pos[:T].astype(np.float32))
    sty = Stylizer.from_checkpoint()
    assert sty.limits is not None  # model/checkpoints/limits.json, fitted on the training clips
    planted_in = _planted(_world(fr.rot, fr.root_pos))
    for style in sty.styles:
        st = sty.init_state(style, strength=2.0)
        outs = []
        for i in range(0, T, 4):
            o, st = sty.step(fr.slice(i, i + 4), st)
            outs.append(o)
        out = PoseFrames.concat(outs)
        P = _world(out.rot, out.root_pos)
        tilt = G.torso_tilt(out.rot.astype(np.float64), None)
        ratio = _planted(P) / planted_in
        print(f"{style}: tilt max {tilt.max():.1f} deg, planted ratio {ratio:.2f}")
        assert (P[:, 4, 1] > P[:, 3, 1]).all(), style  # head above neck in every frame
        assert tilt.max() <= sty.limits.tilt_max + 0.5, style
        assert ratio >= 0.5, style


def _planted(P):
    toe = P[:, [16, 20]]
    v = np.hypot(*np.gradient(toe[..., [0, 2]], axis=0).transpose(2, 0, 1)) * FPS
    return float(((v < 20) & (toe[..., 1] < np.percentile(toe[..., 1], 5) + 2.5)).any(1).mean())


def test_apply_limits_never_clips_the_performers_own_pose(bandai_d2):
    lim = G.load_limits()
    m = _clip(bandai_d2 / "dataset-2_wave-both-hands_exhausted_001.bvh")
    rot = m.rot.astype(np.float64)
    out = G.apply_limits(rot, rot, lim)
    np.testing.assert_allclose(np.abs((out * rot).sum(-1)), 1.0, atol=1e-9)
    # a pose pushed far past the data (every joint's offset doubled twice) comes back inside
    wild = qn.mul(qn.mul(rot, qn.mul(qn.conj(lim.mean), rot)), qn.mul(qn.conj(lim.mean), rot))
    wild[:, 0] = rot[:, 0]
    got = G.apply_limits(wild, rot, lim)
    r = G.qlog(qn.mul(qn.conj(lim.mean)[None, 1:], got[:, 1:]))
    r_in = G.qlog(qn.mul(qn.conj(lim.mean)[None, 1:], rot[:, 1:]))
    assert (r >= np.minimum(lim.lo[1:], r_in) - 1e-6).all() and (r <= np.maximum(lim.hi[1:], r_in) + 1e-6).all()


def test_bad_settings_are_refused():
    for kw in ({"contact_height": -1.0}, {"release_speed": 1.0}, {"blend_in_s": float("nan")}, {"floor_y": "low"}):
        with pytest.raises(ValueError, match="ground setting"):
            G.GroundSettings(**kw)
