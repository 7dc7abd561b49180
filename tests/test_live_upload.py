"""A BVH file from the user's disk becomes a live avatar: the chunked upload over the viewer's
WebSocket (adapters/upload.py, driven by adapters/ws_io.py) against a real `umsd live` process,
from Python over a real loopback socket and from the page's file input in headless Chromium
(tests/browser/upload_test.mjs)."""
from __future__ import annotations

import asyncio
import glob
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from websockets.asyncio.client import connect

from umsd_live.adapters.upload import MAX_UPLOAD_BYTES, chunks, encode_chunk
from umsd_live.model.motion.reader import read_canonical

REPO = Path(__file__).resolve().parents[1]
WALKS = sorted(glob.glob("/work/shared/data/**/*walk*.bvh", recursive=True))
CHROMIUM = Path("/usr/bin/chromium")
NODE = shutil.which("node")
SCRIPT = REPO / "tests" / "browser" / "upload_test.mjs"
pytestmark = pytest.mark.skipif(not WALKS, reason="no walk BVH under /work/shared/data")


def free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("upload")
    server_tmp = tmp / "server_tmp"  # the server's TMPDIR: where its private upload folder goes
    server_tmp.mkdir()
    port, log = free_port(), tmp / "live.log"
    (tmp / "live.toml").write_text("max_load = 10.0\n")  # a busy shared machine must not refuse the avatars
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONFAULTHANDLER="1", OMP_NUM_THREADS="1", TMPDIR=str(server_tmp))
    p = subprocess.Popen([sys.executable, "-m", "umsd_live.runtime.cli", "live", "--config", str(tmp / "live.toml"),
                          "--passthrough", "--input", "demo", "--http-port", str(port),
                          "--zmq-pub", f"tcp://127.0.0.1:{free_port()}",
                          "--vmc-out", f"127.0.0.1:{free_port(socket.SOCK_DGRAM)}", "--osc-control-port", "0",
                          "--stats-every", "0", "--duration", "300"],
                         cwd=REPO, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT)
    t_end = time.monotonic() + 120
    while "running" not in log.read_text():
        if p.poll() is not None or time.monotonic() > t_end:
            p.kill()
            raise AssertionError("umsd live did not start:\n" + log.read_text())
        time.sleep(0.05)
    info = {"port": port, "log": log, "tmp": tmp, "server_tmp": server_tmp, "proc": p}
    yield info
    p.terminate()
    info["rc"] = p.wait(30)


async def _upload(ws, frames: list[bytes], timeout: float = 60.0) -> tuple[dict, list[dict]]:
    """Send the chunks, then read until the upload's ack/error; -> (reply, messages seen meanwhile)."""
    for f in frames:
        await ws.send(f)
    seen, t_end = [], time.monotonic() + timeout
    while True:
        m = json.loads(await asyncio.wait_for(ws.recv(), max(0.1, t_end - time.monotonic())))
        if m.get("op") == "upload" and m["type"] in ("ack", "error"):
            return m, seen
        seen.append(m)


async def _poses(ws, seconds: float) -> dict[str, list[int]]:
    """avatar -> the seqs of its pose frames received in `seconds`."""
    out: dict[str, list[int]] = {}
    t_end = time.monotonic() + seconds
    while (left := t_end - time.monotonic()) > 0:
        try:
            m = json.loads(await asyncio.wait_for(ws.recv(), left))
        except asyncio.TimeoutError:
            break
        if m["type"] == "pose":
            out.setdefault(m["avatar"], []).append(m["seq"])
    return out


def test_a_walk_uploaded_over_the_websocket_becomes_a_streaming_avatar(live):
    path = WALKS[0]
    data = Path(path).read_bytes()
    motion = read_canonical(path)

    async def scenario():
        url = f"ws://127.0.0.1:{live['port']}/ws"
        async with connect(url) as ws:
            hello = json.loads(await ws.recv())
            frames = chunks("t1", "my walk.bvh", data, avatar="mine")
            reply, seen = await _upload(ws, frames)
            poses = await _poses(ws, 3.0)
        async with connect(url) as ws2:  # a new viewer's hello lists it
            hello2 = json.loads(await ws2.recv())
        return hello, len(frames), reply, seen, poses, hello2

    hello, n_frames, reply, seen, poses, hello2 = asyncio.run(scenario())
    print(f"{os.path.basename(path)}: {len(data)} bytes in {n_frames} chunks -> {reply}")
    assert [a["avatar"] for a in hello["avatars"]] == ["a0"]
    assert n_frames == -(-len(data) // (48 * 1024))
    assert reply == {"type": "ack", "op": "upload", "upload": "t1", "file": "my_walk.bvh", "bytes": len(data),
                     "avatar": "mine"}
    listed = {a["avatar"]: a for a in hello2["avatars"]}
    assert set(listed) == {"a0", "mine"}
    assert listed["mine"]["source"].startswith(f"bvh my_walk.bvh ({motion.num_frames} frames at {motion.fps:.0f} fps")
    assert any(m["type"] == "avatars" and "mine" in [a["avatar"] for a in m["avatars"]] for m in seen + [hello2])
    # frames arrive for the new avatar (and the demo's go on), at about the clip's rate
    print({k: len(v) for k, v in poses.items()})
    assert len(poses.get("mine", [])) >= 0.3 * 3.0 * motion.fps
    assert poses["mine"] == sorted(poses["mine"]) and len(poses.get("a0", [])) >= 0.3 * 3.0 * 60
    # the file itself is gone from the server's private folder (the replay holds it in memory)
    dirs = list(live["server_tmp"].glob("umsd-uploads-*"))
    assert len(dirs) == 1 and [p for p in dirs[0].rglob("*") if p.is_file()] == []
    assert oct(dirs[0].stat().st_mode & 0o777) == "0o700"


def test_bad_uploads_get_one_line_errors_and_the_demo_keeps_streaming(live):
    good = Path(WALKS[0]).read_bytes()

    async def scenario():
        replies = {}
        async with connect(f"ws://127.0.0.1:{live['port']}/ws") as ws:
            await ws.recv()
            replies["garbage"], _ = await _upload(ws, chunks("g1", "garbage.bvh", b"this is no BVH\n" * 5000))
            replies["truncated"], _ = await _upload(ws, chunks("g2", "half.bvh", good[:len(good) // 2]))
            big = encode_chunk({"upload": "g3", "seq": 0, "last": False, "name": "big.bvh",
                                "size": MAX_UPLOAD_BYTES + 1}, b"x" * 1000)
            replies["oversize"], _ = await _upload(ws, [big])
            f = chunks("g4", "walk.bvh", good)
            replies["order"], _ = await _upload(ws, [f[0], f[2]])
            replies["name"], _ = await _upload(ws, chunks("g5", "../../etc/passwd", b"x"))
            replies["header"], _ = await _upload(ws, [b"\x00\x05hello"])
            # the connection still works: a control message and a good upload after all that
            await ws.send(json.dumps({"op": "strength", "avatar": "a0", "value": 0.9, "id": 7}))
            while (m := json.loads(await ws.recv())).get("id") != 7:
                pass
            replies["control"] = m
            poses = await _poses(ws, 2.0)
            async with connect(f"ws://127.0.0.1:{live['port']}/ws") as other:  # another viewer, meanwhile
                await other.recv()
                other_poses = await _poses(other, 1.0)
            async with connect(f"ws://127.0.0.1:{live['port']}/ws") as third:
                hello = json.loads(await third.recv())
        return replies, poses, other_poses, hello

    replies, poses, other_poses, hello = asyncio.run(scenario())
    for k, r in replies.items():
        print(k, r)
    for k in ("garbage", "truncated", "oversize", "order", "name", "header"):
        r = replies[k]
        assert r["type"] == "error" and r["op"] == "upload" and "\n" not in r["error"], k
        assert str(live["server_tmp"]) not in r["error"] and "umsd-uploads-" not in r["error"], k  # no server paths
    assert replies["garbage"]["error"].startswith("garbage.bvh: ") and replies["garbage"]["bytes"] == 15 * 5000
    assert replies["truncated"]["error"].startswith("half.bvh: ")
    assert f"{MAX_UPLOAD_BYTES + 1} bytes, at most {MAX_UPLOAD_BYTES} (32 MiB)" in replies["oversize"]["error"]
    assert "chunk 2 out of order (expected 1)" in replies["order"]["error"]
    assert "not a .bvh file name" in replies["name"]["error"]
    assert replies["header"]["upload"] is None and "not JSON" in replies["header"]["error"]
    assert replies["control"]["type"] == "ack"
    # the demo avatar streamed all along, to this viewer and another one
    assert len(poses.get("a0", [])) >= 0.3 * 2.0 * 60 and len(other_poses.get("a0", [])) >= 0.3 * 60
    names = [a["avatar"] for a in hello["avatars"]]
    assert "a0" in names and len(names) == 2  # a0 and the good upload of the test before; no failed one
    assert [p for p in live["server_tmp"].rglob("*") if p.is_file()] == []


@pytest.mark.skipif(not (CHROMIUM.exists() and NODE and (REPO / "node_modules" / "playwright-core").exists()),
                    reason="needs /usr/bin/chromium, node and node_modules/playwright-core")
def test_the_pages_file_input_adds_an_avatar(live):
    bad = live["tmp"] / "not_a_clip.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n")
    good = WALKS[-1]
    out = subprocess.run([NODE, str(SCRIPT), f"http://127.0.0.1:{live['port']}/", good, str(bad)],
                         cwd=REPO, capture_output=True, text=True, timeout=240)
    ph = {}
    for line in out.stdout.splitlines():
        if line.startswith("{"):
            m = json.loads(line)
            ph[m["phase"]] = m
    print(json.dumps({k: v for k, v in ph.items() if k != "good"})[:2000])
    assert "fail" not in ph, (ph.get("fail"), out.stderr[-2000:])
    g = ph["good"]
    size = os.path.getsize(good)
    assert g["hidden"] == {"arg": True, "file": False}
    assert g["ack"]["type"] == "ack" and g["ack"]["bytes"] == size and g["ack"]["file"] == os.path.basename(good)
    assert g["binary_frames"] == -(-size // (48 * 1024))
    new = g["ack"]["avatar"]
    assert new not in g["before"] and new in [a["avatar"] for a in g["avatars"]] and g["selected"] == new
    assert g["seq1"] > g["seq0"] and g["msg"] == f"added {new} from {os.path.basename(good)}"
    b = ph["bad"]
    assert b["reply"]["type"] == "error" and b["reply"]["error"].startswith("not_a_clip.bvh: ")
    assert b["msg"] == "server: " + b["reply"]["error"]
    assert b["a0_seq1"] > b["a0_seq0"] and "a0" in b["avatars"]
    assert ph["errors"]["page_errors"] == [] and ph["errors"]["console_errors"] == []


def test_the_server_logged_upload_drops_rate_limited_and_removed_its_folder(live):
    p = live["proc"]
    p.terminate()
    try:
        rc = p.wait(60)
    except subprocess.TimeoutExpired:  # say where it hangs (faulthandler dumps every thread on SIGABRT)
        p.send_signal(signal.SIGABRT)
        p.wait(30)
        raise AssertionError("umsd live did not exit 60 s after SIGTERM:\n" + live["log"].read_text()[-6000:])
    assert rc == 0
    text = live["log"].read_text()
    drop_lines = [ln for ln in text.splitlines() if "WebSocket control: dropped" in ln]
    print("\n".join(drop_lines))
    assert drop_lines and all("upload_" in ln for ln in drop_lines if "upload" in ln)
    assert len(drop_lines) <= 5  # one line per 2 s report, never one per chunk
    assert list(live["server_tmp"].glob("umsd-uploads-*")) == []


def test_stalled_and_abandoned_uploads_give_their_bytes_back_in_process():
    """The driver's side on a real loopback socket (the server in this process, so its budget can be
    read): a stalled upload gets its error after upload_stall_s, a second one at a time is refused,
    and a viewer that disconnects mid-upload releases what it reserved."""
    from umsd_live.runtime.live import build_server
    from umsd_live.runtime.passthrough import PassThroughStylizer
    from umsd_live.runtime.server import LiveConfig

    good = Path(WALKS[0]).read_bytes()

    async def scenario():
        cfg = LiveConfig(inputs=[{"spec": "demo:60", "name": "a0"}], zmq_pub=None, vmc_out=None, http_port=0,
                         osc_control_port=None, stats_every_s=0, max_load=10.0)
        server = build_server(cfg, PassThroughStylizer(), log=lambda s: None)
        await server.start()
        server.ws.upload_stall_s = 1.0
        task = asyncio.get_running_loop().create_task(server.serve())
        url, out = f"ws://127.0.0.1:{server.ws.port}/ws", {}
        async with connect(url) as ws:
            await ws.recv()
            f = chunks("s1", "walk.bvh", good)
            await ws.send(f[0])
            t0 = time.monotonic()
            await asyncio.sleep(0.2)
            out["held_during"] = server.ws.uploads.held
            out["busy"], _ = await _upload(ws, [chunks("s2", "b.bvh", good)[0]])
            out["stalled"], _ = await _upload(ws, [])
            out["stall_s"] = time.monotonic() - t0
            out["held_after"] = server.ws.uploads.held
            out["late"], _ = await _upload(ws, f[1:] + chunks("s3", "walk.bvh", good))  # s1's rest: ignored
        server.ws.upload_stall_s = 60.0  # the next viewer's upload is released by its disconnect alone
        async with connect(url) as ws:
            await ws.recv()
            await ws.send(chunks("s4", "walk.bvh", good)[0])
            await asyncio.sleep(0.2)
            out["held_open"] = server.ws.uploads.held
        t_end = time.monotonic() + 10
        while server.ws.uploads.held and time.monotonic() < t_end:
            await asyncio.sleep(0.05)
        out["held_closed"] = server.ws.uploads.held
        out["avatars"] = sorted(server.avatars)
        out["reasons"] = dict(server.ws.control.reasons)
        upload_dir = server.ws.upload_dir
        server.request_stop()
        await task
        await server.shutdown()
        await server.ws.aclose()
        out["dir_left"] = upload_dir is not None and os.path.exists(upload_dir)
        return out

    out = asyncio.run(scenario())
    print(out)
    assert out["held_during"] == len(good) and out["held_after"] == 0
    assert out["busy"]["type"] == "error" and "upload s1 is still in progress" in out["busy"]["error"]
    assert out["stalled"]["upload"] == "s1" and "no chunk for 1 s" in out["stalled"]["error"]
    assert 0.9 < out["stall_s"] < 5.0
    assert out["late"]["type"] == "ack" and out["late"]["upload"] == "s3"  # one reply: s1's late chunks got none
    assert out["held_open"] == len(good) and out["held_closed"] == 0
    assert out["avatars"] == ["a0", out["late"]["avatar"]]
    assert out["reasons"] == {"upload_busy": 1, "upload_stalled": 1}
    assert out["dir_left"] is False
