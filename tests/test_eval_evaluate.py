"""Evaluation classifiers (training, cache) and the evaluation of transfer functions on
validation pairs, on the real shared data with tiny classifiers."""
import json
import os

import numpy as np
import pytest
import torch

from umsd_live.model.eval import classifiers as C
from umsd_live.model.eval import evaluate as E
from umsd_live.model.motion.features import D_ROT

torch.set_num_threads(1)
# small enough for seconds of training, big enough to learn (measured: content ~60%, style ~75%
# on validation clips, chance 5% / 7%)
TINY = C.ClassifierConfig(width=24, feat_dim=16, steps=300, batch=16, lr=4e-3)


@pytest.fixture(scope="module")
def tiny_models(motion_dataset):
    return C.train_eval_models(motion_dataset, TINY, progress=False, check_folds=2)


def test_channels_and_mirror(motion_dataset):
    x = motion_dataset.features[0].vector()
    c = C.clip_channels(x)
    assert c.shape == (x.shape[0], C.C_IN) and c.dtype == np.float32
    np.testing.assert_allclose(c[:, 126:], x[:, D_ROT:], atol=1e-6)  # root track passes through
    m = C.mirror_channels(c)
    np.testing.assert_allclose(C.mirror_channels(m), c, atol=1e-6)  # an involution
    pos, mpos = c[:, :63].reshape(-1, 21, 3), m[:, :63].reshape(-1, 21, 3)
    from umsd_live.model.motion.skeleton import JOINTS
    hl, hr = JOINTS.index("Hand_L"), JOINTS.index("Hand_R")
    np.testing.assert_allclose(mpos[:, hl], pos[:, hr] * [-1, 1, 1], atol=1e-6)
    with pytest.raises(ValueError, match="expected motion"):
        C.clip_channels(x[:, :60])
    bad = x.copy()
    bad[3, 5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        C.clip_channels(bad)


def test_masked_pooling_equals_clip_alone(motion_dataset):
    """A clip batched with longer ones (zero padded + masked) scores as when run alone."""
    torch.manual_seed(0)
    net = C.MotionEncoder(TINY, [5]).eval()
    chans = [C.clip_channels(motion_dataset.features[i].vector()) for i in (0, 1, 2)]
    chans[0] = chans[0][:37]  # odd length: exercises the stride-2 mask
    mean, std = np.zeros(C.C_IN, np.float32), np.full(C.C_IN, 50.0, np.float32)
    f_all, lg_all = C.encode_clips(net, chans, mean, std)
    for i, c in enumerate(chans):
        f_one, lg_one = C.encode_clips(net, [c], mean, std)
        np.testing.assert_allclose(f_all[i], f_one[0], rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(lg_all[0][i], lg_one[0][0], rtol=1e-5, atol=1e-5)


def test_classifiers_learn_and_report(tiny_models, motion_dataset):
    r = tiny_models.report
    assert r["val_clips"] == len(motion_dataset.indices("val"))
    assert r["content_val"]["acc"] > 0.3  # chance 1/21
    assert r["style_val"]["acc"] > 0.3  # chance 1/15
    cc = r["style_cross_content"]
    assert len(cc["folds"]) == 2 and cc["n"] > 500
    held = [set(f["held_out"]) for f in cc["folds"]]
    assert not held[0] & held[1]  # folds hold out disjoint content groups
    assert cc["acc"] > 0.2
    assert set(r["style_val_by_dataset"]) == {"dataset-1", "dataset-2"}
    f = tiny_models.features([motion_dataset.features[i].vector() for i in motion_dataset.indices("train")[:200]])
    assert abs(f.mean()) < 0.3 and 0.6 < f.std() < 1.4  # standardised with the training features


def test_cache_round_trip_and_corrupt_cache(tiny_models, motion_dataset, tmp_path, capsys):
    key = C.cache_key(C.dataset_items(motion_dataset), TINY)
    path = tmp_path / "c.pt"
    tiny_models.save(path, key)
    obj = torch.load(path, weights_only=True)  # plain tensors and strings only
    assert obj["key"] == key
    back = C.load_or_train(motion_dataset, TINY, cache=path, progress=False)
    clips = [motion_dataset.features[i].vector() for i in motion_dataset.indices("val")[:20]]
    assert back.predict_style(clips) == tiny_models.predict_style(clips)
    np.testing.assert_allclose(back.features(clips), tiny_models.features(clips), atol=1e-6)
    assert back.report == tiny_models.report
    # another config is another key: the stale file is refused by name
    with pytest.raises(ValueError, match="another dataset or config"):
        C.EvalModels.load(path, C.cache_key(C.dataset_items(motion_dataset), C.ClassifierConfig()))
    path.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="c.pt: not a readable"):
        C.EvalModels.load(path, key)


def test_cache_key_follows_split(motion_dataset):
    items = C.dataset_items(motion_dataset)
    moved = list(items)
    moved[0] = moved[0][:4] + ("val" if moved[0][4] == "train" else "train",)
    assert C.cache_key(items, TINY) != C.cache_key(moved, TINY)
    assert C.cache_key(items, TINY) == C.cache_key(list(items), TINY)


def test_pairs_deterministic_and_well_formed(motion_dataset):
    ds = motion_dataset
    pairs = E.make_pairs(ds, 120, seed=0)
    assert pairs == E.make_pairs(ds, 120, seed=0) and pairs != E.make_pairs(ds, 120, seed=1)
    val = set(ds.indices("val"))
    same_content = 0
    for p in pairs:
        c, s, r = ds.clips[p.content], ds.clips[p.style], ds.clips[p.reference]
        assert {p.content, p.style, p.reference, p.floor} <= val
        assert s.style != c.style  # transfer to another style
        assert r.style == s.style == ds.clips[p.floor].style  # references are of the target style
        of_style = [i for i in val if ds.clips[i].style == s.style]
        if any(ds.clips[i].content != c.content for i in of_style):
            assert s.content != c.content  # so copying the style clip cannot score on CRA
        else:
            same_content += 1  # a style whose only validation clip has this very content
        if len(of_style) > 1:
            assert p.reference != p.style  # the copy baseline does not meet itself in R
    assert same_content <= 3
    assert len({p.content for p in pairs}) == len(val)  # cycles through every validation clip
    assert len({ds.clips[p.style].style for p in pairs}) >= 12


def _noisy(content, style_pos, ci, si):
    rng = np.random.default_rng(len(content))
    out = content.copy()
    out[:, :D_ROT] += rng.normal(0, 0.05, out[:, :D_ROT].shape)  # shaky joints
    return out


def test_evaluate_rows_and_baselines(tiny_models, motion_dataset):
    ds = motion_dataset
    res = E.evaluate(ds, tiny_models, [("noisy", _noisy)], n_pairs=24, seed=0, max_frames=120,
                     boundaries=list(range(16, 120, 16)), progress=False, n_paired=12)
    rows = {r["name"]: r for r in res["rows"]}
    assert list(rows) == ["noisy", "identity (content)", "copy style clip", "real val clips"]
    ident, copy, noisy, real = rows["identity (content)"], rows["copy style clip"], rows["noisy"], rows["real val clips"]
    pairs = E.make_pairs(ds, 24, 0)
    crop = lambda i: E.centre_crop(ds.features[i].vector(), 120)  # noqa: E731
    # CRA of the identity = the content classifier on the content clips; SRA of the copy
    # baseline = the style classifier on the style clips (by construction of the pairs)
    pc = tiny_models.predict_content([crop(p.content) for p in pairs])
    assert ident["cra"] == pytest.approx(100 * np.mean([a == ds.clips[p.content].content for a, p in zip(pc, pairs)]))
    ps = tiny_models.predict_style([crop(p.style) for p in pairs])
    assert copy["sra"] == pytest.approx(100 * np.mean([a == ds.clips[p.style].style for a, p in zip(ps, pairs)]))
    assert copy["style_predicted"] == [str(a) for a in ps]
    # SRA per (content dataset, style dataset): each group's own hit rate, weighted back to the whole
    groups = [(ds.clips[p.content].dataset, ds.clips[p.style].dataset) for p in pairs]
    by = copy["sra_by_datasets"]
    assert set(by) == {f"{c} <- {s}" for c, s in groups}
    n = {k: sum(f"{c} <- {s}" == k for c, s in groups) for k in by}
    assert sum(by[k] * n[k] for k in by) / len(pairs) == pytest.approx(copy["sra"])
    hits = [a == ds.clips[p.style].style for a, p in zip(ps, pairs)]
    k0 = next(iter(by))
    # judgeable pairs: the content's dataset records the target style in the training split
    ok = E.judgeable(pairs, ds)
    seen = {(ds.clips[i].dataset, ds.clips[i].style) for i in ds.indices("train")}
    assert ok.tolist() == [(ds.clips[p.content].dataset, ds.clips[p.style].style) in seen for p in pairs]
    assert copy["n_judgeable"] == int(ok.sum()) > 0
    assert copy["sra_judgeable"] == pytest.approx(100 * np.mean([h for h, k in zip(
        [a == ds.clips[p.style].style for a, p in zip(ps, pairs)], ok) if k]))
    assert by[k0] == pytest.approx(100 * np.mean([h for h, (c, s) in zip(hits, groups) if f"{c} <- {s}" == k0]))
    # a style example of another content: the copy baseline cannot score on content
    assert copy["cra"] < ident["cra"] - 20
    assert ident["sra"] < copy["sra"]
    # shaky joints: far more jerk than the real motion, and no seam preference
    assert noisy["jerk"] > 5 * ident["jerk"]
    assert 0.7 < noisy["seam_jerk"] < 1.3 and 0.5 < ident["seam_jerk"] < 2.0
    assert real["n"] == len(ds.indices("val"))
    for r in res["rows"]:
        for k in ("fmd", "diversity", "foot_skate", "jerk"):
            assert np.isfinite(r[k]) and r[k] >= 0
    table = E.format_table(res["rows"])
    assert "identity (content)" in table and "FMD" in table and "seam" in table
    assert len(res["pairs"]) == 24 and res["pairs"][0]["target_style"] != res["pairs"][0]["source_style"]
    # grounding columns: the identity is its own input; shaky joints do not plant
    for k in ("planted_ratio", "planted_ratio_loco", "jerk_ratio", "live_toe", "live_hand"):
        assert ident[k] == 1.0, k
    assert ident["slide"] == ident["slide_in"] == noisy["slide_in"] and 0.5 < ident["slide_in"] < 10.0
    assert ident["toe_min"] <= ident["toe_median"] <= 0.0
    assert noisy["jerk_ratio"] > 5.0 and noisy["planted_ratio"] < 0.9 and noisy["slide"] > ident["slide"]
    assert real["planted_ratio"] == 1.0
    # paired: identity exactly 1; a second real take of the target style well below; the copy above
    assert res["n_paired"] == 12 and len(res["paired_cases"]) == 12
    assert ident["paired"] == 1.0 and set(ident["paired_by_style"].values()) == {1.0}
    assert real["paired"] < 0.9 < 1.0 < copy["paired"]
    assert len(real["paired_by_style"]) == 6  # the six dataset-2 styles besides normal
    ground = E.format_table(res["rows"], E.GROUND_COLUMNS)
    assert "plant loco" in ground and "slide cm/s" in ground
    by_style = E.paired_style_table(res["rows"])
    assert "feminine" in by_style and "live hand" in by_style


def test_bad_transfer_output_is_named(tiny_models, motion_dataset):
    pairs = E.make_pairs(motion_dataset, 2, 0)
    with pytest.raises(ValueError, match="transfer 'half' returned shape"):
        E.evaluate_transfer("half", lambda c, s, a, b: c[:, :44], pairs, motion_dataset, tiny_models, progress=False)
    with pytest.raises(ValueError, match="transfer 'nan' returned NaN"):
        E.evaluate_transfer("nan", lambda c, s, a, b: c * np.nan, pairs, motion_dataset, tiny_models, progress=False)


def test_eval_cli_with_cached_classifiers(tiny_models, motion_dataset, data_dir, dataset_cache_dir, tmp_path,
                                         monkeypatch, capsys):
    """`umsd eval --no-model` end to end, the classifiers served from the cache."""
    from umsd_live.runtime.cli import main

    monkeypatch.setenv("UMSD_CACHE", str(dataset_cache_dir))  # the session dataset cache: a warm load
    key = C.cache_key(C.dataset_items(motion_dataset), C.ClassifierConfig())
    tiny_models.save(C.cache_dir() / f"classifiers-{key}.pt", key)  # a cache hit: no training here
    out = tmp_path / "eval.json"
    rc = main(["eval", "--no-model", "--pairs", "12", "--max-frames", "90", "--paired", "6", "--json", str(out),
               "--data", str(data_dir), "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "identity (content)" in text and "style, held-out contents" in text
    assert "plant loco" in text and "paired error by target style (6 dataset-2 cases" in text
    res = json.loads(out.read_text())
    assert [r["name"] for r in res["rows"]] == ["identity (content)", "copy style clip", "real val clips"]
    assert res["n_paired"] == 6 and res["rows"][0]["paired"] == 1.0 and res["rows"][0]["planted_ratio"] == 1.0
    assert res["classifiers"]["content_val"] == tiny_models.report["content_val"]
    assert os.path.basename(res["classifier_cache"]).startswith("classifiers-")
    assert main(["eval", "--pairs", "1", "--no-model"]) == 2


def test_eval_cli_eval_data_folder_and_score(tiny_models, motion_dataset, data_dir, dataset_cache_dir, tmp_path,
                                            monkeypatch, capsys):
    """Pairs from any folder of labelled BVH files; `--score` classifies arbitrary files."""
    from umsd_live.runtime.cli import main

    monkeypatch.setenv("UMSD_CACHE", str(dataset_cache_dir))
    key = C.cache_key(C.dataset_items(motion_dataset), C.ClassifierConfig())
    tiny_models.save(C.cache_dir() / f"classifiers-{key}.pt", key)
    held = tmp_path / "held"
    held.mkdir()
    names = ["dataset-2_walk_normal_007.bvh", "dataset-2_walk_elderly_006.bvh", "dataset-2_run_active_007.bvh",
             "dataset-2_wave-left-hand_feminine_007.bvh", "dataset-2_run_normal_006.bvh"]
    for n in names:  # links, not copies: the data stays where it is
        (held / n).symlink_to(data_dir / "bandai" / "dataset-2" / n)
    out = tmp_path / "held.json"
    assert main(["eval", "--no-model", "--eval-data", str(held), "--pairs", "8", "--json", str(out),
                 "--data", str(data_dir), "--no-progress"]) == 0
    res = json.loads(out.read_text())
    used = {p[k] for p in res["pairs"] for k in ("content_clip", "style_clip", "reference_clip")}
    assert used <= set(names)
    assert res["rows"][-1]["n"] == len(names)  # the "real" row scores the folder's clips
    capsys.readouterr()
    assert main(["eval", "--score", str(held / names[1]), "--data", str(data_dir), "--no-progress"]) == 0
    line = capsys.readouterr().out
    assert names[1] in line and "style:" in line and "skate" in line
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["eval", "--no-model", "--eval-data", str(empty), "--data", str(data_dir), "--no-progress"]) == 2
    assert "no labelled clips" in capsys.readouterr().err


def _fake_ground(monkeypatch, fn):
    import sys
    import types

    mod = types.ModuleType("umsd_live.model.motion.ground")
    mod.ground_motion = fn
    monkeypatch.setitem(sys.modules, "umsd_live.model.motion.ground", mod)


def test_grounded_transfer_decodes_grounds_and_encodes(motion_dataset, monkeypatch):
    """GroundedTransfer hands the ground stage the content and the output decoded from one start
    pose and scores what it returns: a pass-through ground changes nothing but float round-off,
    a ground that lowers the body shows in the positions; the real stage plants the feet."""
    from umsd_live.model.eval import metrics as M

    ds = motion_dataset
    i = next(k for k in ds.indices("val") if ds.clips[k].content == "walk")
    content = E.centre_crop(ds.features[i].vector(), 120)
    seen = []

    def passthrough(in_rot, in_root, rot, root, fps, settings=None):
        assert in_rot.shape == rot.shape == (len(content), 21, 4) and fps == 30.0
        seen.append(np.abs(in_root[0, [0, 2]] - root[0, [0, 2]]).max())
        return rot, root, None

    _fake_ground(monkeypatch, passthrough)
    assert E.grounding_available() is None
    out = E.GroundedTransfer(_noisy)(content, None, ds.clips[i], None)
    raw = _noisy(content, None, None, None)
    assert out.shape == raw.shape and seen and seen[0] < 1e-6  # the same start pose for both
    # re-encoding takes the heading from the (noisy) Hips, so the clip may turn as a whole about
    # the start: heights and the body-frame pose are what must survive
    a, b = M.world_positions(out), M.world_positions(raw)
    np.testing.assert_allclose(a[..., 1], b[..., 1], atol=1e-3)
    np.testing.assert_allclose(M.body_frame(a), M.body_frame(b), atol=1e-3)
    clean = M.world_positions(E.GroundedTransfer(E.identity_transfer)(content, None, ds.clips[i], None))
    np.testing.assert_allclose(clean, M.world_positions(content), atol=1e-3)  # real motion: exact

    _fake_ground(monkeypatch, lambda ir, iro, rot, root, fps, s=None: (rot, root - [0.0, 3.0, 0.0], None))
    low = M.world_positions(E.GroundedTransfer(E.identity_transfer)(content, None, ds.clips[i], None))
    np.testing.assert_allclose(low, M.world_positions(content) - np.array([0.0, 3.0, 0.0]), atol=1e-3)
    monkeypatch.setitem(__import__("sys").modules, "umsd_live.model.motion.ground", None)
    assert "ground" in E.grounding_available()
    monkeypatch.undo()

    # the real stage on a glide (the walk's first pose carried along its root track): the
    # performer's plants come back
    def glide(c, s, ci, si):
        g = np.repeat(c[:1], len(c), 0)
        g[:, D_ROT:] = c[:, D_ROT:]
        return g

    inp = M.world_positions(content)
    raw = M.foot_stats(M.world_positions(glide(content, None, None, None)), inp, 30.0)
    got = M.foot_stats(M.world_positions(E.GroundedTransfer(glide)(content, None, ds.clips[i], None)), inp, 30.0)
    assert raw.planted_out == 0 and got.planted_out > 0.5 * got.planted_in
    assert got.slide_out / got.slide_n < raw.slide_out / raw.slide_n / 4


def test_eval_cli_grounds_the_content_root_row_only(tiny_models, motion_dataset, data_dir, dataset_cache_dir,
                                                    tmp_path, monkeypatch):
    """`umsd eval` with a model: the content-root row is grounded (GroundedTransfer), the
    model-root row stays the network's output, --no-ground grounds neither. The model is a
    stand-in (noisy joints) so that the wiring is tested without sampling."""
    from umsd_live.model.eval import transfer as T
    from umsd_live.runtime.cli import main

    monkeypatch.setenv("UMSD_CACHE", str(dataset_cache_dir))
    key = C.cache_key(C.dataset_items(motion_dataset), C.ClassifierConfig())
    tiny_models.save(C.cache_dir() / f"classifiers-{key}.pt", key)
    ckpt = tmp_path / "fake.pt"
    ckpt.write_bytes(b"stand-in")

    class Fake:
        def __init__(self, *a, root="content", **k):
            self.root = root

        def __call__(self, content, style, ci, si):
            return _noisy(content, style, ci, si)

        def with_root(self, r):
            return Fake(root=r)

    grounded = []
    monkeypatch.setattr(T, "load_model", lambda path=None: (None, None, None))
    monkeypatch.setattr(T, "ModelTransfer", lambda model, stats, steps, seed, root, *a, **k: Fake(root=root))
    monkeypatch.setattr(E, "GroundedTransfer", lambda fn: grounded.append(fn.root) or fn)
    args = ["eval", "--checkpoint", str(ckpt), "--pairs", "4", "--paired", "2", "--max-frames", "60",
            "--data", str(data_dir), "--no-progress"]
    out = tmp_path / "e.json"
    assert main(args + ["--json", str(out)]) == 0
    names = [r["name"] for r in json.loads(out.read_text())["rows"][:2]]
    assert names[0].endswith("content root, grounded") and names[1].endswith("model root")
    assert grounded == ["content"] and json.loads(out.read_text())["grounded"] is True
    assert main(args + ["--no-ground", "--json", str(out)]) == 0
    assert grounded == ["content"] and json.loads(out.read_text())["grounded"] is False
