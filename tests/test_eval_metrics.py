"""Evaluation metrics: FMD / KMD / Diversity against closed forms and brute-force twins;
foot skating, jerk and the seam jerk ratio on motion whose answer is known."""
import numpy as np
import pytest
import torch

from umsd_live.model.eval import metrics as M
from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.features import D_ROT, encode
from umsd_live.model.motion.skeleton import canonical_from_bvh

torch.set_num_threads(1)


def _white(x):
    """Sample mean 0 and sample covariance exactly I."""
    x = x - x.mean(0)
    return x @ np.linalg.inv(np.linalg.cholesky(np.cov(x, rowvar=False))).T


def test_frechet_matches_closed_form_in_1d_and_diagonal():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0, 1, (500, 1)), rng.normal(2, 3, (400, 1))
    want = (a.mean() - b.mean()) ** 2 + (a.std(ddof=1) - b.std(ddof=1)) ** 2
    assert M.frechet_distance(a, b) == pytest.approx(want, rel=1e-9)
    # diagonal covariances: ||mu_a - mu_b||^2 + sum (s_a - s_b)^2
    sa, sb, mu = np.array([1.0, 2.0, 3.0]), np.array([3.0, 2.0, 0.5]), np.array([1.0, -2.0, 0.5])
    a = _white(rng.normal(size=(300, 3))) * sa
    b = _white(rng.normal(size=(200, 3))) * sb + mu
    want = (mu ** 2).sum() + ((sa - sb) ** 2).sum()
    assert M.frechet_distance(a, b) == pytest.approx(want, rel=1e-9)


def test_frechet_zero_for_same_set_and_rotation_invariant():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(300, 8)) @ rng.normal(size=(8, 8))
    b = rng.normal(size=(200, 8)) + 0.5
    assert M.frechet_distance(a, a) == pytest.approx(0.0, abs=1e-8)
    q, _ = np.linalg.qr(rng.normal(size=(8, 8)))
    assert M.frechet_distance(a @ q, b @ q) == pytest.approx(M.frechet_distance(a, b), rel=1e-8)
    assert M.frechet_distance(a, b) > 1.0


def _kid_loop(a, b):
    d = a.shape[1]
    k = lambda x, y: (x @ y / d + 1.0) ** 3  # noqa: E731
    n, m = len(a), len(b)
    saa = sum(k(a[i], a[j]) for i in range(n) for j in range(n) if i != j) / (n * (n - 1))
    sbb = sum(k(b[i], b[j]) for i in range(m) for j in range(m) if i != j) / (m * (m - 1))
    sab = sum(k(a[i], b[j]) for i in range(n) for j in range(m)) / (n * m)
    return saa + sbb - 2 * sab


def test_kernel_distance_equals_loop_twin_and_separates():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(17, 5)), rng.normal(0.3, 1.0, size=(11, 5))
    assert M.kernel_distance(a, b) == pytest.approx(_kid_loop(a, b), rel=1e-10)
    same = M.kernel_distance(rng.normal(size=(400, 5)), rng.normal(size=(400, 5)))
    far = M.kernel_distance(rng.normal(size=(400, 5)), rng.normal(1.0, 1.0, size=(400, 5)))
    assert abs(same) < 0.05 < far


def test_diversity_all_pairs_and_sampled():
    rng = np.random.default_rng(3)
    f = rng.normal(size=(30, 4))
    want = np.mean([np.linalg.norm(f[i] - f[j]) for i in range(30) for j in range(i + 1, 30)])
    assert M.diversity(f) == pytest.approx(want, rel=1e-12)
    assert M.diversity(f, max_pairs=300, seed=0) == pytest.approx(want, rel=0.1)  # sampled estimate
    assert M.diversity(np.repeat(f[:1], 5, 0)) == 0.0  # exact: x - x is 0 in IEEE arithmetic
    with pytest.raises(ValueError, match="N >= 2"):
        M.diversity(f[:1])


def test_jerk_of_polynomials():
    fps = 30.0
    t = np.arange(40) / fps
    pos = np.zeros((40, 2, 3))
    pos[:, 0, 0] = 5 + 3 * t + 7 * t ** 2  # quadratic: no jerk
    assert M.mean_jerk(pos, fps) == pytest.approx(0.0, abs=1e-6)
    pos[:, 1, 1] = 50 * t ** 3  # cm: jerk = 300 cm/s^3 = 3 m/s^3 on one of two joints
    assert M.mean_jerk(pos, fps) == pytest.approx(1.5, rel=1e-6)
    assert M.mean_jerk(pos[:3], fps) == 0.0


def test_seam_jerk_ratio_sees_jumps_only_at_boundaries():
    fps = 30.0
    T = 160
    t = np.arange(T) / fps
    pos = np.zeros((T, 3, 3))
    pos[..., 1] = (20 * np.sin(2 * np.pi * 1.1 * t))[:, None] + np.arange(3)
    bounds = list(range(16, T, 16))
    smooth = M.seam_jerk_ratio(pos, bounds, fps)
    assert 0.8 < smooth < 1.25
    jumpy = pos.copy()
    for b in bounds:
        jumpy[b:, :, 0] += 1.0  # a 1 cm step at each window start
    assert M.seam_jerk_ratio(jumpy, bounds, fps) > 5.0
    # the same steps in the middle of windows are not seams: the ratio drops below 1
    assert M.seam_jerk_ratio(jumpy, [b + 8 for b in bounds if b + 8 < T], fps) < 1.0
    assert np.isnan(M.seam_jerk_ratio(pos, [], fps))


@pytest.fixture(scope="module")
def walk(bandai_d2):
    m = canonical_from_bvh(read_bvh(bandai_d2 / "dataset-2_walk_normal_008.bvh"))
    return m, encode(m)


def test_world_positions_heights_match_bvh(walk):
    m, f = walk
    pos = M.world_positions(f.vector())
    ref = m.positions()
    assert pos.shape == ref.shape
    np.testing.assert_allclose(pos[..., 1], ref[..., 1], atol=1e-3)  # heights: no start-pose dependence
    step = np.linalg.norm(np.diff(pos[:, 0, [0, 2]], axis=0), axis=-1)
    np.testing.assert_allclose(step, np.linalg.norm(np.diff(ref[:, 0, [0, 2]], axis=0), axis=-1), atol=1e-3)


def test_foot_skate_on_real_and_sliding_motion(walk):
    m, f = walk
    x = f.vector()
    real = M.foot_skate(M.world_positions(x), 30.0)
    assert 0.5 < real < 30.0  # a real walk plants its feet (some residual motion at contact)
    still = np.repeat(x[:1], 60, 0)
    still[:, D_ROT:D_ROT + 3] = 0.0  # one pose held, no root motion
    assert M.foot_skate(M.world_positions(still), 30.0) == pytest.approx(0.0, abs=1e-6)
    slide = still.copy()
    slide[:, D_ROT + 1] = 50.0 / 30.0  # the whole body glides forward at 50 cm/s, feet down
    assert M.foot_skate(M.world_positions(slide), 30.0) == pytest.approx(50.0, rel=1e-4)
    # gliding the real walk forward adds to the planted feet's speed
    glide = x.copy()
    glide[:, D_ROT + 1] += 50.0 / 30.0
    assert M.foot_skate(M.world_positions(glide), 30.0) > real + 25.0


# --------------------------------------------------------------------------------------- grounding

def _glide(x):
    """The first pose held, carried along the walk's own root track: feet translated with the root."""
    g = np.repeat(x[:1], len(x), 0)
    g[:, D_ROT:] = x[:, D_ROT:]
    return g


def test_body_frame_is_the_style_input(walk):
    from umsd_live.model.motion.features import style_positions

    m, f = walk
    want = style_positions(f)
    np.testing.assert_allclose(M.body_frame(m.positions()), want, atol=1e-4)
    np.testing.assert_allclose(M.body_frame(M.world_positions(f.vector())), want, atol=1e-4)


def test_planted_fraction_of_real_walks(bandai_d1, bandai_d2):
    """Real walks plant about half of their toe-frames on their own floor (the toe level is
    4.25 cm above y = 0 on this rig); a run fewer."""
    for path in (bandai_d2 / "dataset-2_walk_normal_008.bvh", bandai_d2 / "dataset-2_walk_elderly_008.bvh",
                 bandai_d1 / "dataset-1_walk_normal_001.bvh"):
        pos = canonical_from_bvh(read_bvh(path)).positions()
        assert 4.0 < M.toe_floor(pos) < 4.5
        assert 0.4 < M.planted_fraction(pos, 30.0) < 0.6, path.name
    run = canonical_from_bvh(read_bvh(bandai_d2 / "dataset-2_run_normal_008.bvh")).positions()
    assert 0.1 < M.planted_fraction(run, 30.0) < 0.3


def test_foot_stats_identity_glide_sink_and_slide(walk):
    m, f = walk
    x = f.vector()
    inp = M.world_positions(x)
    ident = M.pool_foot_stats([M.foot_stats(inp, inp, 30.0)], [True])
    assert ident["planted_ratio"] == ident["planted_ratio_loco"] == 1.0
    assert ident["jerk_ratio"] == 1.0 and ident["live_toe"] == 1.0 and ident["live_hand"] == 1.0
    assert ident["slide"] == ident["slide_in"]
    assert 1.0 < ident["slide_in"] < 6.0  # a real planted toe rolls a little
    assert -0.5 < ident["toe_min"] <= 0.0  # the 5th percentile floor: real toes dip a hair below it
    # the glide: feet translated with the root, pose frozen: nothing is planted, the feet slide
    # at walking speed where the performer's are planted, no toe or hand swing
    glide = M.pool_foot_stats([M.foot_stats(M.world_positions(_glide(x)), inp, 30.0)], [True])
    assert glide["planted_ratio"] < 0.05
    assert glide["slide"] > 80.0
    assert glide["live_toe"] < 0.5 and glide["live_hand"] < 0.15
    # a sunk output: every joint 5 cm lower
    sunk = inp - np.array([0.0, 5.0, 0.0])
    s = M.foot_stats(sunk, inp, 30.0)
    assert s.lowest_toe == pytest.approx(ident["toe_min"] - 5.0, abs=1e-9)
    assert s.planted_out == s.planted_in  # below the floor still counts as down
    # a floating one (8 cm up) is held to the input's floor: not planted
    assert M.foot_stats(inp + np.array([0.0, 8.0, 0.0]), inp, 30.0).planted_out == 0
    # a foot that slides 30 cm/s forward over the whole clip: the slide where the input is planted grows by ~30
    drift = inp.copy()
    drift[:, M.TOE_JOINTS, 2] += np.arange(len(inp))[:, None] * 30.0 / 30.0
    d = M.pool_foot_stats([M.foot_stats(drift, inp, 30.0)])
    assert d["slide"] > d["slide_in"] + 20.0
    assert d["planted_ratio"] < 0.5
    # off the input's timeline (another length): no slide numbers, the rest still pools
    short = M.pool_foot_stats([M.foot_stats(inp[:100], inp, 30.0)])
    assert short["slide"] is None and short["planted_ratio"] > 0


def test_posture_head_and_tilt(walk):
    m, _ = walk
    pos = m.positions()
    p = M.posture(pos)
    assert p["head_above_neck"] == 1.0 and p["tilt_p99"] < 15.0 and p["tilt_max"] >= p["tilt_p99"]
    # the whole body pitched 60 degrees forward about the Hips: the tilt grows by about 60
    a = np.radians(60.0)
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    hips = pos[:, :1]
    pitched = (pos - hips) @ rx.T + hips
    t = M.torso_tilt(pitched)
    assert 45.0 < np.median(t) < 75.0
    upside = (pos - hips) * np.array([1.0, -1.0, 1.0]) + hips
    assert M.head_above_neck_fraction(upside) == 0.0
    assert M.torso_tilt(upside).min() > 160.0


def test_hand_hold_and_leg_jump_excess_on_a_real_walk(bandai_d2):
    """hand_hold: 0 for the clip itself, free of the path and heading, the hands' shift when they
    move; leg_jump_excess: 0 or less when the output moves as the input does, the added jump
    where one knee is thrown 30 cm for a frame."""
    P = canonical_from_bvh(read_bvh(bandai_d2 / "dataset-2_walk_normal_008.bvh")).positions()
    assert M.hand_hold(P, P) == 0.0
    c, s = np.cos(0.7), np.sin(0.7)
    turned = P @ np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]]) + np.array([50.0, 0.0, -20.0])
    assert M.hand_hold(turned, P) < 1e-6  # the same motion walked elsewhere, facing elsewhere
    lifted = P.copy()
    lifted[:, M.HAND_JOINTS, 1] += 7.0
    assert M.hand_hold(lifted, P) == pytest.approx(7.0, abs=1e-6)
    assert M.leg_jump_excess(P, P, P).max() <= 1e-9
    jumped = P.copy()
    jumped[40, M.LEG_IK_JOINTS[0]] += np.array([30.0, 0.0, 0.0])  # the left knee, one frame
    ex = M.leg_jump_excess(jumped, P, P)
    assert ex.shape == (len(P) - 1,)
    assert ex[39] > 25.0 and ex[40] > 25.0  # into the jump and back out of it
    assert np.delete(ex, [39, 40]).max() <= 1e-9
