"""Styled -> styled transfer pairs composed through a normal take (model/motion/pairs.composed), on
real dataset-2 walks in three styles, the sampler's share of normal contents and its style balance."""
import numpy as np
import pytest

from umsd_live.model.motion.dataset import load_dataset
from umsd_live.model.motion.pairs import AlignedPairs, align_pair, composed
from umsd_live.model.motion.sampler import PairSampler

from conftest import link_walk_clips, pose_gaps

FILES = [f"dataset-2_walk_{s}_{k:03d}.bvh" for s in ("normal", "elderly", "active") for k in (1, 2)]


@pytest.fixture(scope="module")
def three_styles(tmp_path_factory):
    root = link_walk_clips(tmp_path_factory.mktemp("three"), FILES)
    ds = load_dataset(root, cache_dir=root / "cache", progress=False)
    return ds, AlignedPairs.build(ds, "train", cache_dir=root / "cache", progress=False)


def test_composed_maps_follow_the_direct_alignment(three_styles):
    ds, ap = three_styles
    co = composed(ap, ds, "train")
    st = {i: ds.clips[i].style for i in ds.indices("train")}
    styled = [i for i in st if st[i] != "normal"]
    new = set(co.maps) - set(ap.maps)
    # every ordered pair of styled takes of different styles, nothing else added
    assert new == {(a, b) for a in styled for b in styled if st[a] != st[b]} and len(new) == 8
    for a, b in sorted(new):
        m = co.maps[(a, b)]
        Ta, Tb = (int(ds.offsets[k + 1] - ds.offsets[k]) for k in (a, b))
        assert m.shape == (Ta,) and np.all(np.diff(m) >= -1e-4) and 0 <= m.min() and m.max() <= Tb - 1
        linear = (np.arange(Ta) * (Tb - 1) / max(Ta - 1, 1)).astype(np.float32)
        direct, _ = align_pair(ds, a, b)  # the DTW of the two styled takes themselves
        # the walks' cycles make frame indices ambiguous by whole steps, so the maps are compared
        # by what they are for: the partner's poses on the anchor's timeline, against the anchor's
        e_co, e_dir, e_lin = (float(np.mean(pose_gaps(ds, a, b, x))) for x in (m, direct, linear))
        assert e_co < 0.9 * e_lin and e_co < 1.15 * e_dir, (a, b, e_co, e_dir, e_lin)


def test_sampler_normal_anchor_share(three_styles):
    ds, ap = three_styles
    s = PairSampler(ds, "train", 30, seed=3, align="dtw", aligned=ap, compose=True, normal_anchors=0.5)
    b = s.sample(400, kind="xfer")
    content_normal = np.array([ds.clips[int(i)].style == "normal" for i in b.content_clip])
    target = np.array([ds.styles[int(i)] for i in b.style_label])
    assert 0.4 < content_normal.mean() < 0.6
    assert (target[content_normal] != "normal").all()  # a normal content's target is styled
    styled_to_styled = (~content_normal) & (target != "normal")
    assert styled_to_styled.mean() > 0.2  # the composed pairs are drawn
    with pytest.raises(ValueError, match="normal_anchors"):
        PairSampler(ds, "train", 30, align="dtw", aligned=ap, normal_anchors=1.5)


# dataset-2: two styles, three training takes each; dataset-1: one take in each of three styles
MIXED = [f"dataset-2_walk_{s}_{k:03d}.bvh" for s in ("normal", "elderly", "active") for k in (1, 2, 3)] + \
    [f"dataset-1_walk_{s}_001.bvh" for s in ("normal", "proud", "angry", "sad")]


def test_sampler_balances_target_styles_across_datasets(tmp_path):
    root = link_walk_clips(tmp_path, MIXED)
    ds = load_dataset(root, cache_dir=root / "cache", progress=False)
    ap = AlignedPairs.build(ds, "train", cache_dir=root / "cache", progress=False)

    def shares(balance: bool) -> dict[str, float]:
        s = PairSampler(ds, "train", 30, seed=5, align="dtw", aligned=ap, compose=True, normal_anchors=1.0,
                        balance_styles=balance)
        b = s.sample(1000, kind="xfer")
        target = [ds.styles[int(i)] for i in b.style_label]
        return {st: target.count(st) / len(target) for st in sorted(set(target))}

    by_anchor, balanced = shares(False), shares(True)
    print(by_anchor, balanced)
    assert set(balanced) == {"old", "active", "proud", "angry", "sad"}  # every style a normal take has
    # by anchor, a dataset-1 style gets 1/4 * 1/3 of the windows (3 normal dataset-2 anchors with 2
    # styles each, 1 dataset-1 anchor with 3) and a dataset-2 style 3/4 * 1/2; balanced, 1/5 each
    assert max(by_anchor[s] for s in ("proud", "angry", "sad")) < 0.12
    assert min(by_anchor["old"], by_anchor["active"]) > 0.3
    assert all(abs(v - 0.2) < 0.04 for v in balanced.values()), balanced


# dataset-2 walks, normal and elderly, and elderly runs (no normal run: examples only); one
# dataset-1 "old" clip of another content
EXAMPLES = [f"dataset-2_{c}_{s}_{k:03d}.bvh" for c, s in (("walk", "normal"), ("walk", "elderly"), ("run", "elderly"))
            for k in (1, 2, 3)] + ["dataset-1_dash_old_001.bvh"]


def test_sampler_balances_the_examples_dataset(tmp_path):
    """--paired-example-balance: an xfer item's example comes from each dataset that records the
    style equally often. Here every elderly walk's example is an "old" clip of another content:
    three dataset-2 runs and one dataset-1 dash, so 1/4 dataset-1 drawn by clip, 1/2 balanced."""
    root = link_walk_clips(tmp_path, EXAMPLES)
    ds = load_dataset(root, cache_dir=root / "cache", progress=False)
    assert set(ds.indices("train")) == set(range(len(ds.clips)))
    ap = AlignedPairs.build(ds, "train", cache_dir=root / "cache", progress=False)

    def share_d1(balance: bool) -> float:
        s = PairSampler(ds, "train", 30, seed=3, align="dtw", aligned=ap, compose=True, normal_anchors=1.0,
                        balance_styles=True, balance_examples=balance)
        b = s.sample(800, kind="xfer")
        ex = [ds.clips[int(i)] for i in b.style_clip]
        assert all(e.style == "old" and e.content != "walk" for e in ex)  # the target's style, another content
        assert all(ds.clips[int(i)].content == "walk" for i in b.content_clip)
        return float(np.mean([e.dataset == "dataset-1" for e in ex]))

    by_clip, balanced = share_d1(False), share_d1(True)
    assert abs(by_clip - 0.25) < 0.05 and abs(balanced - 0.5) < 0.05, (by_clip, balanced)
