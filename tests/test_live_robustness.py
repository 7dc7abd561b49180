"""One regression test per defect of the robustness report against `umsd live` (issues 2-5,
7, 9, 10, 13, 14; 1 and 8 are in test_adapters_osc.py), each on real loopback sockets or the
real command line."""
from __future__ import annotations

import asyncio
import base64
import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import zmq
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from umsd_live.adapters.base import NullSink, now
from umsd_live.adapters.demo import DemoWalk
from umsd_live.adapters.vmc_codec import encode_vmc_frame, from_wire, load_vrm
from umsd_live.adapters.vmc_io import VmcSenderSink
from umsd_live.model.motion.bvh import BvhError, read_bvh
from umsd_live.runtime.live import build_server
from umsd_live.runtime.passthrough import PassThroughStylizer
from umsd_live.runtime.server import LiveConfig

from test_adapters_osc import NEG4, TAG, osc
from test_live_server import make_server, pub_socket, running, stop, until, valid

REPO = Path(__file__).resolve().parents[1]
UMSD = [sys.executable, "-m", "umsd_live.runtime.cli"]
QUIET = ["--passthrough", "--vmc-out", "off", "--http-port", "0", "--osc-control-port", "0", "--zmq-pub", "off",
         "--stats-every", "0"]


def umsd(args: list[str], timeout: float = 60.0, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(UMSD + args, capture_output=True, text=True, timeout=timeout, cwd=REPO, **kw)


def bvh_text(frame_time: str, frames: int = 3) -> str:
    rows = "\n".join("0 90 0 0 0 0" for _ in range(frames))
    return (f"HIERARCHY\nROOT Hips\n{{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation "
            f"Xrotation Yrotation\n  End Site\n  {{\n    OFFSET 0 10 0\n  }}\n}}\nMOTION\nFrames: {frames}\n"
            f"Frame Time: {frame_time}\n{rows}\n")


def host_of(origin: str) -> str:
    return origin.split("://", 1)[1]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- 2, 14: a source rate with no bound; demo:inf, demo:1e-300 ---------------------------------------
@pytest.mark.parametrize("spec", ["demo:100000", "demo:inf", "demo:nan", "demo:1e-300", "demo:0"])
def test_unbounded_demo_rates_are_refused_at_add_avatar_over_websocket_and_osc(spec):
    async def scenario():
        server, keep = make_server([{"spec": "demo", "name": "d"}])
        task = await running(server)
        async with connect(f"ws://127.0.0.1:{server.ws.port}/ws") as ws:
            await ws.send(json.dumps({"op": "add_avatar", "spec": spec, "name": "x"}))
            while (m := json.loads(await ws.recv()))["type"] not in ("ack", "error"):
                pass
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.sendto(osc("/umsd/avatar/add", (spec, "s"), ("y", "s")), ("127.0.0.1", server.osc_control.port))
        await until(lambda: server.osc_control.counters.reasons.get("rejected", 0) == 1, 5.0, "OSC rejection")
        tx.close()
        n0 = server.avatars["d"].stats.frames_out
        await until(lambda: server.avatars["d"].stats.frames_out - n0 >= 6, 5.0, "the other avatar's frames")
        await asyncio.sleep(0.3)
        res = {"reply": m, "avatars": sorted(server.avatars), "osc_error": server.osc_control.last_error,
               "d_out": server.avatars["d"].stats.frames_out - n0}
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 30))
    assert res["reply"]["type"] == "error" and "fps" in res["reply"]["error"], res["reply"]
    assert "fps" in res["osc_error"] and res["avatars"] == ["d"]
    assert res["d_out"] >= 6  # the loop kept serving the other avatar (18 frames due in 0.3 s at 60 fps)


@pytest.mark.parametrize("frame_time", ["1e-300", "1e6", "0.0001", "2"])
def test_a_bvh_frame_time_outside_1ms_to_1s_is_refused(tmp_path, frame_time):
    """Issues 2 and 10: `Frame Time: 1e-300` (no bound on the replay rate) and `1e6` (11 GiB)."""
    p = tmp_path / "bad.bvh"
    p.write_text(bvh_text(frame_time))
    t0 = time.perf_counter()
    with pytest.raises(BvhError, match="Frame Time"):
        read_bvh(p)
    assert time.perf_counter() - t0 < 0.5
    ok = tmp_path / "ok.bvh"
    ok.write_text(bvh_text("0.0333333"))
    assert read_bvh(ok).num_frames == 3


def test_bvh_counts_and_sizes_are_bounded(tmp_path):
    for text, what in [(bvh_text("0.01").replace("Frames: 3", "Frames: 99999999999"), "Frames"),
                       (bvh_text("1").replace("Frames: 3", "Frames: 20000"), "more than 14400 s")]:
        p = tmp_path / "b.bvh"
        p.write_text(text)
        with pytest.raises(BvhError, match=what):
            read_bvh(p)


def test_cli_refuses_unbounded_rates_in_one_line(tmp_path):
    bad = tmp_path / "tiny.bvh"
    bad.write_text(bvh_text("1e-300"))
    for args, want in [(["--input", "demo:100000"], "fps"), (["--input", f"bvh:{bad}"], "Frame Time")]:
        r = umsd(["live", *QUIET, "--duration", "5", *args])
        err = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(err) == 1 and want in err[0], (args, r.returncode, r.stderr[-800:])


class _Spin:
    """A source whose recv() never suspends (the unbounded clocked source of issue 2)."""

    kind, test_signal, clocked = "spin", False, True

    def __init__(self):
        from umsd_live.adapters.base import Counters
        self.counters, self.fps_hint, self._k = Counters(), 60.0, 0
        self.rot, self.root = DemoWalk().pose(0.0)

    async def start(self):
        pass

    async def recv(self):
        from umsd_live.model.motion.frames import PoseFrames
        self._k += 1
        return PoseFrames(np.array([self._k * 1e-4]), self.rot[None], self.root[None])

    def stop(self):
        pass

    def describe(self):
        return "spin"


def test_a_source_that_never_suspends_cannot_starve_the_loop():
    async def scenario():
        cfg = LiveConfig(inputs=[{"spec": "spin", "name": "s"}, {"spec": "demo", "name": "d"}], zmq_pub=None,
                         vmc_out=None, http_port=None, osc_control_port=None, stats_every_s=0, duration=1.0)
        from umsd_live.runtime.live import make_source

        server = build_server(cfg, PassThroughStylizer(), log=lambda s: None)
        server.make_source = lambda inp, c: _Spin() if inp["spec"] == "spin" else make_source(inp, c)
        t0 = time.monotonic()
        await asyncio.wait_for(server.run(), 10)
        return time.monotonic() - t0, server

    took, server = asyncio.run(scenario())
    assert took < 2.5  # --duration 1 is honoured
    # the avatars were removed at shutdown; the stats of the run are in the log-free counters
    assert server.ticks > 10


# -- 3: accepted input poisoned a stream with NaN for good ---------------------------------------------
def test_far_root_positions_never_reach_the_real_model():
    """Issue 3 with the real streaming model: three ZeroMQ frames at (1e6, 1e6, -1e6) cm made every
    later frame NaN. They are out of range now (1 km), dropped and counted; output stays finite."""
    from umsd_live.runtime.stream import StreamSettings, Stylizer

    stylizer = Stylizer.from_checkpoint(settings=StreamSettings(compile=False))
    walk = DemoWalk()
    pub, endpoint = pub_socket()
    sub = zmq.Context.instance().socket(zmq.SUB)

    async def scenario():
        cfg = LiveConfig(inputs=[{"spec": f"zmq:{endpoint}", "name": "z"}], zmq_pub="tcp://127.0.0.1:*",
                         vmc_out=None, http_port=None, osc_control_port=None, stats_every_s=0)
        server = build_server(cfg, stylizer, log=lambda s: None)
        keep = NullSink(keep=10000)
        server.sinks.append(keep)
        task = await running(server)
        sub.connect(server.sinks[0].endpoint)
        sub.setsockopt(zmq.SUBSCRIBE, b"pose.v1.")
        await asyncio.sleep(0.3)
        z = server.avatars["z"]
        for k in range(90):
            rot, root = walk.pose(k / 60)
            if 30 <= k < 33:
                root = np.array([1e6, 1e6, -1e6], np.float32)
            pub.send_multipart(valid("z", k + 1, rot, root))
            await asyncio.sleep(1 / 60)
        # every frame accepted is published or, when it waited past max_lag_s (the first windows
        # trace the model's graphs), counted as superseded
        await until(lambda: z.stats.frames_out + z.stats.dropped >= 87, 10.0, "styled frames")
        await asyncio.sleep(0.3)
        wire = []
        while True:
            try:
                wire.append(sub.recv_multipart(zmq.NOBLOCK))
            except zmq.Again:
                break
        res = {"reasons": dict(z.source.counters.reasons), "out": z.stats.frames_out, "dropped": z.stats.dropped,
               "stream_drops": server.stats()["avatars"]["z"]["stream_drops"],
               "finite": all(np.isfinite(f.rot).all() and np.isfinite(f.root_pos).all() for f in keep.frames),
               "wire": len(wire), "resets": dict(server.resets)}
        from umsd_live.adapters.pose_schema import decode_pose
        res["wire_finite"] = all(np.isfinite(decode_pose(p).rot).all() for p in wire)
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 60))
    pub.close()
    sub.close()
    print(json.dumps(res))
    assert res["reasons"] == {"range": 3}
    assert res["finite"] and res["wire_finite"] and res["wire"] >= res["out"] >= 20
    assert res["out"] + res["stream_drops"].get("superseded", 0) == 87  # no frame unaccounted for


def test_vmc_root_far_away_is_dropped_as_range():
    """Issue 3 on VMC: Root/Pos (-9999, 9999, -9999) m was inside the old 1e4 m limit."""
    port = free_udp_port()
    rest = load_vrm().vrm_rest_offsets()
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (21, 1))

    async def scenario():
        server, keep = make_server([{"spec": f"vmc:127.0.0.1:{port}", "name": "m"}], ws=False, osc=False)
        task = await running(server)
        m = server.avatars["m"]
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for k in range(30):
            rp = (-9999.0, 9999.0, -9999.0) if 10 <= k < 13 else (0.0, 0.0, 0.0)
            for dg in encode_vmc_frame(k / 60, rp, (0, 0, 0, 1), rest, rot):
                tx.sendto(dg, ("127.0.0.1", port))
            await asyncio.sleep(1 / 60)
        await until(lambda: m.stats.frames_out >= 25, 5.0, "frames")
        tx.close()
        res = {"reasons": dict(m.source.counters.reasons),
               "max_root": max(float(np.abs(f.root_pos).max()) for f in keep.frames)}
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 30))
    assert res["reasons"] == {"range": 3} and res["max_root"] < 1000


class PoisonStylizer(PassThroughStylizer):
    """A model whose state goes NaN for good once it sees a root above 500 m (what the real one
    did at 10 km): every later output of that state is NaN."""

    def step(self, frames, state):
        poisoned = state.crossfade_s < 0 or bool(np.abs(frames.root_pos).max() > 50000)
        out, state = super().step(frames, state)
        if poisoned:
            state = replace(state, crossfade_s=-1.0)
            out = replace(out, rot=np.full_like(out.rot, np.nan))
        return out, state


def test_a_stream_whose_state_goes_bad_resets_itself_and_says_so():
    walk = DemoWalk()
    pub, endpoint = pub_socket()
    logs: list[str] = []

    async def scenario():
        cfg = LiveConfig(inputs=[{"spec": f"zmq:{endpoint}", "name": "z"}], zmq_pub=None, vmc_out=None,
                         http_port=0, osc_control_port=None, stats_every_s=0)
        server = build_server(cfg, PoisonStylizer(styles=("neutral", "old")), log=logs.append)
        keep = NullSink(keep=10000)
        server.sinks.append(keep)
        task = await running(server)
        await server.control(__import__("umsd_live.adapters.control", fromlist=["x"]).ControlCommand(
            "strength", "z", value=0.7))
        texts = []
        async with connect(f"ws://127.0.0.1:{server.ws.port}/ws", max_size=2 ** 20) as ws:
            async def read():
                while True:
                    texts.append(await ws.recv())

            reader = asyncio.get_running_loop().create_task(read())
            z = None
            for k in range(60):
                rot, root = walk.pose(k / 60)
                if k == 20:
                    root = np.array([60000.0, 90.0, 0.0], np.float32)  # inside the 1 km input limit
                pub.send_multipart(valid("z", k + 1, rot, root))
                await asyncio.sleep(1 / 60)
            z = server.avatars["z"]
            await until(lambda: z.stats.frames_out >= 55, 5.0, "frames after the reset")
            await asyncio.sleep(0.2)
            reader.cancel()
        res = {"out": z.stats.frames_out, "resets": dict(server.resets), "strength": z.state.strength,
               "nan_out": sum(not np.isfinite(f.rot).all() for f in keep.frames),
               "nan_json": sum("NaN" in t for t in texts), "json": len(texts),
               "logged": [line for line in logs if "not finite" in line]}
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 30))
    pub.close()
    assert res["resets"] == {"z": 1} and len(res["logged"]) == 1 and "reset" in res["logged"][0]
    assert res["nan_out"] == 0 and res["nan_json"] == 0 and res["json"] > 40
    assert res["out"] >= 55 and res["strength"] == 0.7  # the fresh state kept the avatar's settings


# -- 4: a performer with its own bone lengths ---------------------------------------------------------
def test_a_performer_with_other_bone_lengths_costs_what_the_reference_does():
    port = free_udp_port()
    rest = load_vrm().vrm_rest_offsets() * 1.1
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (21, 1))

    async def scenario():
        server, keep = make_server([{"spec": f"vmc:127.0.0.1:{port}", "name": "m"}], ws=False, osc=False)
        task = await running(server)
        m = server.avatars["m"]
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0 = time.perf_counter()
        for k in range(120):
            for dg in encode_vmc_frame(k / 120, (0, 0, 0), (0, 0, 0, 1), rest, rot):
                tx.sendto(dg, ("127.0.0.1", port))
            await asyncio.sleep(1 / 120)
        await until(lambda: m.stats.frames_out >= 118, 5.0, "frames")
        took = time.perf_counter() - t0
        tx.close()
        res = {"out": m.stats.frames_out, "dropped": m.source.counters.dropped + m.stats.dropped, "took_s": took}
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 30))
    vrm = load_vrm()

    def cost_ms(scale: float) -> float:
        pose = vrm.VrmPose(rot=from_wire(rot)[None].astype(np.float32), root_pos=np.zeros((1, 3), np.float32),
                           rest_offsets=(vrm.vrm_rest_offsets() * scale).astype(np.float32))
        vrm.vrm_to_canonical(pose)  # the first frame of a new skeleton builds its rig
        t0 = time.perf_counter()
        for _ in range(50):
            vrm.vrm_to_canonical(pose)
        return (time.perf_counter() - t0) * 1e3 / 50

    own, ref = cost_ms(1.2), cost_ms(1.0)
    print(json.dumps({**res, "vrm_to_canonical_ms": own, "reference_ms": ref}))
    assert res["out"] >= 118 and res["dropped"] == 0 and res["took_s"] < 10.0
    assert own < 3.0 * ref + 1.0  # was ~100x: the rig was rebuilt per frame (70-83 ms)


# -- 5: one ZeroMQ message over 1 MiB ------------------------------------------------------------
def test_an_oversized_zeromq_message_does_not_cut_the_input_off():
    walk = DemoWalk()
    pub, endpoint = pub_socket()
    logs: list[str] = []

    async def scenario():
        cfg = LiveConfig(inputs=[{"spec": f"zmq:{endpoint}", "name": "z"}], zmq_pub=None, vmc_out=None,
                         http_port=None, osc_control_port=None, stats_every_s=0)
        server = build_server(cfg, PassThroughStylizer(), log=logs.append)
        task = await running(server)
        z = server.avatars["z"]
        rot, root = walk.pose(0.0)
        for k in range(10):
            pub.send_multipart(valid("z", k + 1, rot, root))
            await asyncio.sleep(0.02)
        await until(lambda: z.stats.frames_out >= 5, 5.0, "frames before")
        pub.send_multipart([b"pose.v1.z", b"\0" * (2 << 20)])
        await until(lambda: z.source.counters.reasons.get("disconnect", 0) == 1, 5.0, "disconnect counted")
        n0 = z.stats.frames_out
        for k in range(60):
            pub.send_multipart(valid("z", k + 20, rot, root))
            await asyncio.sleep(1 / 60)
        await until(lambda: z.stats.frames_out - n0 >= 50, 10.0, "frames after the reconnect")
        await asyncio.sleep(2.2)  # one drop report period
        res = {"after": z.stats.frames_out - n0, "reasons": dict(z.source.counters.reasons),
               "logged": [line for line in logs if "disconnect" in line]}
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 30))
    pub.close()
    print(json.dumps(res))
    assert res["after"] >= 50 and res["reasons"] == {"disconnect": 1}
    assert len(res["logged"]) == 1 and "[z] input" in res["logged"][0]


# -- 7: log flood ----------------------------------------------------------------------------------
def test_bundles_of_empty_elements_cost_one_count_each_and_no_valid_frame(caplog):
    """80 bundles of 3000 empty elements (12 KB each) among 60 valid frames: python-osc logged
    3000 lines per bundle (10 MB) and lost 20 of the 60 frames."""
    port = free_udp_port()
    rest = load_vrm().vrm_rest_offsets()
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (21, 1))
    flood = b"#bundle\0" + TAG + struct.pack(">i", 0) * 3000
    logs: list[str] = []

    async def scenario():
        cfg = LiveConfig(inputs=[{"spec": f"vmc:127.0.0.1:{port}", "name": "m"}], zmq_pub=None, vmc_out=None,
                         http_port=None, osc_control_port=0, stats_every_s=0)
        server = build_server(cfg, PassThroughStylizer(), log=logs.append)
        task = await running(server)
        m, ctl = server.avatars["m"], server.osc_control
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sent = 0
        for k in range(60):
            for dg in encode_vmc_frame(k / 60, (0, 0, 0), (0, 0, 0, 1), rest, rot):
                tx.sendto(dg, ("127.0.0.1", port))
            if k % 3 == 0 and sent < 80:
                for _ in range(4):
                    tx.sendto(flood, ("127.0.0.1", port if sent % 2 == 0 else ctl.port))
                    sent += 1
            await asyncio.sleep(1 / 60)
        await until(lambda: m.stats.frames_out >= 58, 5.0, "valid frames")
        await asyncio.sleep(2.1)
        tx.close()
        res = {"out": m.stats.frames_out, "vmc": dict(m.source.counters.reasons), "ctl": dict(ctl.counters.reasons),
               "lines": len(logs), "bytes": sum(len(x) for x in logs)}
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 30))
    print(json.dumps(res))
    assert res["vmc"] == {"bad_size": 40} and res["ctl"] == {"bad_size": 40}
    assert res["out"] >= 58  # 60 sent (the last two may still be in the T-less assembler)
    assert res["lines"] <= 8 and res["bytes"] < 2000
    assert not [r for r in caplog.records if r.levelname in ("WARNING", "ERROR")]


# -- 9: DNS rebinding ----------------------------------------------------------------------------------
def test_websocket_host_must_be_a_name_the_server_serves():
    async def attempt(port, host, origin=None):
        """A raw handshake with this Host (what a DNS-rebinding page's browser sends) -> status."""
        r, w = await asyncio.open_connection("127.0.0.1", port)
        key = base64.b64encode(os.urandom(16)).decode()
        w.write((f"GET /ws HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                 f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                 + (f"Origin: {origin}\r\n" if origin else "") + "\r\n").encode())
        status = int((await r.readline()).split()[1])
        w.close()
        return status

    async def scenario(**kw):
        server, _ = make_server([{"spec": "demo", "name": "d"}], osc=False, **kw)
        task = await running(server)
        p = server.ws.port
        res = {h + (" cross" if o and host_of(o) != h else ""): await attempt(p, h, o) for h, o in [
            (f"evil.example:{p}", f"http://evil.example:{p}"),  # a DNS-rebinding page
            (f"evil.example:{p}", None), (f"localhost:{p}", f"http://localhost:{p}"), (f"127.0.0.1:{p}", None),
            (f"[::1]:{p}", None), (f"studio.lan:{p}", f"http://studio.lan:{p}"), (f"10.1.2.3:{p}", None),
            (f"localhost:{p}", f"http://evil.example:{p}")]}
        res["_bad_host"] = server.ws.control.reasons.get("bad_host", 0)
        await stop(server, task)
        return res, p

    (res, p) = asyncio.run(asyncio.wait_for(scenario(), 30))
    assert res[f"evil.example:{p}"] == 403 and res[f"localhost:{p}"] == 101
    assert res[f"localhost:{p} cross"] == 403
    assert res[f"127.0.0.1:{p}"] == 101 and res[f"[::1]:{p}"] == 101
    assert res[f"studio.lan:{p}"] == 403 and res[f"10.1.2.3:{p}"] == 403
    (wide, p) = asyncio.run(asyncio.wait_for(scenario(allowed_hosts=["studio.lan"], bind_all=True), 30))
    assert wide[f"studio.lan:{p}"] == 101 and wide[f"10.1.2.3:{p}"] == 101
    assert wide[f"evil.example:{p}"] == 403


def test_the_viewer_page_itself_still_connects_by_localhost():
    async def scenario():
        server, _ = make_server([{"spec": "demo", "name": "d"}], osc=False)
        task = await running(server)
        p = server.ws.port
        async with connect(f"ws://localhost:{p}/ws", origin=f"http://localhost:{p}") as ws:
            first = json.loads(await ws.recv())["type"]
        await stop(server, task)
        return first

    assert asyncio.run(asyncio.wait_for(scenario(), 30)) == "hello"


# -- 10: umsd transfer on a BVH with Frame Time: 1e6 ---------------------------------------------------------
def test_transfer_on_a_huge_frame_time_fails_fast_with_the_reason(tmp_path):
    bad = tmp_path / "huge.bvh"
    bad.write_text(bvh_text("1e6", frames=11))
    r = umsd(["transfer", "--content", str(bad), "--style", str(bad), "--out", str(tmp_path / "o.bvh")],
             timeout=120)
    assert r.returncode != 0 and "Frame Time" in (r.stderr + r.stdout), r.stderr[-1500:]
    assert not (tmp_path / "o.bvh").exists()


# -- 13: tracebacks instead of one line --------------------------------------------------------------------
def test_a_file_that_is_no_checkpoint_is_one_line():
    r = umsd(["live", "--checkpoint", "/etc/passwd", "--duration", "1", "--no-compile", "--vmc-out", "off",
              "--http-port", "0", "--osc-control-port", "0", "--zmq-pub", "off"])
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1 and "/etc/passwd" in err[0] and "checkpoint" in err[0], r.stderr


def test_an_ipv6_zeromq_endpoint_binds_and_a_bad_one_is_one_line():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    base = ["--passthrough", "--vmc-out", "off", "--http-port", "0", "--osc-control-port", "0"]
    r = umsd(["live", *base, "--zmq-pub", f"tcp://[::1]:{port}", "--duration", "0.5"])
    if "Cannot assign" in r.stderr or "not available" in r.stderr:
        pytest.skip("no IPv6 loopback on this machine")
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr[-1500:]
    assert f"tcp://[::1]:{port}" in r.stdout
    r = umsd(["live", *base, "--zmq-pub", "tcp://[::2]:5999", "--bind-all", "--duration", "0.5"])
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1 and "[::2]" in err[0], r.stderr


def test_ctrl_c_during_start_up_is_one_line():
    proc = subprocess.Popen(UMSD + ["live", "--no-compile", "--vmc-out", "off", "--http-port", "0",
                                    "--osc-control-port", "0", "--zmq-pub", "off"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
    line = proc.stdout.readline()  # "umsd live: stylizer = ..." : the checkpoint is loaded, warm-up next
    assert line.startswith("umsd live: stylizer"), line
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert "Traceback" not in err, err[-2000:]
    # either still starting (one line, exit 2) or the server's own handler was already there (clean stop)
    if proc.returncode == 2:
        assert err.strip().splitlines() == ["umsd live: interrupted during start-up"]
    else:
        assert proc.returncode == 0 and "every socket closed" in out, (proc.returncode, out[-500:], err)


# -- 14: smaller ones ----------------------------------------------------------------------------------------
def test_a_control_message_over_4k_gets_an_error_reply_and_the_socket_stays_open():
    async def scenario():
        server, _ = make_server([{"spec": "demo", "name": "d"}], osc=False)
        task = await running(server)
        async with connect(f"ws://127.0.0.1:{server.ws.port}/ws", max_size=2 ** 20) as ws:
            async def call(text):
                await ws.send(text)
                while (m := json.loads(await ws.recv()))["type"] not in ("ack", "error"):
                    pass
                return m

            big = await call(json.dumps({"op": "style", "avatar": "d", "style": "x" * 5000}))
            after = await call(json.dumps({"op": "strength", "avatar": "d", "value": 0.4}))
        res = {"big": big, "after": after["type"], "reasons": dict(server.ws.control.reasons)}
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 30))
    assert res["big"]["type"] == "error" and "4096" in res["big"]["error"]
    assert res["after"] == "ack" and res["reasons"] == {"oversize": 1}


def test_the_vmc_sender_socket_lives_on_loopback():
    async def scenario():
        sink = VmcSenderSink("127.0.0.1", free_udp_port())
        await sink.start()
        name = sink.sock.getsockname()
        sink.close()
        return name

    assert asyncio.run(scenario())[0] == "127.0.0.1"


def test_the_4k_control_limit_counts_utf8_bytes_not_characters():
    from umsd_live.adapters.control import ControlError, parse_json_command

    text = json.dumps({"op": "style", "avatar": "d", "style": "\u00e9" * 2100}, ensure_ascii=False)
    assert len(text) < 4096 < len(text.encode())
    with pytest.raises(ControlError, match="bytes, at most 4096"):
        parse_json_command(text)


def test_one_datagram_cannot_buy_many_retargets_or_rig_builds():
    """Amplification guards of the VMC receiver: a 16 KiB datagram of 220 repeated Hips bones
    completes 219 frames (each retarget ~1-2 ms), and bone positions that change every frame
    would rebuild the retarget rig (~100 ms) per frame."""
    port = free_udp_port()
    hips = osc("/VMC/Ext/Bone/Pos", ("Hips", "s"), *[(v, "f") for v in (0, 0.9, 0, 0, 0, 0, 1)])
    from test_adapters_osc import bundle

    flood = bundle(*[hips] * 220)
    vrm = load_vrm()

    async def scenario():
        server, keep = make_server([{"spec": f"vmc:127.0.0.1:{port}", "name": "m"}], ws=False, osc=False)
        task = await running(server)
        m = server.avatars["m"]
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0 = time.perf_counter()
        for _ in range(20):
            tx.sendto(flood, ("127.0.0.1", port))
        await until(lambda: m.source.counters.received >= 20, 10.0, "flood")
        flood_s = time.perf_counter() - t0
        misses0 = vrm._input_rig_cached.cache_info().misses
        for k in range(60):  # a skeleton that changes every frame
            rest = vrm.vrm_rest_offsets() * (1.0 + 0.01 * (k + 1))
            for dg in encode_vmc_frame(k / 60, (0, 0, 0), (0, 0, 0, 1), rest, np.tile([0, 0, 0, 1.0], (21, 1))):
                tx.sendto(dg, ("127.0.0.1", port))
            await asyncio.sleep(1 / 60)
        await until(lambda: m.source.counters.received >= 20 + 120, 10.0, "frames")
        tx.close()
        res = {"flood_s": flood_s, "superseded": m.source.counters.reasons.get("superseded", 0),
               "rig_builds": vrm._input_rig_cached.cache_info().misses - misses0,
               "deferred": m.source.counters.ignored.get("rest_change_deferred", 0)}
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 30))
    print(json.dumps(res))
    assert res["superseded"] >= 20 * 215 and res["flood_s"] < 2.0  # 20 x 219 retargets: ~7 s
    assert res["rig_builds"] <= 3 and res["deferred"] >= 50  # at most one per second, not 60
