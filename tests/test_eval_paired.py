"""The paired measure (model/eval/paired.py): DTW against its loop twin, alignment of a known
warp, and the measure's anchors on real dataset-2 takes (identity 1.0, a second real take of
the style well below 1, a still pose well above 1)."""
import numpy as np
import pytest
import torch

from umsd_live.model.eval import metrics as M
from umsd_live.model.eval import paired as P
from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.skeleton import canonical_from_bvh

torch.set_num_threads(1)


@pytest.mark.parametrize("T,S,band", [(1, 1, 0.2), (1, 6, 0.2), (6, 1, 0.2), (7, 7, 0.2), (9, 23, 0.2),
                                      (30, 12, 0.1), (40, 41, 1.0), (25, 60, 0.05)])
def test_dtw_matches_loop_twin(T, S, band):
    rng = np.random.default_rng(T * 100 + S)
    cost = rng.random((T, S))
    total, path = P.dtw(cost, band)
    want, want_path = P.dtw_ref(cost, band)
    assert total == pytest.approx(want, rel=1e-12)
    assert path.dtype.kind == want_path.dtype.kind == "i" and (path == want_path).all()  # integer index pairs
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (T - 1, S - 1)
    steps = np.diff(path, axis=0)
    assert ((steps >= 0) & (steps <= 1)).all() and (steps.sum(1) >= 1).all()  # monotone, unit steps
    assert P.band_mask(T, S, band)[path[:, 0], path[:, 1]].all()
    assert total == pytest.approx(cost[path[:, 0], path[:, 1]].sum(), rel=1e-12)


def _pos(d2, content, style, take):
    return canonical_from_bvh(read_bvh(d2 / f"dataset-2_{content}_{style}_{take:03d}.bvh")).positions()


def test_alignment_undoes_a_known_warp(bandai_d2):
    """A take replayed slower in its middle aligns back onto itself."""
    inp = _pos(bandai_d2, "walk", "normal", 8)
    T = len(inp)
    u = np.linspace(0, 1, int(T * 1.4))
    src = np.round((T - 1) * (u + 0.15 * np.sin(np.pi * u) ** 2 * np.sin(2 * np.pi * u))).astype(int)
    assert (np.diff(src) >= 0).all()
    warped = inp[np.clip(src, 0, T - 1)]
    aligned = P.align_to(inp, warped, 30.0)
    assert P.pose_error(aligned, M.body_frame(inp)) < 0.002  # body heights: under 3 mm
    assert P.paired_ratio(M.body_frame(inp), M.body_frame(inp), aligned)[0] == 1.0


def test_paired_anchors_on_real_takes(bandai_d2):
    """Identity is exactly 1; a second real take of the target style is well below 1 (about
    0.6); a still pose well above 1 on locomotion."""
    second, still = [], []
    for content in ("walk", "run", "walk-turn-right"):
        inp = _pos(bandai_d2, content, "normal", 8)
        for style in ("elderly", "feminine", "masculine"):
            target = P.align_to(inp, _pos(bandai_d2, content, style, 8), 30.0)
            body = M.body_frame(inp)
            assert P.paired_ratio(body, body, target)[0] == 1.0
            take2 = P.align_to(inp, _pos(bandai_d2, content, style, 3), 30.0)
            second.append(P.paired_ratio(take2, body, target)[0])
            still.append(P.paired_ratio(np.repeat(body[:1], len(body), 0), body, target)[0])
    print(f"second take {np.round(second, 2)}, still {np.round(still, 2)}")
    assert np.mean(second) < 0.8 and max(second) < 1.1
    assert np.mean(still) > 1.5 and min(still) > 1.1


def test_paired_cases_are_balanced_and_well_formed(motion_dataset):
    ds = motion_dataset
    cases = P.make_paired_cases(ds, 24, seed=0)
    assert cases == P.make_paired_cases(ds, 24, seed=0) and len(cases) == 24
    styles = [ds.clips[c.target].style for c in cases]
    assert sorted(set(styles)) == ["active", "childish", "feminine", "masculine", "old", "tired"]  # dataset-2's six
    assert all(styles.count(s) == 4 for s in set(styles))
    for c in cases:
        ci, ti, si = ds.clips[c.content], ds.clips[c.target], ds.clips[c.style]
        assert ci.dataset == ti.dataset == "dataset-2" and ci.style == "normal" and ci.split == "val"
        assert ti.content == ci.content and ti.split == "val"
        assert si.style == ti.style and si.split == "val" and si.content != ci.content
        s2 = ds.clips[c.second]
        assert (s2.content, s2.style) == (ti.content, ti.style) and c.second != c.target
    assert len(P.make_paired_cases(ds, 1000)) == 60  # 10 contents x 6 styles
    assert P.make_paired_cases(ds, 0) == []


def test_paired_set_scores_rows(motion_dataset):
    ds = motion_dataset
    cases = P.make_paired_cases(ds, 6, seed=1)
    ps = P.PairedSet(cases, ds, 30.0)
    ident = ps.score(list(ps.in_pos))
    assert ident["paired"] == 1.0 and set(ident["paired_by_style"].values()) == {1.0}
    real = ps.score_real()
    assert real["paired"] < 0.9
    still = ps.score([np.repeat(p[:1], len(p), 0) for p in ps.in_pos])
    assert still["paired"] > 1.0
    assert still["paired_n_loco"] >= 1  # a walk, a run or a turn among the cases
    assert still["paired_live_toe"] < 1e-9 and still["paired_live_hand"] < 1e-9  # nothing swings
    assert real["paired_n_loco"] == still["paired_n_loco"]
    print({k: real[k] for k in ("paired_live_planted", "paired_live_toe", "paired_live_hand", "paired_n_loco")})
    assert 0.25 < real["paired_live_toe"] < 2.0 and 0.25 < real["paired_live_hand"] < 2.0  # real styles change both
