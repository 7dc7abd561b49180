"""`umsd distill` on a handful of real clips with a tiny teacher: the pool, the loss terms,
exact resume, the exported fp16 student (K-step schedules, style bank) that the runtime loads,
and a student with fewer MSM iterations than its teacher (--student-msm)."""
import argparse

import pytest
import torch

from umsd_live.model.net import distill, train
from umsd_live.model.net.checkpoint import load_checkpoint_obj, student_config_of
from umsd_live.model.net.config import UMSDConfig
from umsd_live.model.net.denoiser import UMSDNet
from umsd_live.model.net.diffusion import StudentConfig
from umsd_live.model.net.distill import make_student

from conftest import TINY_TEACHER, link_walk_clips

from floats import assert_close_ulps, assert_same_bits

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    root = tmp_path_factory.mktemp("distill")
    link_walk_clips(root / "data")
    (root / "tiny.toml").write_text(TINY_TEACHER)
    p = argparse.ArgumentParser()
    train.add_arguments(p)
    args = p.parse_args(["--config", str(root / "tiny.toml"), "--out", str(root / "t"), "--data", str(root / "data"),
                         "--threads", "1", "--no-progress", "--export", str(root / "teacher.pt")])
    assert train.run(args) == 0
    return root


def _distill(root, out, *extra):
    p = argparse.ArgumentParser()
    distill.add_arguments(p)
    args = p.parse_args(["--teacher", str(root / "teacher.pt"), "--out", str(out), "--data", str(root / "data"),
                         "--pool", "6", "--teacher-steps", "2", "--window", "30", "--batch-size", "3",
                         "--threads", "1", *extra])
    return distill.run(args)


def test_distill_resumes_exactly_and_exports_a_runtime_student(teacher, tmp_path, monkeypatch):
    monkeypatch.setenv("UMSD_CACHE", str(tmp_path / "cache"))
    assert _distill(teacher, tmp_path / "a", "--train-steps", "3", "--student-msm", "2") == 0
    assert _distill(teacher, tmp_path / "b", "--train-steps", "3", "--stop-at", "2", "--student-msm", "2") == 0
    assert torch.load(tmp_path / "b" / "last.pt", weights_only=True)["step"] == 2
    assert _distill(teacher, tmp_path / "b", "--train-steps", "3", "--student-msm", "2", "--resume",
                    "--export", str(tmp_path / "student.pt")) == 0
    a = torch.load(tmp_path / "a" / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "b" / "last.pt", weights_only=True)
    assert a["step"] == b["step"] == 3
    # interrupted + resumed == uninterrupted (same pool, same batches)
    # same batches and ops after the resume: identical on one CPU; 64 float32 ulps of each
    # tensor's size leave room for MKL's alignment-dependent gemm in the last steps, while a wrong
    # resume (another batch, a lost Adam moment) moves weights by about the learning rate
    for k, v in a["model"].items():
        assert_close_ulps(v, b["model"][k], 64, what=k)
    model, cfg, stats, obj = load_checkpoint_obj(tmp_path / "student.pt")
    assert cfg.n_msm == 2 and len(model.msm) == 2 and cfg.d_model == 16
    assert "student_timesteps" not in obj and obj["distill"]["student_msm"] == 2
    assert student_config_of(obj) == StudentConfig(((999,), (999, 500), (999, 749, 500, 250)), 1000, cfg.schedule)
    assert obj["distill"]["teacher_msm"] == 3 and set(obj["style_bank"]) == {"normal", "old"}
    # the runtime runs it
    import numpy as np

    from umsd_live.runtime.bench import demo_frames
    from umsd_live.runtime.stream import Stylizer

    sty = Stylizer.from_checkpoint(tmp_path / "student.pt", style="old")
    assert sty.distilled
    fr = demo_frames(1.0)
    st = sty.init_state()
    outs = []
    for i in range(len(fr)):
        o, st = sty.step(fr.slice(i, i + 1), st)
        outs.append(o)
    n = sum(len(o) for o in outs)
    assert n >= len(fr) - 2 and all(np.isfinite(o.rot).all() for o in outs)


def test_make_student_keeps_first_and_last_iterations():
    torch.manual_seed(0)
    t = UMSDNet(UMSDConfig(d_model=16, d_state=4, n_heads=2, d_time=8, n_msm=3)).eval()
    s = make_student(t, 2)
    assert s.config.n_msm == 2 and t.config.n_msm == 3
    ts, ss = t.state_dict(), s.state_dict()
    for k, v in ss.items():  # copied bits: the student's tensors are copies of the teacher's
        if k.startswith("msm.1."):
            assert_same_bits(v, ts["msm.2." + k[len("msm.1."):]], k)
        else:
            assert_same_bits(v, ts[k], k)
    assert make_student(t).config.n_msm == 3  # default: a copy of the teacher
    for bad in (0, 4, -1):
        with pytest.raises(ValueError, match="student-msm"):
            make_student(t, bad)


def test_paired_pool_rows_are_real_takes_on_the_content_timeline(teacher, tmp_path, monkeypatch):
    """--paired-share: the pool's paired rows hold a real take, not a teacher sample. dcc rows are
    the content itself (copied bits); transfer rows are the other style's take (the DTW warp
    itself is tested in test_net_residual.py); unpadded windows only; both kinds of run export."""
    monkeypatch.setenv("UMSD_CACHE", str(tmp_path / "cache"))
    import numpy as np

    from umsd_live.model.motion.dataset import load_dataset
    from umsd_live.model.net.checkpoint import load_checkpoint
    from umsd_live.model.net.paired_pool import build_paired_pool, merge_pools, paired_rows

    _, _, norm = load_checkpoint(teacher / "teacher.pt")
    ds = load_dataset(teacher / "data", progress=False)
    pool = build_paired_pool(norm, ds, 24, 30, 0, dcc_share=0.5, bs=8, progress=False)
    assert {k: tuple(v.shape) for k, v in pool.items()} == {
        "content": (24, 30, 88), "style": (24, 30, 63), "style_mask": (24, 30), "z": (24, 30, 88), "x0": (24, 30, 88),
        "style_label": (24,)}
    assert all(torch.isfinite(v.float()).all() for v in pool.values())
    old, normal = ds.styles.index("old"), ds.styles.index("normal")  # the walks' two styles
    assert set(pool["style_label"].tolist()) == {old, normal}
    same = (pool["x0"] == pool["content"]).flatten(1).all(1)  # (24,) dcc rows: the target is the content
    assert 4 <= int(same.sum()) <= 20
    xfer = ~same
    err = (pool["x0"][xfer] - pool["content"][xfer]).abs().mean().item()
    assert err > 0.05  # another style's take, not the content
    direct = build_paired_pool(norm, ds, 6, 30, 0, dcc_share=0.0, bs=8, progress=False, compose=False)
    assert not (direct["x0"] == direct["content"]).flatten(1).all(1).any()  # no dcc rows asked for
    merged = merge_pools({k: v[:5] for k, v in pool.items()}, pool)
    assert merged["x0"].shape[0] == 29 and (merged["x0"][5:] == pool["x0"]).all()  # copied rows, teacher's first
    teacher_rows = {k: v[:5] for k, v in pool.items() if k != "style_label"}  # a teacher sample has no label
    labels = merge_pools(teacher_rows, pool)["style_label"]
    assert (labels[:5] == -1).all() and (labels[5:] == pool["style_label"]).all()
    assert paired_rows(0.75, 100) == 300 and paired_rows(0.0, 100) == 0
    with pytest.raises(ValueError, match="paired-share"):
        paired_rows(1.0, 10)
    # a run on real pairs only (no teacher pool) and a mixed one both train and export
    assert _distill(teacher, tmp_path / "p", "--train-steps", "2", "--paired-share", "1", "--paired-example-balance",
                    "--export", str(tmp_path / "ps.pt")) == 0
    assert not (tmp_path / "p" / "pool.pt").exists()
    obj = torch.load(tmp_path / "ps.pt", weights_only=True)
    assert obj["distill"]["paired_share"] == 1.0 and obj["distill"]["paired_example_balance"] is True
    with pytest.raises(ValueError, match="paired-share"):
        _distill(teacher, tmp_path / "bad", "--train-steps", "2", "--paired-share", "1.5")
    assert _distill(teacher, tmp_path / "m", "--train-steps", "2", "--paired-share", "0.5") == 0
    assert torch.load(tmp_path / "m" / "paired_pool.pt", weights_only=True)["x0"].shape[0] == 6
    assert all(np.isfinite(v.float().numpy()).all() for v in obj["model"].values())


def test_analogy_rows_join_the_paired_pool_and_the_run_exports(teacher, tmp_path, monkeypatch):
    """--analogy-share: rows that put one dataset's style delta on the other's performer
    (paired_pool.build_analogy_rows, tested on their own in test_motion_analogy.py) are that share
    of the paired pool, saved for --resume and recorded in the export; bad uses are one-line errors."""
    monkeypatch.setenv("UMSD_CACHE", str(tmp_path / "cache"))
    with pytest.raises(ValueError, match="analogy-share needs --paired-share"):
        _distill(teacher, tmp_path / "a", "--train-steps", "1", "--analogy-share", "0.25")
    with pytest.raises(ValueError, match="analogy-share must be in"):
        _distill(teacher, tmp_path / "b", "--train-steps", "1", "--paired-share", "1", "--analogy-share", "1")
    with pytest.raises(ValueError, match="analogy rows: no normal take"):  # the fixture's walks are dataset-2's only
        _distill(teacher, tmp_path / "c", "--train-steps", "1", "--paired-share", "1", "--analogy-share", "0.25")
    data = link_walk_clips(tmp_path / "two", ["dataset-1_walk_normal_001.bvh", "dataset-1_walk_old_001.bvh",
                                              "dataset-1_run_old_001.bvh"] +
                           [f"dataset-2_walk_{s}_{k:03d}.bvh" for s in ("normal", "elderly") for k in (1, 2)])
    assert _distill(teacher, tmp_path / "d", "--train-steps", "2", "--paired-share", "1", "--analogy-share", "0.5",
                    "--data", str(data), "--export", str(tmp_path / "d.pt")) == 0
    paired = torch.load(tmp_path / "d" / "paired_pool.pt", weights_only=True)
    an = torch.load(tmp_path / "d" / "analogy_pool.pt", weights_only=True)
    assert an["x0"].shape[0] == paired["x0"].shape[0] == 6  # half of the merged pool
    assert torch.load(tmp_path / "d.pt", weights_only=True)["distill"]["analogy_share"] == 0.5


def test_style_bank_takes_the_walk_of_the_dataset_recording_the_style_most(tmp_path):
    """build_style_bank: for a style both datasets record, the example is a walk of the one with
    more training clips of it (dataset-2's 8 takes per content), whatever the clip order; a
    style only one dataset records keeps that dataset's walk."""
    from conftest import link_walk_clips
    from umsd_live.model.motion.dataset import load_dataset
    from umsd_live.model.net.distill import BANK_FRAMES, build_style_bank

    files = [f"dataset-2_walk_{s}_{k:03d}.bvh" for s in ("normal", "elderly") for k in (1, 2, 3)] + \
        [f"dataset-1_walk_{s}_001.bvh" for s in ("normal", "old", "proud")]
    root = link_walk_clips(tmp_path, files)
    ds = load_dataset(root, cache_dir=root / "cache", progress=False)
    assert set(ds.indices("train")) == set(range(len(ds.clips)))
    bank = build_style_bank(ds)
    assert set(bank) == {"normal", "old", "proud"}

    def source(style):  # the clip whose middle BANK_FRAMES frames the bank holds
        for i, c in enumerate(ds.clips):
            _, pos = ds.clip_tensors(i)
            a = max(0, (pos.shape[0] - BANK_FRAMES) // 2)
            if c.style == style and pos[a:a + BANK_FRAMES].shape == bank[style].shape and \
                    torch.allclose(torch.as_tensor(pos[a:a + BANK_FRAMES]).half().float(), bank[style].float()):
                return c.path.rsplit("/", 1)[-1]
    assert source("old") == "dataset-2_walk_elderly_001.bvh"  # not dataset-1's, first in clip order
    assert source("normal") == "dataset-2_walk_normal_001.bvh"
    assert source("proud") == "dataset-1_walk_proud_001.bvh"
