"""Recording from the viewer (runtime/recorder.py): the `record` control op (JSON and OSC), the
recorder sink, and the /recordings/<name> download route on a real loopback server."""
from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest
from websockets.asyncio.client import connect

from conftest import until

from umsd_live.adapters.base import OutFrame
from umsd_live.adapters.control import ControlError, command_from_osc, parse_json_command
from umsd_live.adapters.demo import DemoWalk
from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.skeleton import canonical_from_bvh
from umsd_live.runtime.live import build_server
from umsd_live.runtime.passthrough import PassThroughStylizer
from umsd_live.runtime.recorder import PageRecorder
from umsd_live.runtime.server import LiveConfig


def test_record_op_parsed_and_checked():
    c = parse_json_command('{"op": "record", "avatar": "a0", "on": true}')
    assert (c.op, c.avatar, c.on) == ("record", "a0", True)
    assert command_from_osc("/umsd/record", ["a0", 0]).on is False
    for bad, why in (('{"op": "record", "on": true}', "'avatar' must be a string"),
                     ('{"op": "record", "avatar": "*", "on": true}', "avatar names are"),
                     ('{"op": "record", "avatar": "../x", "on": true}', "avatar names are"),
                     ('{"op": "record", "avatar": "a0", "on": "yes"}', "'on' must be true or false"),
                     ('{"op": "record", "avatar": "a0", "on": 2}', "'on' must be true or false"),
                     ('{"op": "record", "avatar": "a0", "on": true, "file": "/etc/passwd"}', "unknown field(s) file")):
        with pytest.raises(ControlError) as e:
            parse_json_command(bad)
        assert why in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(ControlError, match=r"1 argument\(s\), expected 2"):
        command_from_osc("/umsd/record", ["a0"])


def _frames(avatar: str, n: int, stale_every: int = 0) -> list[OutFrame]:
    walk = DemoWalk()
    out = []
    for k in range(n):
        rot, root = walk.pose(k / 60)
        out.append(OutFrame(avatar, k, k / 60, 0.0, 0.0, 60.0, "old", 1.0, bool(stale_every and k % stale_every == 0),
                            rot.astype(np.float32), root.astype(np.float32), rot.astype(np.float32), root.astype(np.float32)))
    return out


def test_recorder_writes_the_chosen_avatar_and_serves_only_its_files(tmp_path):
    rec = PageRecorder(str(tmp_path / "rec"))
    with pytest.raises(ValueError, match="not recording"):
        rec.stop()
    with pytest.raises(ValueError, match="no avatar 'zz'"):
        rec.control("zz", True, ["a0"])
    started = rec.control("a0", True, ["a0", "a1"])
    with pytest.raises(ValueError, match="already recording"):
        rec.start("a1")
    rec.send(_frames("a0", 90, stale_every=10) + _frames("a1", 30))  # a1 is not recorded, stale frames skipped
    done = rec.control("a0", False, ["a0", "a1"])
    assert done == {"on": False, "file": started["file"], "frames": 81, "url": f"/recordings/{started['file']}"}
    path = rec.path_of(started["file"])
    assert path == str((tmp_path / "rec" / started["file"]).resolve())
    m = read_bvh(path)
    assert m.num_frames == 81 and m.fps == pytest.approx(60.0)
    mo = canonical_from_bvh(m)
    want = _frames("a0", 90, stale_every=10)
    want = [f for f in want if not f.stale]
    assert np.abs(mo.root_pos - np.stack([f.root_pos for f in want])).max() < 1e-3  # cm, 6 decimals in the file
    for name in ("../" + started["file"], "/" + started["file"], started["file"] + "/", "x.bvh", "", "a0.txt",
                 str(tmp_path / "rec" / started["file"])):
        assert rec.path_of(name) is None, name
    (tmp_path / "rec" / "other.bvh").write_text("HIERARCHY")  # in the folder, but not written by the recorder
    assert rec.path_of("other.bvh") is None
    # a removed avatar's recording is kept
    rec.start("a1")
    rec.send(_frames("a1", 5))
    rec.avatar_removed("a1")
    assert not rec.active and len(rec.files) == 2


async def _http(port: int, path: str, host: str | None = None) -> bytes:
    r, w = await asyncio.open_connection("127.0.0.1", port)
    w.write(f"GET {path} HTTP/1.1\r\nHost: {host or f'127.0.0.1:{port}'}\r\n\r\n".encode())
    data = await r.read()
    w.close()
    return data


def test_record_over_the_websocket_and_download(tmp_path):
    async def scenario():
        cfg = LiveConfig(inputs=[{"spec": "demo:60", "name": "a0"}], zmq_pub=None, vmc_out=None, http_port=0,
                         osc_control_port=None, stats_every_s=0)
        server = build_server(cfg, PassThroughStylizer(), log=lambda s: None)
        server.recorder = PageRecorder(str(tmp_path))
        await server.start()
        task = asyncio.get_running_loop().create_task(server.serve())
        port = server.ws.port
        replies = []
        async with connect(f"ws://127.0.0.1:{port}/ws") as ws:
            async def call(obj):
                await ws.send(json.dumps(obj))
                while True:
                    m = json.loads(await ws.recv())
                    if m["type"] in ("ack", "error"):
                        replies.append(m)
                        return m
            hello = json.loads(await ws.recv())
            assert hello["type"] == "hello" and hello["recording"] is None
            on = await call({"op": "record", "avatar": "a0", "on": True})
            # ~1 s of the 60 fps demo (counted, not timed: a busy machine publishes fewer per second)
            await until(lambda: server.recorder.counters.frames >= 60, 15.0, "60 recorded frames")
            off = await call({"op": "record", "avatar": "a0", "on": False})
            counted = server.recorder.counters.frames  # the sink counts nothing once stopped
            again = await call({"op": "record", "avatar": "a0", "on": False})
            nobody = await call({"op": "record", "avatar": "nobody", "on": True})
        got = await _http(port, off["url"])
        traversal = await _http(port, "/recordings/../index.html")
        encoded = await _http(port, "/recordings/%2e%2e%2fviewer.js")
        foreign = await _http(port, off["url"], host="evil.example")
        server.request_stop()
        await task
        await server.shutdown()
        return on, off, again, nobody, got, traversal, encoded, foreign, counted

    on, off, again, nobody, got, traversal, encoded, foreign, counted = asyncio.run(scenario())
    assert on["type"] == "ack" and on["file"].startswith("a0_") and on["file"].endswith(".bvh")
    assert off["type"] == "ack" and off["file"] == on["file"] and off["frames"] == counted >= 60  # each frame once
    assert again["type"] == "error" and again["error"] == "not recording"
    assert nobody["type"] == "error" and "no avatar 'nobody'" in nobody["error"]
    head, body = got.split(b"\r\n\r\n", 1)
    assert head.startswith(b"HTTP/1.1 200") and f'filename="{on["file"]}"'.encode() in head
    assert body == (tmp_path / on["file"]).read_bytes() and body.startswith(b"HIERARCHY")
    assert traversal.startswith(b"HTTP/1.1 404") and encoded.startswith(b"HTTP/1.1 404")
    assert foreign.startswith(b"HTTP/1.1 403")
