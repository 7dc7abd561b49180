"""--hold-out-styles (the unseen-styles measure): `umsd train` and `umsd distill` on real clips with
a tiny network never draw a clip of a held-out style, record what they held out, refuse a teacher
that saw other styles, and benchmarks/unseen_styles.py builds its cases from the right takes."""
import argparse
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from umsd_live.model.motion.dataset import HELD, held_styles, hold_out_styles, load_dataset
from umsd_live.model.net import distill, train

from conftest import TINY_TEACHER, link_walk_clips

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import unseen_styles  # noqa: E402

torch.set_num_threads(1)
FILES = [f"dataset-2_walk_{s}_{k:03d}.bvh" for s in ("normal", "elderly", "feminine") for k in (1, 2, 8)]


@pytest.fixture(scope="module")
def held_teacher(tmp_path_factory):
    root = tmp_path_factory.mktemp("hold_out")
    link_walk_clips(root / "data", FILES)
    (root / "tiny.toml").write_text(TINY_TEACHER)
    p = argparse.ArgumentParser()
    train.add_arguments(p)
    args = p.parse_args(["--config", str(root / "tiny.toml"), "--out", str(root / "t"), "--data", str(root / "data"),
                         "--threads", "1", "--no-progress", "--export", str(root / "teacher.pt"),
                         "--hold-out-styles", "Feminine"])
    assert train.run(args) == 0
    return root


def _distill(root, out, *extra, teacher="teacher.pt"):
    p = argparse.ArgumentParser()
    distill.add_arguments(p)
    args = p.parse_args(["--teacher", str(root / teacher), "--out", str(out), "--data", str(root / "data"),
                         "--pool", "6", "--teacher-steps", "2", "--window", "30", "--batch-size", "3",
                         "--threads", "1", *extra])
    return distill.run(args)


def test_hold_out_moves_every_clip_of_the_styles_out_of_both_splits(held_teacher):
    ds = load_dataset(held_teacher / "data", progress=False)
    fem = [i for i, c in enumerate(ds.clips) if c.style == "feminine"]
    assert len(fem) == 3 and {ds.clips[i].split for i in fem} == {"train", "val"}
    h = hold_out_styles(ds, held_styles(" feminine ,"))
    assert [h.clips[i].split for i in fem] == [HELD] * 3
    assert not {h.clips[i].style for i in h.indices("train") + h.indices("val")} & {"feminine"}
    assert len(h.indices("train")) == len(ds.indices("train")) - 2  # takes 1 and 2; take 8 was val
    # the stats are those of the remaining training frames, not the full split's
    rows = np.concatenate([np.arange(h.offsets[i], h.offsets[i + 1]) for i in h.indices("train")])
    np.testing.assert_allclose(h.stats.motion_mean, ds.motion[rows].mean(0), rtol=1e-4, atol=1e-5)
    assert np.abs(h.stats.motion_mean - ds.stats.motion_mean).max() > 1e-3
    assert ds.clips[fem[0]].split != HELD  # the dataset itself is untouched
    assert held_styles("elderly") == ["old"]  # the file's word maps to the shared vocabulary
    with pytest.raises(ValueError, match="bogus"):
        held_styles("angry,bogus")
    with pytest.raises(ValueError, match="normal"):
        hold_out_styles(ds, ["normal"])


def test_teacher_and_student_never_see_a_held_out_style(held_teacher, tmp_path, monkeypatch):
    monkeypatch.setenv("UMSD_CACHE", str(tmp_path / "cache"))
    t = torch.load(held_teacher / "teacher.pt", weights_only=True)
    assert t["hold_out_styles"] == ["feminine"]
    ds = load_dataset(held_teacher / "data", progress=False)
    rows = np.concatenate([np.arange(ds.offsets[i], ds.offsets[i + 1]) for i in ds.indices("train")
                           if ds.clips[i].style != "feminine"])
    np.testing.assert_allclose(t["stats"]["motion_mean"], ds.motion[rows].mean(0), rtol=1e-4, atol=1e-5)
    out = tmp_path / "s"
    assert _distill(held_teacher, out, "--train-steps", "2", "--paired-share", "1", "--paired-dcc", "0.3",
                    "--hold-out-styles", "feminine", "--export", str(tmp_path / "s.pt")) == 0
    pool = torch.load(out / "paired_pool.pt", weights_only=True)
    fem = ds.styles.index("feminine")
    labels = set(pool["style_label"].tolist())
    assert labels and fem not in labels  # no target of the held-out style ...
    # ... and no style example from one of its clips (each example window is found in the data)
    norm_style = (ds.style_pos - t["stats"]["style_mean"]) / np.asarray(t["stats"]["style_std"])
    owner = np.repeat(np.arange(len(ds.clips)), np.diff(ds.offsets))
    for w in pool["style"][:, 0].numpy():
        hit = np.flatnonzero(np.abs(norm_style - w).max(1) < 1e-4)
        assert hit.size and not any(ds.clips[owner[k]].style == "feminine" for k in hit)
    s = torch.load(tmp_path / "s.pt", weights_only=True)
    assert s["distill"]["hold_out_styles"] == ["feminine"] and "feminine" not in s["style_bank"]
    assert set(s["style_bank"]) == {"normal", "old"}


def test_distill_refuses_a_teacher_that_held_out_other_styles(held_teacher, tmp_path, monkeypatch):
    monkeypatch.setenv("UMSD_CACHE", str(tmp_path / "cache"))
    # umsd train: a resume keeps the held-out styles, and --init from weights that saw them is refused
    p = argparse.ArgumentParser()
    train.add_arguments(p)
    base = ["--config", str(held_teacher / "tiny.toml"), "--data", str(held_teacher / "data"), "--threads", "1",
            "--no-progress"]
    with pytest.raises(ValueError, match="held out feminine, this run --hold-out-styles .none"):
        train.run(p.parse_args(base + ["--out", str(held_teacher / "t"), "--resume"]))
    assert train.run(p.parse_args(base + ["--out", str(tmp_path / "all"), "--export", str(tmp_path / "all.pt")])) == 0
    with pytest.raises(ValueError, match="held out no style, this run --hold-out-styles feminine"):
        train.run(p.parse_args(base + ["--out", str(tmp_path / "i"), "--init", str(tmp_path / "all.pt"),
                                       "--hold-out-styles", "feminine"]))
    with pytest.raises(ValueError, match="held out feminine"):  # the teacher never saw feminine: say so
        _distill(held_teacher, tmp_path / "a", "--train-steps", "1", "--paired-share", "1")
    with pytest.raises(ValueError, match="held out feminine"):
        _distill(held_teacher, tmp_path / "b", "--train-steps", "1", "--paired-share", "1", "--hold-out-styles", "old")
    with pytest.raises(ValueError, match="--init"):
        _distill(held_teacher, tmp_path / "c", "--train-steps", "1", "--paired-share", "1",
                 "--hold-out-styles", "feminine", "--init", str(held_teacher / "teacher.pt"))
    assert not (tmp_path / "a" / "last.pt").exists()


def test_unseen_style_cases_are_dataset1_takes_of_one_content(motion_dataset):
    ds = motion_dataset
    cases = unseen_styles.style_cases(ds, ["angry", "proud"])
    assert len(cases) >= 16  # dataset-1's ten grid contents, less any without a normal take
    for c in cases:
        i, ex, tg = ds.clips[c.content], ds.clips[c.style], ds.clips[c.target]
        assert (i.dataset, ex.dataset, tg.dataset) == ("dataset-1",) * 3
        assert i.style == "normal" and tg.style == ex.style and tg.content == i.content
        assert ex.content != i.content and c.second == -1
    assert {ds.clips[c.target].style for c in cases} == {"angry", "proud"}
    assert unseen_styles.style_cases(ds, ["angry"], seed=0) == unseen_styles.style_cases(ds, ["angry"], seed=0)


def test_the_command_line_says_what_was_wrong_in_one_line(tmp_path, capsys):
    from umsd_live.runtime.cli import main

    assert main(["train", "--hold-out-styles", "angry,bogus", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("umsd train: --hold-out-styles: unknown style 'bogus'")
    assert main(["distill", "--hold-out-styles", "angry", "--paired-share", "1", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "held out none" in err and "Traceback" not in err
    assert not (tmp_path / "t" / "last.pt").exists() and not (tmp_path / "d" / "last.pt").exists()
