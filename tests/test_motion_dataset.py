"""The dataset on the real shared data: index, vocabulary, split, stats, contacts, samplers,
cache round trip, and `umsd data check` on a folder with bad files."""
from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
import torch

from umsd_live.model.motion.contacts import foot_contacts, joint_speed
from umsd_live.model.motion.dataset import (CONTENTS, STYLE_ALIASES, STYLES, NormStats, PairSampler, WindowSampler,
                                  convert_clip, load_dataset, parse_name, split_of)
from umsd_live.model.motion.features import D_MOTION, D_STYLE
from umsd_live.model.motion.skeleton import FOOT_JOINTS
from umsd_live.runtime.cli import main as umsd

from floats import assert_close_ulps, assert_same_bits, same_bits


def test_index_counts(motion_dataset):
    ds = motion_dataset
    assert len(ds.clips) == 719 and len(ds.features) == len(ds.contacts) == 719
    per = {d: sum(c.dataset == d for c in ds.clips) for d in ("dataset-1", "dataset-2")}
    assert per == {"dataset-1": 159, "dataset-2": 560}
    assert ds.num_frames == sum(c.num_frames for c in ds.clips) == int(ds.offsets[-1])
    assert 1.0 < ds.hours < 1.2
    assert min(c.num_frames for c in ds.clips) < 40  # short clips exist (padding is exercised)
    # the four other-skeleton files are listed, not loaded
    assert len(ds.skipped) == 4
    assert all("other-skeletons" in p and "not on the canonical skeleton" in r for p, r in ds.skipped)


def test_vocabulary_merged(motion_dataset):
    ds = motion_dataset
    assert ds.styles == STYLES == sorted(STYLES) and len(STYLES) == 15
    assert ds.contents == CONTENTS and {"walk", "run", "wave-left-hand", "bow"} <= set(CONTENTS)
    raw2 = {c.raw_style for c in ds.clips if c.dataset == "dataset-2"}
    assert raw2 == {"normal", "active", "elderly", "exhausted", "feminine", "masculine", "youthful"}
    for c in ds.clips:
        assert c.style == STYLE_ALIASES.get(c.raw_style, c.raw_style)
    # merged styles exist in both datasets; walk and run are one content across datasets
    for s in ("old", "childish", "masculine", "tired", "normal"):
        assert {c.dataset for c in ds.clips if c.style == s} == {"dataset-1", "dataset-2"}
    for c in ("walk", "run"):
        assert ds.counts("content")[c] == 15 + 7 * 8
    assert ds.counts("style")["old"] == 10 + 10 * 8  # dataset-1 old + dataset-2 elderly
    assert parse_name("dataset-2_walk-turn-left_youthful_007.bvh") == (
        "dataset-2", "walk-turn-left", "childish", "youthful", 7)
    with pytest.raises(ValueError, match="unknown style 'grumpy'"):
        parse_name("dataset-1_walk_grumpy_001.bvh")
    with pytest.raises(ValueError, match="does not match"):
        parse_name("walk_old.bvh")


def test_split_deterministic_and_disjoint(motion_dataset):
    ds = motion_dataset
    tr, va = set(ds.indices("train")), set(ds.indices("val"))
    assert tr and va and not tr & va and len(tr | va) == len(ds.clips)
    assert ds.indices("validation") == sorted(va)
    for c in ds.clips:
        assert c.split == split_of(c.dataset, c.content, c.style, c.take)
    d2_val_takes = {c.take for c in ds.clips if c.dataset == "dataset-2" and c.split == "val"}
    assert d2_val_takes == {8} and sum(ds.clips[i].dataset == "dataset-2" for i in va) == 70
    # dataset-1: each style has exactly one held-out (content, style) combination in the grid,
    # and that style and that content are still in training
    d1_val = [ds.clips[i] for i in va if ds.clips[i].dataset == "dataset-1"]
    grid = [c for c in d1_val if c.take == 1]
    assert sorted(c.style for c in grid) == STYLES
    d1_train = [ds.clips[i] for i in tr if ds.clips[i].dataset == "dataset-1"]
    for c in grid:
        assert not any(t.content == c.content and t.style == c.style for t in d1_train)
        assert any(t.style == c.style for t in d1_train) and any(t.content == c.content for t in d1_train)
    with pytest.raises(ValueError, match="unknown split"):
        ds.indices("test")


def test_features_are_the_files(motion_dataset):
    ds = motion_dataset
    for i in (0, 300, 718):
        arr = convert_clip(ds.clips[i].path)
        # the same conversion of the same file, here and when the dataset was built (maybe in
        # another process): identical on one CPU; 16 float32 ulps of the features' magnitude
        # leave room for MKL's alignment-dependent kernels, a wrong frame is off by far more
        assert_close_ulps(arr.motion, ds.features[i].vector(), 16)
        assert_same_bits(arr.contacts, ds.contacts[i])  # booleans
        motion, style = ds.clip_tensors(i)
        assert motion.shape == (ds.clips[i].num_frames, D_MOTION) and style.shape[1] == D_STYLE
        assert motion.dtype == torch.float32
        assert_close_ulps(motion, arr.motion, 16)
        assert_close_ulps(style, arr.style_pos, 16)
        assert ds.features[i].fps == 30.0


def test_norm_stats(motion_dataset):
    ds = motion_dataset
    st = ds.stats
    rows = np.concatenate([np.arange(ds.offsets[i], ds.offsets[i + 1]) for i in ds.indices("train")])
    assert np.allclose(st.motion_mean, ds.motion[rows].astype(np.float64).mean(0), atol=1e-6)
    assert np.allclose(st.style_std, np.maximum(ds.style_pos[rows].astype(np.float64).std(0), 1e-2), rtol=1e-5)
    assert st.motion_mean.shape == (D_MOTION,) and st.style_mean.shape == (D_STYLE,)
    assert st.motion_std.dtype == np.float32 and st.motion_std.min() >= 1e-2
    d = json.loads(json.dumps(st.to_dict()))
    back = NormStats.from_dict(d)
    for k in ("motion_mean", "motion_std", "style_mean", "style_std"):  # copied bits: JSON keeps every digit
        assert_same_bits(getattr(back, k), getattr(st, k), k)
    x = torch.from_numpy(ds.motion[rows[:100]])
    assert torch.allclose(st.denormalize_motion(st.normalize_motion(x)), x, atol=1e-4)
    z = st.normalize_motion(ds.motion[rows])
    assert abs(float(z.mean())) < 1e-3 and 0.5 < float(z.std()) < 1.5
    with pytest.raises(ValueError, match="expected"):
        NormStats.from_dict({**d, "motion_mean": [0.0] * 3})


def test_contacts(motion_dataset):
    ds = motion_dataset
    by_name = {os.path.basename(c.path): i for i, c in enumerate(ds.clips)}
    walk = ds.contacts[by_name["dataset-1_walk_normal_001.bvh"]]
    bow = ds.contacts[by_name["dataset-1_bow_normal_001.bvh"]]
    assert walk.shape[1] == 4 and walk.dtype == bool
    assert 0.2 < walk[:, 0].mean() < 0.7 and 0.2 < walk[:, 2].mean() < 0.7  # alternating feet
    assert (walk[:, 0] & walk[:, 2]).mean() < walk[:, 0].mean()  # not both planted all the time
    assert bow.mean() > 0.9  # standing still
    # a swinging foot is never in contact: check speeds on a real walk
    from umsd_live.model.motion.bvh import read_bvh
    from umsd_live.model.motion.skeleton import canonical_from_bvh
    mo = canonical_from_bvh(read_bvh(ds.clips[by_name["dataset-1_walk_normal_001.bvh"]].path))
    P = mo.positions()
    speed = joint_speed(P[:, FOOT_JOINTS], 30.0)
    assert speed[walk].max() < 30.0 and speed[~walk].max() > 100.0
    assert_same_bits(foot_contacts(P, 30.0), walk)  # booleans


def test_pair_sampler_rules(motion_dataset):
    ds = motion_dataset
    W, B = 48, 64
    s = PairSampler(ds, "train", window=W, seed=0)
    train = set(ds.indices("train"))
    dcc = s.sample(B, "dcc")
    assert dcc.content.shape == (B, W, D_MOTION) and dcc.style_pos.shape == (B, W, D_STYLE)
    assert dcc.content.dtype == torch.float32 and dcc.content_mask.dtype == torch.bool
    assert dcc.contacts.shape == (B, W, 4) and dcc.kind.dtype == torch.long and (dcc.kind == 0).all()
    for k in range(B):
        a, b = ds.clips[int(dcc.content_clip[k])], ds.clips[int(dcc.style_clip[k])]
        assert {int(dcc.content_clip[k]), int(dcc.style_clip[k])} <= train
        assert a.style == b.style and a.content != b.content  # every style has >= 2 contents
        assert int(dcc.content_label[k]) == ds.contents.index(a.content)
        assert int(dcc.style_label[k]) == ds.styles.index(b.style)
    # copied bits below: the sampler's targets and windows are slices of the dataset's arrays
    assert_same_bits(dcc.target, dcc.content)
    dsc = s.sample(B, "dsc")
    for k in range(B):
        a, b = ds.clips[int(dsc.content_clip[k])], ds.clips[int(dsc.style_clip[k])]
        assert a.content == b.content and a.style != b.style
    assert (dsc.kind == 1).all()
    assert_same_bits(dsc.target, dsc.style_motion)
    assert_same_bits(dsc.target_mask, dsc.style_mask)
    # the windows are the clips' frames (style_pos belongs to the style clip)
    k = 3
    i, st = int(dsc.style_clip[k]), int(dsc.style_start[k])
    mo, sp, con, mask = ds.window(i, st, W)
    assert_same_bits(dsc.style_motion[k], mo)
    assert_same_bits(dsc.style_pos[k], sp)
    assert_same_bits(dsc.contacts[k], con)
    mixed = s.sample(256, "mixed")
    frac = float(mixed.kind.float().mean())
    assert 0.35 < frac < 0.65
    assert_same_bits(mixed.target[mixed.kind == 1], mixed.style_motion[mixed.kind == 1])


def test_pair_sampler_deterministic(motion_dataset):
    a = PairSampler(motion_dataset, "train", window=32, seed=7)
    b = PairSampler(motion_dataset, "train", window=32, seed=7)
    c = PairSampler(motion_dataset, "train", window=32, seed=8)
    xa, xb, xc = a.sample(16), b.sample(16), c.sample(16)
    # copied bits: one seed draws the same clips and starts, and the windows are slices
    assert_same_bits(xa.content, xb.content)
    assert_same_bits(xa.style_clip, xb.style_clip)
    assert not same_bits(xa.content_clip, xc.content_clip)  # clip indices (integers)
    assert not same_bits(a.sample(16).content, xa.content)  # the stream moves on
    v = PairSampler(motion_dataset, "val", window=32, seed=0).sample(32, "mixed")
    val = set(motion_dataset.indices("val"))
    assert set(v.content_clip.tolist()) <= val and set(v.style_clip.tolist()) <= val


def test_short_clips_padded_with_mask(motion_dataset):
    ds = motion_dataset
    i = min(range(len(ds.clips)), key=lambda k: ds.clips[k].num_frames)
    T = ds.clips[i].num_frames
    W = 64
    mo, sp, con, mask = ds.window(i, 0, W)
    assert T < W and mask.sum() == T and mask[:T].all() and not mask[T:].any()
    # copied bits: the padding repeats the last frame, the rest is the clip's own rows
    assert_same_bits(mo[T:], np.repeat(mo[T - 1:T], W - T, 0))
    assert_same_bits(mo[:T], ds.features[i].vector())
    w = WindowSampler(ds, "all", window=W, seed=0).sample(512)
    short = w.mask.sum(1) < W
    assert short.any()  # short clips are drawn and masked
    for k in torch.nonzero(short).flatten()[:5].tolist():
        n = int(w.mask[k].sum())
        assert n == ds.clips[int(w.clip[k])].num_frames
        assert_same_bits(w.motion[k, n:], w.motion[k, n - 1:n].expand(W - n, -1))
    with pytest.raises(ValueError, match="outside clip"):
        ds.window(i, T, W)


def test_cache_round_trip_identical(motion_dataset, data_dir, dataset_cache_dir):
    ds = motion_dataset
    assert ds.cache_status in ("miss", "hit") and ds.cache_path
    warm = load_dataset(data_dir, cache_dir=dataset_cache_dir, progress=False)
    assert warm.cache_status == "hit"
    # copied bits: the cache stores the arrays themselves, and a hit reads them back
    for k in ("motion", "style_pos", "contact_frames", "offsets", "init_yaw", "init_xz"):
        assert_same_bits(getattr(ds, k), getattr(warm, k), k)
    for k in ("motion_mean", "motion_std", "style_mean", "style_std"):
        assert_same_bits(getattr(ds.stats, k), getattr(warm.stats, k), k)
    assert warm.clips == ds.clips and warm.skipped == ds.skipped
    assert_same_bits(warm.features[5].rot, ds.features[5].rot)
    assert warm.features[5].init_yaw == ds.features[5].init_yaw  # a float read back from the cache
    assert not any(f.endswith(".pkl") for f in os.listdir(dataset_cache_dir))


# ------------------------------------------------------------------ `umsd data check` on a bad folder

def _bad_folder(tmp_path, bandai_d1, bandai_d2, other_skeletons):
    d = tmp_path / "data"
    (d / "bandai").mkdir(parents=True)
    good = [bandai_d1 / "dataset-1_dash_normal_001.bvh", bandai_d2 / "dataset-2_run_elderly_002.bvh"]
    for p in good:
        shutil.copy(p, d / "bandai" / p.name)
    (d / "other").mkdir()
    shutil.copy(other_skeletons / "mt19_walk_sad.bvh", d / "other" / "mt19_walk_sad.bvh")
    text = good[0].read_text()
    lines = text.split("\n")
    m = lines.index("MOTION")
    bad = {}
    bad["dataset-1_walk_normal_002.bvh"] = "\n".join(lines[:m + 10])  # truncated
    short = list(lines)
    short[m + 5] = " ".join(short[m + 5].split()[:-2])
    bad["dataset-1_walk_normal_003.bvh"] = "\n".join(short)  # wrong count
    bad["dataset-1_walk_normal_004.bvh"] = text.split("MOTION")[0]  # no MOTION
    nan = list(lines)
    nan[m + 6] = nan[m + 6].replace(nan[m + 6].split()[7], "nan", 1)
    bad["dataset-1_walk_normal_005.bvh"] = "\n".join(nan)
    bad["dataset-1_walk_normal_006.bvh"] = text.replace("Yrotation", "Qrotation", 3)
    for name, t in bad.items():
        (d / "bandai" / name).write_text(t)
    return d, bad


def test_data_check_lists_bad_files(tmp_path, capsys, bandai_d1, bandai_d2, other_skeletons):
    d, bad = _bad_folder(tmp_path, bandai_d1, bandai_d2, other_skeletons)
    rc = umsd(["data", "check", "--data", str(d), "--json", "--cache-dir", str(tmp_path / "c")])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["num_clips"] == 2 and out["cache"] == "miss"
    assert out["styles"]["old"] == 1 and out["contents"]["dash"] == 1 and out["frames"] > 20
    reasons = {os.path.basename(s["path"]): s["reason"] for s in out["skipped"]}
    assert set(reasons) == set(bad) | {"mt19_walk_sad.bvh"}
    for name in bad:
        assert reasons[name].startswith(str(d / "bandai" / name) + ":")  # file:line: message
        assert reasons[name].split(":")[1].strip().isdigit()
    assert "truncated" in reasons["dataset-1_walk_normal_002.bvh"]
    assert "values, expected 132" in reasons["dataset-1_walk_normal_003.bvh"]
    assert "missing MOTION" in reasons["dataset-1_walk_normal_004.bvh"]
    assert "NaN/inf" in reasons["dataset-1_walk_normal_005.bvh"]
    assert "unknown channel 'Qrotation'" in reasons["dataset-1_walk_normal_006.bvh"]
    assert "not on the canonical skeleton" in reasons["mt19_walk_sad.bvh"]
    # second run: served by the cache; touching a file invalidates it
    assert umsd(["data", "check", "--data", str(d), "--json", "--cache-dir", str(tmp_path / "c")]) == 0
    assert json.loads(capsys.readouterr().out)["cache"] == "hit"
    p = d / "bandai" / "dataset-1_dash_normal_001.bvh"
    os.utime(p, ns=(p.stat().st_atime_ns, p.stat().st_mtime_ns + 10**9))
    assert umsd(["data", "check", "--data", str(d), "--json", "--cache-dir", str(tmp_path / "c")]) == 0
    assert json.loads(capsys.readouterr().out)["cache"] == "miss"
    assert len(list((tmp_path / "c").glob("*.npz"))) == 1  # the stale cache of this root was pruned
    # the human-readable report and --no-cache
    assert umsd(["data", "check", "--data", str(d), "--no-cache"]) == 0
    text = capsys.readouterr().out
    assert "clips: 2" in text and "skipped: 6" in text and "cache: off" in text and "old" in text


def test_data_check_missing_dir(tmp_path, capsys):
    assert umsd(["data", "check", "--data", str(tmp_path / "nope"), "--json"]) == 2
    assert "not found" in capsys.readouterr().err


def test_xfer_pairs_are_the_inference_task(motion_dataset):
    """Transfer pairs: content A, style example C (B's style, another content), target = B (A's
    content in C's style) warped onto A's window, its root velocities scaled by the warp."""
    from umsd_live.model.motion.sampler import MAX_WARP

    ds, W = motion_dataset, 40
    s = PairSampler(ds, "train", window=W, seed=3)
    if not s.xfer_anchors:
        pytest.skip("no content recorded in two styles at similar lengths in this data")
    b = s.sample(48, "xfer")
    assert (b.kind == 2).all()
    assert_same_bits(b.target, b.style_motion)  # copied bits: the target is the style window
    for k in range(48):
        a_i, c_i = int(b.content_clip[k]), int(b.style_clip[k])
        a, c = ds.clips[a_i], ds.clips[c_i]
        style = ds.styles[int(b.style_label[k])]
        assert ds.contents[int(b.content_label[k])] == a.content
        assert c.style == style != a.style
        others = [j for j in s.idx if ds.clips[j].style == style and ds.clips[j].content != a.content]
        if others:
            assert c.content != a.content  # copying the style example cannot reproduce the target
        # the target's first frame is B's frame at A's start, mapped by the length ratio
        cands = [j for j in s.xfer_partners[a_i] if ds.clips[j].style == style]
        a0, Ta = int(b.content_start[k]), ds.clips[a_i].num_frames
        hits = []
        for j in cands:
            Tb = ds.clips[j].num_frames
            assert 1 / MAX_WARP <= Tb / Ta <= MAX_WARP
            r = (Tb - 1) / max(Ta - 1, 1)
            row = ds.motion[int(ds.offsets[j]) + min(int(np.rint(a0 * r)), Tb - 1)].copy()
            row[84:87] *= r
            hits.append(np.abs(row - b.target[k, 0].numpy()).max() < 1e-6)
        assert any(hits)
        # the target mask follows A's window; the style mask follows C's crop
        assert_same_bits(b.target_mask[k], np.arange(a0, a0 + W) < Ta)  # booleans
    mixed = s.sample(300, "mixed", mix=(0.2, 0.3, 0.5))
    counts = torch.bincount(mixed.kind, minlength=3).tolist()
    assert 30 < counts[0] < 90 and 55 < counts[1] < 125 and 115 < counts[2] < 185
    with pytest.raises(ValueError, match="non-negative"):
        s.sample(4, "mixed", mix=(1, -1, 0))


def test_pair_sampler_balanced_dcc_holds_every_content_alike(motion_dataset):
    """balance_dcc: dcc items draw the content uniformly. Drawn by clip, the six contents recorded
    once, in `normal` only (punch, kick, slash, dance, call, respond), are about 1 % of the items."""
    ds = motion_dataset
    contents = sorted({ds.clips[i].content for i in ds.indices("train")})
    rare = {c for c in contents if sum(ds.clips[i].content == c for i in ds.indices("train")) <= 2}
    assert {"punch", "kick", "dance-short"} <= rare
    share = {}
    for bal in (False, True):
        s = PairSampler(ds, "train", window=24, seed=2, balance_dcc=bal)
        b = s.sample(1500, "dcc")
        got = [ds.clips[int(i)].content for i in b.content_clip]
        share[bal] = np.mean([c in rare for c in got])
        assert_same_bits(b.target, b.content)  # still the identity: the target is the content
        for k in range(0, 1500, 50):
            a, e = ds.clips[int(b.content_clip[k])], ds.clips[int(b.style_clip[k])]
            assert a.style == e.style  # the example has the content's own style
    n = len(rare) / len(contents)  # the uniform share, 6 / 24
    assert share[False] < 0.05
    assert abs(share[True] - n) < 0.05, (share, n)
