"""A real install: the project built into a wheel, installed into a fresh virtual environment
(no editable checkout, no source tree on the path) and `umsd live` run from a folder outside
the source tree. It must serve the viewer (the page and every script it loads), publish pose
frames on ZeroMQ and load the packaged trained model."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zmq

from test_live_e2e import free_port, wait_for_text

REPO = Path(__file__).resolve().parents[1]
# what a user's checkout holds that is not the project: environments, build output, caches
NOT_SOURCE = shutil.ignore_patterns(".git", ".venv", "node_modules", "build", "dist", "*.egg-info", "__pycache__",
                                    ".pytest_cache", ".cache", "runs", "out")
# pip's words for "there is no index to install from" (no network, no local wheel of torch)
NO_INDEX = ("NewConnectionError", "Temporary failure in name resolution", "Network is unreachable",
            "No matching distribution found for torch")


def pip(venv_python: Path, *args: str, cwd: Path) -> None:
    r = subprocess.run([str(venv_python), "-m", "pip", *args], cwd=cwd, capture_output=True, text=True, timeout=900)
    if r.returncode != 0:
        out = r.stdout + r.stderr
        if any(w in out for w in NO_INDEX):
            pytest.skip(f"no package index reachable for pip {' '.join(args)}: {out.strip().splitlines()[-1]}")
        raise AssertionError(f"pip {' '.join(args)} failed:\n{out[-4000:]}")


def script_urls(index_html: str, fetch) -> list[str]:
    """What the page makes the browser load as code: <script src>, the import map's modules,
    and the modules viewer.js imports through the import map."""
    urls = re.findall(r'<script[^>]*\ssrc="([^"]+)"', index_html)
    imap = json.loads(re.search(r'<script type="importmap">(.*?)</script>', index_html, re.S).group(1))["imports"]
    urls = [u.removeprefix("./") for u in urls + [v for v in imap.values() if not v.endswith("/")]]
    for src in list(urls):
        for spec in re.findall(r"""^import[^'"]*['"]([^'"]+)['"]""", fetch(src), re.M):
            prefix = max((k for k in imap if spec.startswith(k)), key=len, default=None)
            if prefix is not None and prefix != spec:
                urls.append((imap[prefix] + spec[len(prefix):]).removeprefix("./"))
    return urls


@pytest.mark.slow
def test_wheel_installs_and_serves_from_another_folder(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(REPO, src, ignore=NOT_SOURCE, symlinks=True)  # a clean tree: no build/ or egg-info of ours
    wheels = tmp_path / "wheels"
    pip(Path(sys.executable), "wheel", "--no-deps", "-q", "-w", str(wheels), str(src), cwd=tmp_path)
    (wheel,) = wheels.glob("umsd_live-*.whl")

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    # torch first: the CPU build this machine's index keeps; the range in pyproject.toml is then
    # satisfied and pip never reaches for a CUDA build (as setup.sh does)
    pip(py, "install", "-q", "torch==2.13.0", cwd=tmp_path)
    pip(py, "install", "-q", str(wheel), cwd=tmp_path)

    away = tmp_path / "elsewhere"  # no source tree here or above: only the installed package
    away.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1")
    where = subprocess.run([str(py), "-c", "import umsd_live.runtime as r; print(r.__file__)"],
                           cwd=away, env=env, capture_output=True, text=True, timeout=120, check=True).stdout.strip()
    assert Path(where).is_relative_to(venv) and not Path(where).is_relative_to(REPO), where

    http, zport = free_port(), free_port()
    endpoint = f"tcp://127.0.0.1:{zport}"
    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.LINGER, 0)
    sub.setsockopt(zmq.SUBSCRIBE, b"pose.v1.")
    sub.connect(endpoint)  # before the server binds: ZeroMQ retries until it is there
    log = tmp_path / "live.log"
    proc = subprocess.Popen([str(venv / "bin" / "umsd"), "live", "--duration", "10", "--no-compile",
                             "--http-port", str(http), "--zmq-pub", endpoint, "--osc-control-port", "0",
                             "--vmc-out", "off", "--stats-every", "2"],
                            cwd=away, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT)
    poses, pages = [], {}
    try:
        wait_for_text(log, "running", proc, timeout=120)
        t_end = time.monotonic() + 40

        def fetch(path: str) -> str:
            with urllib.request.urlopen(f"http://127.0.0.1:{http}/{path}", timeout=10) as r:
                pages[path] = r.status
                return r.read().decode()

        index = fetch("")
        scripts = script_urls(index, fetch)
        for s in scripts:
            fetch(s)
        while proc.poll() is None or sub.poll(0):
            if sub.poll(100):
                topic, payload = sub.recv_multipart()
                poses.append((topic, msgpack.unpackb(payload)))
            assert time.monotonic() < t_end, "umsd live did not stop at --duration"
        rc = proc.wait(15)
    finally:
        if proc.poll() is None:
            proc.kill()
        sub.close()
        ctx.term()
    out = log.read_text()
    assert rc == 0, out
    assert "umsd live: stylizer = UMSD streaming model (default checkpoint)" in out, out
    assert f"viewer: open http://127.0.0.1:{http}/" in out and "every socket closed" in out, out

    assert pages[""] == 200 and "<title>UMSD Live viewer</title>" in index
    assert {"viewer.js", "vendor/three.module.js", "vendor/addons/controls/OrbitControls.js"} <= set(scripts), scripts
    assert all(status == 200 for status in pages.values()), pages

    # pose.v1 frames (README's ZeroMQ schema) from the trained model: 60 fps demo for ~10 s
    assert len(poses) >= 10 * 60 * 0.5, f"only {len(poses)} pose frames in 10 s"
    seqs = [m["seq"] for _, m in poses]
    assert all(t == b"pose.v1.a0" for t, _ in poses) and np.all(np.diff(seqs) == 1)
    rot = np.stack([np.frombuffer(m["rot"], "<f4").reshape(21, 4) for _, m in poses])
    assert np.isfinite(rot).all() and np.abs(np.linalg.norm(rot, axis=-1) - 1).max() < 1e-3
    assert {m["style"] for _, m in poses} <= set(out.split("styles: ", 1)[1].split("\n", 1)[0].split(", "))
    print(json.dumps({"wheel": wheel.name, "pose_frames": len(poses), "http": pages}))
