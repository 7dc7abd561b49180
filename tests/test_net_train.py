"""`umsd train` on a handful of real clips: logs every term, checkpoints, resumes exactly, exports fp16."""
import argparse
import json

import pytest
import torch

from umsd_live.model.net import train
from umsd_live.model.net.checkpoint import CheckpointError, load_checkpoint

from conftest import TINY_NET, link_walk_clips

from floats import assert_close_ulps

torch.set_num_threads(1)
TINY = TINY_NET + "warmup = 50\nsteps = 4\nhops = [8, 16]\nlookaheads = [0, 4]\np_offline = 0.3\n"


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = link_walk_clips(tmp_path_factory.mktemp("data"))
    cfg = root / "tiny.toml"
    cfg.write_text(TINY)
    return root, cfg


def _run(out, data, cfg, *extra, monkeypatch=None):
    p = argparse.ArgumentParser()
    train.add_arguments(p)
    args = p.parse_args(["--config", str(cfg), "--out", str(out), "--data", str(data), "--threads", "1",
                         "--no-progress", *extra])
    return train.run(args)


def test_train_resume_is_exact_and_exports(data, tmp_path, monkeypatch):
    root, cfg = data
    monkeypatch.setenv("UMSD_CACHE", str(tmp_path / "cache"))
    assert _run(tmp_path / "a", root, cfg) == 0
    assert _run(tmp_path / "b", root, cfg, "--train-steps", "2") == 0
    assert _run(tmp_path / "b", root, cfg, "--resume", "--export", str(tmp_path / "exp" / "m.pt")) == 0
    a = torch.load(tmp_path / "a" / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "b" / "last.pt", weights_only=True)
    assert a["step"] == b["step"] == 4
    # an interrupted + resumed run equals an uninterrupted one
    # same batches and ops after the resume: identical on one CPU; 64 float32 ulps of each
    # tensor's size leave room for MKL's alignment-dependent gemm in the last steps, while a wrong
    # resume (another batch, a lost Adam moment) moves weights by about the learning rate
    for k, v in a["model"].items():
        assert_close_ulps(v, b["model"][k], 64, what=k)
    rows = [json.loads(x) for x in (tmp_path / "a" / "log.jsonl").read_text().splitlines()]
    tr = [r for r in rows if "val" not in r]
    assert [r["step"] for r in tr] == [0, 1, 2, 3]
    for r in tr:
        assert all(k in r for k in ("total", "dcc", "dsc", "pos", "vel", "foot", "lr", "hop", "lookahead"))
        assert r["total"] == pytest.approx(r["dcc"] + r["dsc"] + r["pos"] + r["vel"] + r["foot"], rel=1e-5)
    assert any("val" in r for r in rows)
    assert (tmp_path / "a" / "curve.png").stat().st_size > 1000
    m, c, st = load_checkpoint(tmp_path / "exp" / "m.pt")
    assert c.d_model == 16 and c.steps == 4
    meta = json.loads((tmp_path / "exp" / "m.json").read_text())
    assert meta["summary"]["steps"] == 4 and "umsd train" in meta["command"]
    assert (tmp_path / "exp" / "m_curve.png").is_file()
    assert "umsd train" in (tmp_path / "exp" / "m.md").read_text()


def test_refuses_existing_run_and_other_config(data, tmp_path, monkeypatch):
    root, cfg = data
    monkeypatch.setenv("UMSD_CACHE", str(tmp_path / "cache"))
    assert _run(tmp_path / "r", root, cfg, "--train-steps", "1") == 0
    assert _run(tmp_path / "r", root, cfg, "--train-steps", "1") == 2  # exists, no --resume
    other = tmp_path / "other.toml"
    other.write_text(TINY.replace("d_model = 16", "d_model = 32"))
    with pytest.raises(CheckpointError, match="d_model: 16 != 32"):
        _run(tmp_path / "r", root, other, "--resume")


def test_bad_config_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("d_model = 16\nwidht = 3\n")
    with pytest.raises(ValueError, match="bad.toml: unknown config keys: widht"):
        _run(tmp_path / "x", tmp_path, bad)
