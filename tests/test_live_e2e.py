"""End to end through the real CLI: `umsd live` in its own process, BVH replay -> stylizer ->
ZeroMQ, subscribers here (another process), clean shutdown at --duration and on SIGTERM."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zmq

from umsd_live.adapters.pose_schema import decode_pose, decode_skeleton
from umsd_live.model.motion.reader import read_canonical
from umsd_live.model.motion.skeleton import JOINTS

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("UMSD_DATA", REPO.parent / "shared" / "data"))
CLIP = DATA / "bandai" / "dataset-1" / "dataset-1_walk_normal_001.bvh"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_is_free(port: int) -> bool:
    """No listener on the port (SO_REUSEADDR: connections in TIME_WAIT do not count)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
            s.listen()
        except OSError:
            return False
    return True


def start_live(args: list[str], log: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", "umsd_live.runtime.cli", "live", *args], cwd=REPO, env=env,
                            stdout=open(log, "w"), stderr=subprocess.STDOUT)


def wait_for_text(log: Path, text: str, proc: subprocess.Popen, timeout: float = 30.0) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if text in log.read_text():
            return
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    raise AssertionError(f"{text!r} not printed; log:\n{log.read_text()}")


def sub(ctx: zmq.Context, endpoint: str) -> zmq.Socket:
    s = ctx.socket(zmq.SUB)
    s.setsockopt(zmq.LINGER, 0)
    s.setsockopt(zmq.SUBSCRIBE, b"pose.v1.")
    s.setsockopt(zmq.SUBSCRIBE, b"skeleton.v1.")
    s.connect(endpoint)
    return s


@pytest.mark.skipif(not CLIP.exists(), reason=f"dataset clip missing: {CLIP}")
def test_bvh_replay_to_zmq_end_to_end(tmp_path):
    port = free_port()
    endpoint = f"tcp://127.0.0.1:{port}"
    log = tmp_path / "live.log"
    ctx = zmq.Context()
    early = sub(ctx, endpoint)  # connects before the server binds; ZeroMQ retries
    proc = start_live(["--input", f"bvh:{CLIP}", "--passthrough", "--duration", "5", "--zmq-pub", endpoint,
                       "--http-port", "0", "--osc-control-port", "0", "--vmc-out", "off",
                       "--record", str(tmp_path / "rec"), "--stats-every", "1"], log)
    late = None
    got = {"early": [], "late": []}
    skel = {"early": None, "late": None}
    first_late = []
    poller = zmq.Poller()
    poller.register(early, zmq.POLLIN)
    try:
        wait_for_text(log, "running", proc)
        t_run = time.monotonic()
        while proc.poll() is None or poller.poll(0):
            if late is None and time.monotonic() - t_run > 2.0:
                late = sub(ctx, endpoint)  # a late subscriber must still learn the skeleton
                poller.register(late, zmq.POLLIN)
            for s, _ in poller.poll(100):
                who = "early" if s is early else "late"
                parts = s.recv_multipart()
                t_recv = time.time()
                if who == "late" and len(first_late) < 10:
                    first_late.append(parts[0])
                if parts[0].startswith(b"skeleton.v1."):
                    skel[who] = decode_skeleton(parts)
                else:
                    got[who].append((decode_pose(parts), t_recv))
            if time.monotonic() - t_run > 30:
                raise AssertionError("server did not stop at --duration")
        rc = proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        early.close()
        if late is not None:
            late.close()
        ctx.term()
    out = log.read_text()
    assert rc == 0, out
    assert "every socket closed" in out and "[a0] bvh" in out
    assert port_is_free(port)  # the PUB socket was really closed (no listener left)

    clip = read_canonical(str(CLIP))
    T = clip.num_frames
    frames = [m for m, _ in got["early"]]
    # at least half of the 150 due (a busy CI machine published 76 % of another 30 fps replay)
    assert len(frames) >= 5 * 30 * 0.5, f"only {len(frames)} frames in 5 s at 30 fps"
    # pass-through: every published pose is exactly a clip frame, in order (loop wraps)
    idx = []
    for m in frames:
        err = np.abs(clip.rot - m.rot[None]).max(axis=(1, 2))
        k = int(err.argmin())
        assert err[k] < 1e-5, f"seq {m.seq}: rotation is no clip frame (err {err[k]:.2g})"
        idx.append(k)
    steps = np.diff(idx) % T
    assert (steps == 1).mean() > 0.95, f"frame order broken: {np.unique(steps, return_counts=True)}"
    assert np.all(np.diff([m.seq for m in frames]) == 1)
    assert skel["early"] is not None and skel["early"].joints == JOINTS
    assert skel["late"] is not None, "late subscriber never got the skeleton message"
    assert b"skeleton.v1.a0" in first_late[:5], first_late  # answered on subscribe, not after seconds
    assert len(got["late"]) > 30

    lat_pub = np.array([(m.t_pub - m.t_src) * 1e3 for m in frames])
    lat_recv = np.array([(tr - m.t_src) * 1e3 for m, tr in got["early"]])
    assert (lat_pub >= 0).all() and np.isfinite(lat_recv).all()
    print(json.dumps({"ingest_to_publish_ms": {"median": float(np.median(lat_pub)),
                                               "p99": float(np.percentile(lat_pub, 99))},
                      "ingest_to_subscriber_ms": {"median": float(np.median(lat_recv)),
                                                  "p99": float(np.percentile(lat_recv, 99))},
                      "frames": len(frames)}))

    # the recorder wrote the styled and input streams as BVH (pass-through: identical to the clip)
    rec = read_canonical(str(tmp_path / "rec" / "a0_styled.bvh"))
    assert rec.num_frames >= len(frames) - 5
    k0 = int(np.abs(np.abs((clip.rot * rec.rot[:1]).sum(-1)) - 1.0).max(axis=1).argmin())
    n = min(T - k0, rec.num_frames)
    dots = np.abs((rec.rot[:n] * clip.rot[k0:k0 + n]).sum(-1))  # same rotations, up to quaternion sign
    assert n > 20 and dots.min() > 1 - 1e-6, (k0, dots.min())


def test_sigterm_shuts_down_cleanly(tmp_path):
    http = free_port()
    zport = free_port()
    log = tmp_path / "live.log"
    proc = start_live(["--http-port", str(http), "--zmq-pub", f"tcp://127.0.0.1:{zport}", "--osc-control-port", "0",
                       "--vmc-out", "off", "--passthrough", "--stats-every", "0"], log)
    try:
        wait_for_text(log, "running", proc)
        out = log.read_text()
        assert f"http://127.0.0.1:{http}/" in out and "TEST SIGNAL" in out and "pass-through" in out
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(15)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 0 and "every socket closed" in log.read_text()
    assert port_is_free(http) and port_is_free(zport)


def test_bad_input_spec_is_a_clear_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "umsd_live.runtime.cli", "live", "--input", "bvh:/no/such.bvh",
                        "--duration", "1", "--http-port", "0", "--osc-control-port", "0", "--zmq-pub", "off",
                        "--vmc-out", "off", "--passthrough"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "/no/such.bvh" in r.stderr
    r = subprocess.run([sys.executable, "-m", "umsd_live.runtime.cli", "live", "--zmq-pub", "tcp://0.0.0.0:5999",
                        "--duration", "1", "--http-port", "0", "--vmc-out", "off", "--passthrough"],
                       cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--bind-all" in r.stderr


def test_vmc_input_on_the_vmc_output_port_is_refused():
    r = subprocess.run([sys.executable, "-m", "umsd_live.runtime.cli", "live", "--input", "vmc:127.0.0.1:39539",
                        "--duration", "1", "--http-port", "0", "--osc-control-port", "0", "--zmq-pub", "off",
                        "--passthrough"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "feed back" in r.stderr


def test_two_worker_processes_serve_two_avatars(tmp_path):
    """`--workers 2` with the real model: both avatars' styled poses arrive, in order, and the
    server exits cleanly at --duration."""
    port = free_port()
    endpoint = f"tcp://127.0.0.1:{port}"
    log = tmp_path / "live.log"
    ctx = zmq.Context()
    s = sub(ctx, endpoint)
    proc = start_live(["--input", "demo", "--input", "demo", "--workers", "2", "--duration", "4", "--zmq-pub", endpoint,
                       "--http-port", "0", "--osc-control-port", "0", "--vmc-out", "off"], log)
    seqs: dict[str, list[int]] = {}
    try:
        wait_for_text(log, "running", proc, timeout=120)  # both shares compile their window graphs first
        t_run = time.monotonic()
        while proc.poll() is None or s.poll(0):
            if s.poll(100):
                parts = s.recv_multipart()
                if parts[0].startswith(b"pose.v1."):
                    m = decode_pose(parts)
                    assert np.isfinite(m.rot).all() and np.abs(np.linalg.norm(m.rot, axis=-1) - 1).max() < 1e-3
                    seqs.setdefault(parts[0].decode().rsplit(".", 1)[-1], []).append(m.seq)
            if time.monotonic() - t_run > 40:
                raise AssertionError("server did not stop at --duration")
        rc = proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        s.close()
        ctx.term()
    out = log.read_text()
    assert rc == 0, out
    assert "UMSD streaming model" in out and "2 shares of the avatars (this process and 1 worker processes)" in out, out
    assert "compiling the window graphs" in out, out
    assert set(seqs) == {"a0", "a1"}, seqs.keys()
    for name, q in seqs.items():
        assert len(q) >= 4 * 60 * 0.5, f"{name}: only {len(q)} poses in 4 s at 60 fps"
        assert np.all(np.diff(q) == 1), name
