"""Headless Chromium (Debian's /usr/bin/chromium via playwright-core) opens the viewer of a
real `umsd live`: both skeletons move, the latency readout is a number, a BVH written by the
project loads through three.js's BVHLoader, and the page reconnects after a server restart."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from umsd_live.adapters.demo import DemoWalk
from umsd_live.model.motion.bvh import write_bvh
from umsd_live.model.motion.skeleton import Motion, canonical_to_bvh

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = Path("/usr/bin/chromium")
PLAYWRIGHT = REPO / "node_modules" / "playwright-core"
NODE = shutil.which("node")
SCRIPT = REPO / "tests" / "browser" / "viewer_test.mjs"

missing = [what for what, ok in (("/usr/bin/chromium (apt-get install chromium)", CHROMIUM.exists()),
                                 ("node_modules/playwright-core (npm ci at the repo root)", PLAYWRIGHT.exists()),
                                 ("node", NODE is not None)) if not ok]
pytestmark = pytest.mark.skipif(bool(missing), reason="browser test needs " + ", ".join(missing))


def start_server(port: int, log: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1")
    p = subprocess.Popen([sys.executable, "-m", "umsd_live.runtime.cli", "live", "--http-port", str(port), "--zmq-pub", "off",
                          "--vmc-out", "off", "--osc-control-port", "0", "--stats-every", "0", "--duration", "60"],
                         cwd=REPO, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT)
    t_end = time.monotonic() + 120  # the default compiles the window graphs first (~30 s on a cold cache)
    while "running" not in log.read_text():
        if p.poll() is not None or time.monotonic() > t_end:
            raise AssertionError("umsd live did not start:\n" + log.read_text())
        time.sleep(0.05)
    return p


def test_viewer_in_headless_chromium(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    # a BVH written by the project's own writer (canonical skeleton, two seconds of the demo walk)
    walk = DemoWalk()
    fr = [walk.pose(k / 30) for k in range(60)]
    mo = Motion(np.stack([f[0] for f in fr]).astype(np.float64), np.stack([f[1] for f in fr]).astype(np.float64),
                30.0, "demo")
    bvh = tmp_path / "demo_walk.bvh"
    write_bvh(bvh, canonical_to_bvh(mo))
    out = Path(os.environ.get("UMSD_SCREENSHOTS", tmp_path))
    out.mkdir(parents=True, exist_ok=True)

    servers = [start_server(port, tmp_path / "live1.log")]
    # the main job runs the committed streaming model, not the pass-through fallback
    assert "stylizer = UMSD streaming model" in (tmp_path / "live1.log").read_text()
    node = subprocess.Popen([NODE, str(SCRIPT), f"http://127.0.0.1:{port}/", str(bvh), str(out), "--restart"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    phases = {}
    try:
        for line in node.stdout:
            line = line.strip()
            if not line.startswith("{"):
                continue
            msg = json.loads(line)
            phases[msg["phase"]] = msg
            if msg["phase"] == "ready_for_restart":  # restart the server on the same port
                servers[0].terminate()
                assert servers[0].wait(15) == 0
                time.sleep(0.5)
                servers.append(start_server(port, tmp_path / "live2.log"))
        rc = node.wait(60)
    finally:
        if node.poll() is None:
            node.kill()
        for p in servers:
            if p.poll() is None:
                p.terminate()
                p.wait(15)
    print(json.dumps(phases.get("checks", {}), default=str)[:2000])
    assert "fail" not in phases, phases.get("fail")
    assert rc == 0 and phases["done"]["ok"]
    c = phases["checks"]
    assert c["webgl"] and c["moved_cm"] > 1.0 and c["screenshots_differ"]
    assert c["latency_is_number"] and float(c["latency_text"]) >= 0
    assert c["input_centre_x"] < 0 < c["styled_centre_x"]  # side by side
    assert c["bvh"]["bones"] >= 21 and c["bvh"]["duration"] == pytest.approx(59 / 30, abs=0.05)
    assert c["testSignalShown"]  # the demo input is labelled as a test signal in the page
    assert phases["reconnected"]["connects"] >= 2
    for name in ("viewer_1.png", "viewer_2.png", "viewer_bvh.png"):
        assert (out / name).stat().st_size > 10_000
