"""`umsd train` and `umsd distill` under `torchrun --nproc_per_node 2` on the CPU (gloo): the same
commands, one model trained by two processes (model/net/dist.py); short (two tiny runs)."""
import json
import os
import subprocess
import sys

import pytest
import torch

from umsd_live.model.net import dist

from conftest import TINY_NET, link_walk_clips

TINY = TINY_NET + """
warmup = 2
steps = 4
hops = [8, 16]
lookaheads = [0, 4]
p_offline = 0.3
residual = true
p_dcc = 0.3
p_dsc = 0.2
p_xfer = 0.5
xfer_align = "dtw"
"""


def _torchrun(tmp_path, *args, timeout=120):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "UMSD_CACHE": str(tmp_path / "cache")}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           *args]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)


def test_single_process_env_is_a_no_op(monkeypatch):
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    env, dev = dist.setup("cpu")
    assert not env.enabled and env.main and dev == torch.device("cpu")
    assert env.share(32) == 32 and env.seed(5) == 5
    assert dist.all_true(True, env, dev) and not dist.all_true(False, env, dev)
    assert dist.gather_objects({"a": 1}, env) == [{"a": 1}]
    assert dist.DistEnv(1, 2).share(5) == 3 and dist.DistEnv(1, 2).seed(5) == 5 + dist.SEED_STRIDE


# the second launch: resume the CLI run, then distil a student from it, in the same two processes
# (one process group, made here, so both commands join it instead of making their own)
DRIVER = """
import argparse, sys
import torch.distributed as td
from umsd_live.model.net import distill, train
td.init_process_group("gloo")
for mod, argv in ((train, sys.argv[1].split("|")), (distill, sys.argv[2].split("|"))):
    p = argparse.ArgumentParser()
    mod.add_arguments(p)
    assert mod.run(p.parse_args(argv)) == 0
td.destroy_process_group()
"""


def test_train_and_distill_under_torchrun_two_cpu_processes(tmp_path):
    root = link_walk_clips(tmp_path / "data")
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "run"
    common = ["--config", str(cfg), "--out", str(out), "--data", str(root), "--threads", "1", "--no-progress"]
    r = _torchrun(tmp_path, "-m", "umsd_live.runtime.cli", "train", *common, "--train-steps", "2")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "2 x 2 per process" in r.stderr
    assert torch.load(out / "last.pt", weights_only=True)["step"] == 2
    (tmp_path / "driver.py").write_text(DRIVER)
    d_out = tmp_path / "distill"
    t_args = [*common, "--resume", "--export", str(tmp_path / "m.pt")]
    d_args = ["--teacher", str(tmp_path / "m.pt"), "--out", str(d_out), "--data", str(root), "--train-steps", "3",
              "--pool", "8", "--teacher-steps", "2", "--window", "30", "--batch-size", "4", "--threads", "1",
              "--export", str(tmp_path / "s.pt")]
    r = _torchrun(tmp_path, str(tmp_path / "driver.py"), "|".join(t_args), "|".join(d_args))
    assert r.returncode == 0, r.stderr[-3000:]
    assert "resumed" in r.stderr
    obj = torch.load(out / "last.pt", weights_only=True)
    assert obj["step"] == 4 and obj["world_size"] == 2 and len(obj["rng_ranks"]) == 2
    # the two ranks draw different batches: their sampler states differ
    assert obj["rng_ranks"][0]["sampler"] != obj["rng_ranks"][1]["sampler"]
    rows = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    steps = [r["step"] for r in rows if "val" not in r]
    assert steps == [0, 1, 2, 3]  # one writer (rank 0), no duplicate rows after the resume
    assert all(torch.isfinite(torch.tensor(r["total"])) for r in rows if "val" not in r)
    assert (out / "command.txt").read_text().startswith("torchrun --nproc_per_node 2 umsd train")
    assert (tmp_path / "m.pt").is_file()
    s = torch.load(d_out / "last.pt", weights_only=True)
    assert s["step"] == 3 and s["world_size"] == 2 and len(s["rng_ranks"]) == 2
    assert (tmp_path / "s.pt").is_file()
