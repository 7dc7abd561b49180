"""Motion analogies (model/motion/analogy.py) and the student's analogy rows
(model/net/paired_pool.build_analogy_rows), on real Bandai walks of both datasets."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import link_walk_clips

FILES = ["dataset-1_walk_normal_001.bvh", "dataset-1_walk_old_001.bvh", "dataset-1_walk_proud_001.bvh",
         "dataset-1_run_old_001.bvh", "dataset-1_bow_old_001.bvh"] + \
    [f"dataset-2_walk_{s}_{k:03d}.bvh" for s in ("normal", "elderly") for k in (1, 2)]


@pytest.fixture(scope="module")
def two_datasets(tmp_path_factory):
    from umsd_live.model.motion.dataset import load_dataset
    from umsd_live.model.motion.pairs import AlignedPairs

    root = link_walk_clips(tmp_path_factory.mktemp("analogy"), FILES)
    ds = load_dataset(root, cache_dir=tmp_path_factory.mktemp("cache"), progress=False)
    return ds, AlignedPairs.build(ds, "train", cache_dir=tmp_path_factory.mktemp("align"), progress=False)


def _same(a, b) -> bool:
    """Two windows of frames are the same frames: within 1e-6 (cm / quaternion units), where
    consecutive mocap frames differ by far more, so only the window a row was cut from matches."""
    return a.shape == b.shape and np.allclose(a, b, rtol=0.0, atol=1e-6)


def _find(ds, dataset, content, style):
    return next(i for i, c in enumerate(ds.clips) if (c.dataset, c.content, c.style) == (dataset, content, style))


def test_cross_triples_pair_each_datasets_performer_with_the_others_style(two_datasets):
    from umsd_live.model.motion.analogy import cross_triples

    ds, al = two_datasets
    triples = cross_triples(ds, al)
    c = ds.clips
    assert triples
    for a, n, s in triples:
        assert c[a].style == c[n].style == "normal" and c[s].style != "normal"
        assert c[a].dataset != c[n].dataset == c[s].dataset
        assert c[a].content == c[n].content == c[s].content
    got = {(c[a].dataset, c[s].style) for a, _, s in triples}
    # dataset-2's two normal walks with dataset-1's old and proud walk; dataset-1's with dataset-2's elderly
    assert got == {("dataset-2", "old"), ("dataset-2", "proud"), ("dataset-1", "old")}
    # (2 anchors x 2 styles) + (1 anchor x 2 normals x 2 elderly takes); the run and the bow have no normal take
    assert len(triples) == 2 * 2 + 2 * 2


def test_an_analogy_on_the_reference_take_itself_is_the_aligned_styled_take(two_datasets):
    """A = N: the delta cancels A's pose, leaving S on N's timeline (pairs.warp_window), and the
    root path stays A's while the hips take S's height change."""
    from umsd_live.model.motion.analogy import analogy
    from umsd_live.model.motion.pairs import warp_window

    ds, al = two_datasets
    n, s = _find(ds, "dataset-1", "walk", "normal"), _find(ds, "dataset-1", "walk", "old")
    T = int(ds.offsets[n + 1] - ds.offsets[n])
    out = analogy(ds, al, n, n, s)
    want, _, _ = warp_window(ds, al.maps[(n, s)], s, 0, T, T)
    q, qw = out[:, :84].reshape(T, 21, 4), want[:, :84].reshape(T, 21, 4)
    dot = np.abs((q * qw).sum(-1))  # same rotation up to sign
    assert dot.min() > 1 - 1e-4
    x = ds.motion[int(ds.offsets[n]):int(ds.offsets[n + 1])]
    assert np.allclose(out[:, 84:87], x[:, 84:87], atol=1e-5)  # the path (velocities, yaw rate) is A's
    assert np.allclose(out[:, 87], want[:, 87], atol=1e-3)  # height: A's + (S's - N's) = S's when A = N
    # and the style shows: the old walk holds the body otherwise than the normal one (mean joint angle)
    qx = x[:, :84].reshape(T, 21, 4)
    deg = np.degrees(2 * np.arccos(np.clip(np.abs((q * qx).sum(-1)), 0, 1)))
    assert deg.mean() > 5.0


def test_analogy_rows_restyle_the_content_with_the_other_datasets_delta(two_datasets):
    from umsd_live.model.motion.analogy import analogy
    from umsd_live.model.net.paired_pool import KEYS, LABEL, build_analogy_rows

    ds, al = two_datasets

    class Raw:  # the rows as raw features, so they can be compared with the clips
        def norm_motion(self, x):
            return x

        def norm_style(self, x):
            return x

    W = 40
    rows = build_analogy_rows(Raw(), ds, 48, W, seed=3, aligned=al)
    assert set(rows) == set(KEYS) | {LABEL}
    assert rows["x0"].shape == rows["content"].shape == (48, W, 88) and rows["style"].shape == (48, W, 63)
    assert bool(rows["style_mask"].all())  # every example window is whole: each clip has W frames or more
    labels = [ds.styles[i] for i in rows[LABEL].tolist()]
    assert set(labels) == {"old", "proud"}
    # a content window is a normal walk's frames; its target keeps the root path and differs in pose
    d1n = _find(ds, "dataset-1", "walk", "normal")
    walks = {i: ds.motion[int(ds.offsets[i]):int(ds.offsets[i + 1])] for i, c in enumerate(ds.clips)
             if c.content == "walk" and c.style == "normal"}
    seen_d1 = False
    for k in range(48):
        c, x0 = rows["content"][k].numpy(), rows["x0"][k].numpy()
        # the row's content is a copy of the clip's frames (Raw: no normalisation): its window is
        # the one that matches (_same: a tolerance far below a frame-to-frame change)
        a, a0 = next((i, j) for i, m in walks.items() for j in range(len(m) - W + 1) if _same(m[j:j + W], c))
        assert np.allclose(x0[:, 84:87], c[:, 84:87], atol=1e-5)
        assert np.abs(x0[:, :84] - c[:, :84]).mean() > 0.01
        if a == d1n:  # dataset-1's performer: only dataset-2's style is there to analogise
            seen_d1 = True
            assert labels[k] == "old"
            n = next(i for i in walks if ds.clips[i].dataset == "dataset-2" and
                     any(np.allclose(analogy(ds, al, a, i, s)[a0:a0 + W], x0, atol=1e-5) for s in al.partners[i]))
            assert ds.clips[n].dataset == "dataset-2"
    assert seen_d1  # "old" is recorded by both datasets, so half its rows are on dataset-1's performer
    # the example is a clip of the target style from the delta's dataset, of another content where there is one
    ex_walk = 0
    for k in range(48):
        sp = rows["style"][k].numpy()  # the example's window, found as the content's above
        b = next(i for i in range(len(ds.clips))
                 if any(_same(ds.style_pos[int(ds.offsets[i]) + j:int(ds.offsets[i]) + j + W], sp)
                        for j in range(int(ds.offsets[i + 1] - ds.offsets[i]) - W + 1)))
        assert ds.clips[b].style == labels[k]
        ex_walk += ds.clips[b].content == "walk"
    assert torch.is_tensor(rows[LABEL]) and ex_walk < 48  # dataset-1's old has a run and a bow to give


def test_analogy_rows_can_keep_to_the_styles_the_contents_dataset_never_records(two_datasets):
    """unrecorded_only: "old" has real pairs in both datasets here (dataset-2's elderly), so
    only dataset-1's proud walk gives rows, all on dataset-2's performers."""
    from umsd_live.model.net.paired_pool import LABEL, build_analogy_rows

    ds, al = two_datasets

    class Raw:
        def norm_motion(self, x):
            return x

        def norm_style(self, x):
            return x

    rows = build_analogy_rows(Raw(), ds, 12, 40, seed=0, aligned=al, unrecorded_only=True)
    assert {ds.styles[i] for i in rows[LABEL].tolist()} == {"proud"}
    d2 = [ds.motion[int(ds.offsets[i]):int(ds.offsets[i + 1])] for i, c in enumerate(ds.clips)
          if c.dataset == "dataset-2" and c.style == "normal"]
    for c in rows["content"].numpy():  # a window of a clip (Raw: no normalisation)
        assert any(_same(m[j:j + 40], c) for m in d2 for j in range(len(m) - 39))
