"""Grounding in `umsd live`, end to end over real sockets: contacts on the ZeroMQ wire, planted
feet in the published poses, the per-avatar "ground" control message over the WebSocket and
`--no-ground`."""
from __future__ import annotations

import asyncio
import json
import time

import msgpack
import numpy as np
import pytest
import zmq

from test_live_e2e import CLIP, free_port, start_live, wait_for_text
from umsd_live.model.motion.skeleton import Motion

WALK = CLIP.parent.parent / "dataset-2" / "dataset-2_walk_normal_008.bvh"


def _collect(endpoint: str, n: int, timeout: float) -> list[dict]:
    """The next `n` published poses (fewer if `timeout` s pass first: a busy machine drops frames,
    and the server's stats count them; the callers assert how many came)."""
    ctx = zmq.Context()
    s = ctx.socket(zmq.SUB)
    s.setsockopt(zmq.LINGER, 0)
    s.setsockopt(zmq.SUBSCRIBE, b"pose.v1.")
    s.connect(endpoint)
    got, t_end = [], time.monotonic() + timeout
    while len(got) < n and time.monotonic() < t_end:
        if s.poll(100):
            got.append(msgpack.unpackb(s.recv_multipart()[1]))
    s.close()
    ctx.term()
    return got


def _toe_planted_fraction(msgs: list[dict]) -> float:
    rot = np.stack([np.frombuffer(m["rot"], "<f4").reshape(21, 4) for m in msgs]).astype(np.float64)
    root = np.stack([np.frombuffer(m["root_pos"], "<f4") for m in msgs]).astype(np.float64)
    fps = float(msgs[0]["fps"])
    P = Motion(rot, root, fps).positions()
    toe = P[:, [16, 20]]
    # speed over the time between received frames: under load the server drops frames (seq gaps)
    t = np.array([m["seq"] for m in msgs], np.float64) / fps
    v = np.hypot(*np.gradient(toe[..., [0, 2]], t, axis=0).transpose(2, 0, 1))
    return float(((v < 20) & (toe[..., 1] < np.percentile(toe[..., 1], 5) + 2.5)).any(1).mean())


async def _ws_control(port: int, cmd: dict) -> dict:
    import websockets

    async with websockets.connect(f"ws://127.0.0.1:{port}/ws", max_size=2 ** 22) as ws:
        await ws.send(json.dumps(cmd))
        for _ in range(2000):  # pose frames stream in; the reply is an "ack" or an "error"
            m = json.loads(await asyncio.wait_for(ws.recv(), 10))
            if m.get("type") in ("ack", "error"):
                return m
    raise AssertionError("no control reply")


@pytest.mark.skipif(not WALK.exists(), reason=f"dataset clip missing: {WALK}")
def test_live_grounds_a_walk_and_the_control_turns_it_off(tmp_path):
    zport, hport = free_port(), free_port()
    endpoint = f"tcp://127.0.0.1:{zport}"
    log = tmp_path / "live.log"
    proc = start_live(["--input", f"bvh:{WALK}", "--no-compile", "--duration", "90", "--zmq-pub", endpoint,
                       "--http-port", str(hport), "--osc-control-port", "0", "--vmc-out", "off",
                       "--stats-every", "0", "--style", "old"], log)
    try:
        wait_for_text(log, "running", proc, 90)
        assert "grounding on" in log.read_text()
        on = _collect(endpoint, 180, 15.0)  # the clip replays at its own 30 fps: 6 s
        assert len(on) > 150
        flags = np.array([m["contacts"] for m in on if "contacts" in m])
        assert len(flags) == len(on) and flags.any(0).all()  # every foot joint plants during the walk
        planted_on = _toe_planted_fraction(on)
        reply = asyncio.run(_ws_control(hport, {"op": "ground", "avatar": "a0", "on": False}))
        assert reply["type"] == "ack" and reply["op"] == "ground" and reply["on"] is False
        bad = asyncio.run(_ws_control(hport, {"op": "ground", "avatar": "a0", "on": "no"}))
        assert bad["type"] == "error" and "'on' must be true or false" in bad["error"]
        time.sleep(0.5)
        off = _collect(endpoint, 180, 15.0)
        assert len(off) > 150 and not any("contacts" in m for m in off)
        planted_off = _toe_planted_fraction(off)
        print(f"toe planted: grounding on {planted_on:.2f}, off {planted_off:.2f}")
        # the raw student (trained on real time-aligned takes) plants its toes about half the time
        # by itself (the stages 1-2 student: 1-2 %); grounding plants the rest
        assert planted_on > 0.7 and planted_on - planted_off > 0.2
    finally:
        proc.terminate()
        proc.wait(20)


def test_no_ground_flag_prints_and_sends_no_contacts(tmp_path):
    zport = free_port()
    endpoint = f"tcp://127.0.0.1:{zport}"
    log = tmp_path / "live.log"
    proc = start_live(["--no-ground", "--no-compile", "--duration", "20", "--zmq-pub", endpoint, "--http-port", "0",
                       "--osc-control-port", "0", "--vmc-out", "off", "--stats-every", "0"], log)
    try:
        wait_for_text(log, "running", proc, 90)
        assert "grounding off (--no-ground)" in log.read_text()
        got = _collect(endpoint, 60, 6.0)
        assert len(got) > 30 and not any("contacts" in m for m in got)
    finally:
        proc.terminate()
        proc.wait(20)


def test_ground_control_message_is_validated():
    from umsd_live.adapters.control import ControlError, command_from_osc, parse_json_command

    c = parse_json_command('{"op": "ground", "avatar": "a0", "on": false}')
    assert (c.op, c.avatar, c.on) == ("ground", "a0", False)
    assert parse_json_command('{"op": "ground", "on": true}').avatar == "*"
    assert command_from_osc("/umsd/ground", ["a1", 1]).on is True  # OSC ints 0/1 ...
    assert command_from_osc("/umsd/ground", ["a1", False]).on is False  # ... and T/F
    for bad, why in (('{"op": "ground", "avatar": "a0"}', "'on' must be true or false"),
                     ('{"op": "ground", "on": 2}', "'on' must be true or false"),
                     ('{"op": "ground", "on": true, "value": 1}', None)):
        if why is None:  # a field the op does not take is still only a known field: accepted
            parse_json_command(bad)
            continue
        with pytest.raises(ControlError, match=why):
            parse_json_command(bad)
    with pytest.raises(ControlError, match="argument"):
        command_from_osc("/umsd/ground", ["a1"])
