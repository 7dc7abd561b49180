"""Fuzz suite: the live server in-process with every real socket (VMC in and out, OSC control,
ZeroMQ in and out, the WebSocket viewer), bounded in count and time. Each test sends
thousands of malformed inputs of one kind among a valid 60 fps stream and checks that every
malformed one is dropped and counted, the valid frames still come out (>= 95 %), no
non-finite float reaches any output, and the server stops on --duration."""
from __future__ import annotations

import asyncio
import base64
import json
import math
import os
import socket
import struct
import time

import msgpack
import numpy as np
import pytest
import zmq
from websockets.asyncio.client import connect

from umsd_live.adapters.base import NullSink
from umsd_live.adapters.control import MAX_JSON_BYTES
from umsd_live.adapters.demo import DemoWalk
from umsd_live.adapters.pose_schema import decode_pose, encode_pose
from umsd_live.adapters.vmc_codec import MAX_DEPTH, MAX_MESSAGES, OscError, encode_vmc_frame, load_vrm, parse_packet
from umsd_live.adapters.vmc_io import VmcSenderSink
from umsd_live.model.motion.bvh import BvhError, read_bvh
from umsd_live.model.motion.skeleton import UNITY_NAMES
from umsd_live.runtime.live import build_server
from umsd_live.runtime.passthrough import PassThroughStylizer
from umsd_live.runtime.server import LiveConfig

from test_adapters_osc import TAG, bundle, osc, pad

N_BAD = 2000
PER_TICK = 10  # malformed inputs per 60 fps tick of the valid stream: 2000 take ~3.4 s
DURATION = 15.0  # the server's --duration: room for the fuzz on a loaded 2-core machine (7.6 s at load 7.8)
REST = load_vrm().vrm_rest_offsets()
IDENT = np.tile([0.0, 0.0, 0.0, 1.0], (21, 1))
OK7 = [0.0, 0.9, 0.0, 0.0, 0.0, 0.0, 1.0]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def no_constants(c):
    raise ValueError(f"non-finite JSON token {c}")


# -- malformed OSC generators ---------------------------------------------------------------------
def _bone(name, vals, types="sfffffff"):
    return osc("/VMC/Ext/Bone/Pos", *zip([name, *vals], types))


def fuzz_osc_structure(g: np.random.Generator, valid_msgs: list[bytes]) -> bytes:
    """A datagram that is malformed as OSC, whatever its address."""
    kind = int(g.integers(0, 12))
    m = valid_msgs[int(g.integers(0, len(valid_msgs)))]
    if kind == 0:  # garbage that does not start like a message or a bundle
        d = bytearray(g.bytes(int(g.integers(1, 300))))
        d[0] = int(g.choice([ord("x"), 0, 255]))
        return bytes(d)
    if kind == 1:  # a message cut short (at a 4-byte boundary or not), never at its very end
        return m[: int(g.integers(1, len(m)))]
    if kind == 2:  # a bundle element size that lies: negative, zero, too big, unaligned
        n = int(g.choice([-4, -1, 0, 2, 6, len(m) + 4, 1 << 30, -(1 << 31)]))
        return b"#bundle\0" + TAG + struct.pack(">i", n) + m
    if kind == 3:  # nested deeper than MAX_DEPTH
        d = m
        for _ in range(MAX_DEPTH + 1 + int(g.integers(0, 3))):
            d = bundle(d)
        return d
    if kind == 4:  # more messages than MAX_MESSAGES
        return bundle(*[pad(b"/a")] * (MAX_MESSAGES + 1 + int(g.integers(0, 50))))
    if kind == 5:  # type tags we do not take, or no comma
        return pad(b"/VMC/Ext/T") + pad(bytes(g.choice([b",[f]", b",x", b"ff", b",f\x7f"]))) + b"\0" * 8
    if kind == 6:  # bytes after the arguments
        return m + b"\0" * (4 * int(g.integers(1, 4)))
    if kind == 7:  # over 16 KiB
        return pad(b"/VMC/Ext/Bone/Pos") + pad(b",b") + struct.pack(">i", 17_000) + b"\0" * 17_000
    if kind == 8:  # a blob size that lies
        return pad(b"/x") + pad(b",b") + struct.pack(">i", int(g.choice([-8, 1 << 20, 40]))) + b"\0" * 8
    if kind == 9:  # an address that is not UTF-8 or does not start with '/'
        return pad(bytes(g.choice([b"/\xff\xfe", b"VMC/Ext/T"]))) + pad(b",")
    if kind == 10:  # the 20-byte bundle of issue 1, and its empty-element flood (issue 7)
        return b"#bundle\0" + TAG + struct.pack(">i", int(g.choice([-4, 0]))) * int(g.integers(1, 3000))
    return b"#bundle\0" + TAG[: int(g.integers(0, 8))]  # a bundle header cut off


def fuzz_vmc(g: np.random.Generator) -> bytes:
    """Malformed OSC, or well-formed OSC that no VMC frame may take (values, arity, types)."""
    kind = int(g.integers(0, 8))
    if kind < 3:
        return fuzz_osc_structure(g, [_bone("Hips", OK7), osc("/VMC/Ext/T", (0.5, "f")),
                                      osc("/VMC/Ext/Root/Pos", ("root", "s"), *[(v, "f") for v in OK7])])
    name = str(g.choice(UNITY_NAMES))
    if kind == 3:  # NaN / inf
        v = list(OK7)
        v[int(g.integers(0, 7))] = float(g.choice([np.nan, np.inf, -np.inf]))
        return _bone(name, v)
    if kind == 4:  # out of physical range: 1 km+, quaternion norms far from 1
        v = list(OK7)
        if g.integers(0, 2):
            v[int(g.integers(0, 3))] = float(g.choice([-1, 1])) * float(g.uniform(1001, 1e30))
        else:
            v[3:7] = list(np.array([0, 0, 0, 1.0]) * float(g.choice([0.0, 0.1, 3.0, 1e20])))
        return _bone(name, v) if g.integers(0, 2) else osc("/VMC/Ext/Root/Pos", ("root", "s"),
                                                           *[(x, "f") for x in v])
    if kind == 5:  # arity: the cut Bone/Pos of issue 8 and friends
        n = int(g.choice([0, 1, 5, 6, 8, 12]))  # never 7: name + 7 numbers is a well-formed bone
        return _bone(name, [0.5] * n, "s" + "f" * n)
    if kind == 6:  # types
        return _bone(name, ["x"] * 7, "ssssssss") if g.integers(0, 2) else _bone(3, OK7, "ifffffff")
    return osc("/VMC/Ext/T", ("now", "s")) if g.integers(0, 2) else osc("/VMC/Ext/T", (1.0, "f"), (2.0, "f"))


def fuzz_control(g: np.random.Generator) -> bytes:
    """Malformed OSC, or control messages that must be refused (values, arity, types, names)."""
    kind = int(g.integers(0, 6))
    if kind < 2:
        return fuzz_osc_structure(g, [osc("/umsd/strength", ("m", "s"), (0.5, "f")),
                                      osc("/umsd/style", ("m", "s"), ("old", "s"), (0.2, "f"))])
    if kind == 2:  # values: NaN, inf, out of range
        v = float(g.choice([np.nan, np.inf, -1.0, 2.5, 1e30]))
        return osc("/umsd/strength", ("m", "s"), (v, "f")) if g.integers(0, 2) else \
            osc("/umsd/style", ("m", "s"), ("old", "s"), (v * 100, "f"))
    if kind == 3:  # arity
        return osc("/umsd/strength", ("m", "s")) if g.integers(0, 2) else \
            osc("/umsd/blend", ("m", "s"), ("old", "s"), ("proud", "s"))
    if kind == 4:  # types and names
        return osc("/umsd/strength", (1, "i"), (0.5, "f")) if g.integers(0, 2) else \
            osc("/umsd/avatar/remove", ("../" + "x" * int(g.integers(1, 300)), "s"))
    return osc("/umsd/" + "".join(g.choice(list("abcxyz"), 6)), (1.0, "f"))  # unknown address


# -- output checks ---------------------------------------------------------------------------------
class Outputs:
    """What left the server over real sockets: the VMC receiver, a ZeroMQ subscriber, a viewer."""

    def __init__(self):
        self.vmc: list[bytes] = []
        self.zmq: list[list[bytes]] = []
        self.ws: list[str] = []

    def bad(self) -> dict:
        vmc_bad = 0
        for d in self.vmc:
            for m in parse_packet(d):
                vmc_bad += any(isinstance(a, float) and not math.isfinite(a) for a in m.args)
        zmq_bad = sum(not (np.isfinite(p.rot).all() and np.isfinite(p.root_pos).all())
                      for p in (decode_pose(parts) for parts in self.zmq if parts[0].startswith(b"pose.")))
        ws_bad = 0
        for t in self.ws:
            try:
                json.loads(t, parse_constant=no_constants)
            except ValueError:
                ws_bad += 1
        return {"vmc": vmc_bad, "zmq": zmq_bad, "ws": ws_bad}

    def counts(self) -> dict:
        return {"vmc": len(self.vmc), "zmq": len(self.zmq), "ws": len(self.ws)}


class _Collect(asyncio.DatagramProtocol):
    def __init__(self, out: list):
        self.out = out

    def datagram_received(self, data, addr):
        self.out.append(data)


async def with_outputs(server, outputs: Outputs):
    """Start the server (its duration counts from here) with every output read; -> (task, stop)."""
    loop = asyncio.get_running_loop()
    vmc_t, _ = await loop.create_datagram_endpoint(lambda: _Collect(outputs.vmc), local_addr=("127.0.0.1", 0))
    server.sinks.append(VmcSenderSink("127.0.0.1", vmc_t.get_extra_info("sockname")[1]))
    await server.start()
    sub = zmq.Context.instance().socket(zmq.SUB)
    sub.setsockopt(zmq.LINGER, 0)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect(server.sinks[0].endpoint)
    ws = await connect(f"ws://127.0.0.1:{server.ws.port}/ws", max_size=2 ** 20)
    task = loop.create_task(server.serve())
    await asyncio.sleep(0)  # serve() has taken its start time (its --duration counts from here)
    t_start = time.monotonic()
    done_at: list[float] = []
    task.add_done_callback(lambda _: done_at.append(time.monotonic()))

    async def read_all():
        async def ws_reader():
            async for t in ws:
                outputs.ws.append(t)

        wr = loop.create_task(ws_reader())
        try:
            while not task.done():
                while True:
                    try:
                        outputs.zmq.append(sub.recv_multipart(zmq.NOBLOCK))
                    except zmq.Again:
                        break
                await asyncio.sleep(0.02)
        finally:
            wr.cancel()

    reader = loop.create_task(read_all())

    async def finish():
        if server.cfg.duration is None:
            server.request_stop()
        await asyncio.wait_for(task, (server.cfg.duration or 0) + 5)  # ends by itself on --duration
        stopped_after = None if server.cfg.duration is None else done_at[0] - t_start - server.cfg.duration
        await reader
        await server.shutdown()
        await ws.close()
        sub.close()
        vmc_t.close()
        return stopped_after

    return finish


def make(inputs, duration: float, osc_control=True):
    cfg = LiveConfig(inputs=inputs, zmq_pub="tcp://127.0.0.1:*", vmc_out=None, http_port=0,
                     osc_control_port=0 if osc_control else None, stats_every_s=0, duration=duration)
    server = build_server(cfg, PassThroughStylizer(styles=("neutral", "old", "proud")), log=lambda s: None)
    keep = NullSink(keep=100000)
    server.sinks.append(keep)
    return server, keep


def shed(server, name: str) -> int:
    """Frames of one avatar dropped because they were late (the load of the machine, not the
    fuzz): superseded before they were stylised, or skipped by a replay far behind its clock."""
    a = server.avatars[name]
    return server.stats()["avatars"][name]["stream_drops"].get("superseded", 0) + \
        a.source.counters.reasons.get("late", 0)


def assert_clean(res: dict) -> None:
    print(json.dumps(res, default=str))
    assert res["bad_out"] == {"vmc": 0, "zmq": 0, "ws": 0}, res["bad_out"]
    assert all(v > 0 for v in res["outputs"].values()), res["outputs"]
    assert res["keep_nonfinite"] == 0
    if res["stopped_after_s"] is not None:
        assert -0.05 < res["stopped_after_s"] < 1.0  # it stopped on --duration by itself, on time


# -- VMC input and OSC control ---------------------------------------------------------------------------
def test_fuzz_vmc_input_and_osc_control():
    g = np.random.default_rng(11)
    port = free_udp_port()
    n_valid = N_BAD // PER_TICK

    async def scenario():
        server, keep = make([{"spec": f"vmc:127.0.0.1:{port}", "name": "m"}, {"spec": "demo", "name": "d"}],
                            duration=DURATION)
        outputs = Outputs()
        finish = await with_outputs(server, outputs)
        m, ctl = server.avatars["m"], server.osc_control
        bad_vmc = [fuzz_vmc(g) for _ in range(N_BAD)]  # made beforehand: the sender shares this loop
        bad_ctl = [fuzz_control(g) for _ in range(N_BAD)]
        frames = [encode_vmc_frame(k / 60, (0.01 * k, 0, 0), (0, 0, 0, 1), REST, IDENT) for k in range(n_valid)]
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0, sent = time.monotonic(), 0
        for k in range(n_valid):
            for dg in frames[k]:
                tx.sendto(dg, ("127.0.0.1", port))
            for i in range(k * PER_TICK, (k + 1) * PER_TICK):
                tx.sendto(bad_vmc[i], ("127.0.0.1", port))
                tx.sendto(bad_ctl[i], ("127.0.0.1", ctl.port))
            sent += len(frames[k]) + PER_TICK
            if k == n_valid // 2:  # a valid control message among the bad ones still applies
                tx.sendto(osc("/umsd/strength", ("m", "s"), (0.25, "f")), ("127.0.0.1", ctl.port))
            await asyncio.sleep(max(0.0, t0 + (k + 1) / 60 - time.monotonic()))
            # a sender in the server's own process: when this loop falls behind on a loaded machine
            # the kernel would drop datagrams it never saw; keep at most 3 ticks in flight per port
            while min(m.source.counters.received - 2 * (k + 1), ctl.counters.received) < (k + 1 - 3) * PER_TICK:
                await asyncio.sleep(0.002)
        sent_s = time.monotonic() - t0
        await asyncio.sleep(0.3)
        c = m.source.counters
        assert time.monotonic() - t0 < DURATION - 0.5, "the fuzz outlasted --duration"
        res = {"vmc_received": c.received, "vmc_dropped": c.dropped, "vmc_reasons": dict(c.reasons),
               "m_out": m.stats.frames_out, "n_valid": n_valid, "sent_s": sent_s,
               "ctl_received": ctl.counters.received, "ctl_dropped": ctl.counters.dropped,
               "ctl_reasons": dict(ctl.counters.reasons), "ctl_applied": ctl.counters.frames,
               "strength": m.strength, "d_out": server.avatars["d"].stats.frames_out,
               "d_shed": shed(server, "d"), "m_shed": shed(server, "m"),
               "keep_nonfinite": sum(not np.isfinite(f.rot).all() for f in keep.frames)}
        tx.close()
        res["stopped_after_s"] = await finish()
        res["bad_out"], res["outputs"] = outputs.bad(), outputs.counts()
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 40))
    assert_clean(res)
    n_frames_dg = 2  # a valid frame is two bundles
    assert res["vmc_received"] == N_BAD + n_frames_dg * res["n_valid"]
    assert res["vmc_dropped"] == N_BAD  # every malformed datagram dropped and counted, by reason
    assert res["m_out"] + res["m_shed"] >= 0.95 * res["n_valid"] and res["m_out"] >= 0.8 * res["n_valid"], res
    assert res["ctl_received"] == N_BAD + 1 and res["ctl_dropped"] == N_BAD and res["ctl_applied"] == 1
    assert res["strength"] == 0.25
    assert res["d_out"] + res["d_shed"] >= 0.95 * 60 * res["sent_s"] and res["d_out"] >= 0.8 * 60 * res["sent_s"], res


# -- ZeroMQ input ---------------------------------------------------------------------------------------
def fuzz_zmq(g: np.random.Generator, rot, root) -> list[bytes]:
    good = encode_pose("z", 1, 0.0, 0.0, 60.0, "", 1.0, False, rot, root)
    d = msgpack.unpackb(good[1])
    kind = int(g.integers(0, 12))
    if kind == 0:
        return [good[0], good[1][: int(g.integers(1, len(good[1]) - 1))]]
    if kind == 1:
        return [good[0], g.bytes(int(g.integers(1, 400)))]
    if kind == 2:  # versions
        return [good[0], msgpack.packb({**d, "v": int(g.integers(2, 99))})] if g.integers(0, 2) else \
            [b"pose.v2.z", good[1]]
    if kind == 3:  # NaN / inf anywhere
        key = str(g.choice(["rot", "root_pos", "t_src", "fps", "strength"]))
        if key in ("rot", "root_pos"):
            a = np.frombuffer(d[key], "<f4").copy()
            a[int(g.integers(0, a.size))] = float(g.choice([np.nan, np.inf, -np.inf]))
            return [good[0], msgpack.packb({**d, key: a.tobytes()})]
        return [good[0], msgpack.packb({**d, key: float(g.choice([np.nan, np.inf]))})]
    if kind == 4:  # physical ranges: root beyond 1 km (the NaN of issue 3), quaternion norms, fps
        what = int(g.integers(0, 3))
        if what == 0:
            r = np.array([1e6, 1e6, -1e6], np.float32) * float(g.uniform(0.11, 1e3))
            return [good[0], msgpack.packb({**d, "root_pos": r.astype("<f4").tobytes()})]
        if what == 1:
            q = np.array(rot, np.float32) * float(g.choice([0.0, 0.3, 3.0, 1e30]))
            return [good[0], msgpack.packb({**d, "rot": q.astype("<f4").tobytes()})]
        return [good[0], msgpack.packb({**d, "fps": float(g.choice([0.0, -60.0, 1e9, 1001.0]))})]
    if kind == 5:
        return [good[0], g.bytes(int(g.integers(17_000, 60_000)))]
    if kind == 6:
        return [good[0]] * int(g.choice([1, 3]))
    if kind == 7:
        key = str(g.choice(["seq", "t_src", "fps", "rot", "root_pos", "avatar", "stale", "v"]))
        return [good[0], msgpack.packb({**d, key: [1, 2]})]
    if kind == 8:  # wrong sizes of the arrays
        key = str(g.choice(["rot", "root_pos"]))
        return [good[0], msgpack.packb({**d, key: d[key][: int(g.integers(0, len(d[key])))]})]
    if kind == 9:  # topic and avatar disagree, or a bad name
        return [b"pose.v1.y", good[1]] if g.integers(0, 2) else \
            [b"pose.v1.../x", msgpack.packb({**d, "avatar": "../x"})]
    if kind == 10:  # nested / huge containers inside the limit
        return [good[0], msgpack.packb({**d, "style": [[[[1]]]] * 100})]
    return [good[0], msgpack.packb([d])]  # not a map


def test_fuzz_zmq_input():
    g = np.random.default_rng(12)
    walk = DemoWalk()
    pub = zmq.Context.instance().socket(zmq.PUB)
    pub.setsockopt(zmq.LINGER, 0)
    pub.setsockopt(zmq.SNDHWM, 100000)
    pub.bind("tcp://127.0.0.1:*")
    endpoint = pub.getsockopt_string(zmq.LAST_ENDPOINT)
    n_valid = N_BAD // PER_TICK

    async def scenario():
        server, keep = make([{"spec": f"zmq:{endpoint}#z", "name": "z"}], duration=DURATION,
                            osc_control=False)
        outputs = Outputs()
        finish = await with_outputs(server, outputs)
        z = server.avatars["z"]
        rot, root = walk.pose(0.0)
        seq = 0
        while z.source.counters.frames == 0:  # PUB/SUB slow joiner: probe until connected
            seq += 1
            pub.send_multipart(encode_pose("z", seq, 0.0, 0.0, 60.0, "", 1.0, False, rot, root))
            await asyncio.sleep(0.02)
        base_frames, base_out, base_rx = z.source.counters.frames, z.stats.frames_out, z.source.counters.received
        bad = [fuzz_zmq(g, rot, root) for _ in range(N_BAD)]  # made beforehand: the sender shares this loop
        good = [encode_pose("z", seq + 1 + k, 0.0, 0.0, 60.0, "", 1.0, False, *walk.pose(k / 60))
                for k in range(n_valid)]
        t0, sent = time.monotonic(), 0
        for k in range(n_valid):
            pub.send_multipart(good[k])
            for i in range(k * PER_TICK, (k + 1) * PER_TICK):
                pub.send_multipart(bad[i])
            sent += 1 + PER_TICK
            await asyncio.sleep(max(0.0, t0 + (k + 1) / 60 - time.monotonic()))
            while z.source.counters.received - base_rx < sent - 10 * (PER_TICK + 1):  # SUB's RCVHWM is 256
                await asyncio.sleep(0.002)
        await asyncio.sleep(0.3)
        c = z.source.counters
        assert time.monotonic() - t0 < DURATION - 1.0, "the fuzz outlasted --duration"
        res = {"received": c.received - base_rx, "dropped": c.dropped, "reasons": dict(c.reasons),
               "valid_in": c.frames - base_frames, "z_out": z.stats.frames_out - base_out, "n_valid": n_valid,
               "keep_nonfinite": sum(not np.isfinite(f.rot).all() for f in keep.frames)}
        res["stopped_after_s"] = await finish()
        res["bad_out"], res["outputs"] = outputs.bad(), outputs.counts()
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 40))
    pub.close()
    assert_clean(res)
    # every message is counted once: parsed and taken, or dropped with its reason
    assert res["received"] == N_BAD + res["n_valid"] == res["valid_in"] + res["dropped"]
    # "budget" drops (the newest-first parse budget) are truthful only when this loop stalled for
    # over ~0.2 s (a busy CI machine: 10 of 2200); every other message is judged on its contents
    budget = res["reasons"].get("budget", 0)
    assert budget <= 0.05 * res["received"], res["reasons"]
    # a bad message taken as valid would push valid_in over n_valid (exact when budget == 0)
    assert res["n_valid"] - budget <= res["valid_in"] <= res["n_valid"]
    assert res["z_out"] >= 0.95 * res["n_valid"] - budget


# -- WebSocket: bad frames, bad control messages; bad BVH files ------------------------------------------------
def bad_bvh_texts() -> dict[str, bytes]:
    def bvh(frames="3", frame_time="0.0333333", rows=None, hier=None):
        hier = hier or ("ROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation "
                        "Xrotation Yrotation\n  End Site\n  {\n    OFFSET 0 10 0\n  }\n}\n")
        rows = rows if rows is not None else "\n".join(["0 90 0 0 0 0"] * 3)
        return f"HIERARCHY\n{hier}MOTION\nFrames: {frames}\nFrame Time: {frame_time}\n{rows}\n".encode()

    deep = "".join(f"JOINT j{i}\n{{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n" for i in range(600))
    return {
        "tiny_frame_time": bvh(frame_time="1e-300"), "huge_frame_time": bvh(frame_time="1e6"),
        "zero_frame_time": bvh(frame_time="0"), "nan_frame_time": bvh(frame_time="nan"),
        "neg_frames": bvh(frames="-5"), "huge_frames": bvh(frames="99999999999999"),
        "long_clip": bvh(frames="5000000", frame_time="0.01"), "frames_text": bvh(frames="many"),
        "nan_value": bvh(rows="0 nan 0 0 0 0\n0 90 0 0 0 0\n0 90 0 0 0 0"),
        "inf_value": bvh(rows="0 1e999 0 0 0 0\n0 90 0 0 0 0\n0 90 0 0 0 0"),
        "short_row": bvh(rows="0 90 0\n0 90 0 0 0 0\n0 90 0 0 0 0"), "truncated": bvh(rows="0 90 0 0 0 0"),
        "extra_rows": bvh(rows="\n".join(["0 90 0 0 0 0"] * 9)), "no_motion": b"HIERARCHY\nROOT Hips\n{\n}\n",
        "no_root": b"HIERARCHY\nMOTION\nFrames: 1\nFrame Time: 0.03\n\n", "empty": b"",
        "garbage": bytes(range(256)) * 20, "unbalanced": bvh(hier="ROOT Hips\n{\n  OFFSET 0 0 0\n"),
        "bad_channel": bvh(hier="ROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 1 Wrotation\n}\n"),
        "too_many_joints": bvh(hier="ROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
                               + deep + "}\n" * 601),
        "offset_nan": bvh(hier="ROOT Hips\n{\n  OFFSET 0 nan 0\n  CHANNELS 0\n}\n", rows="\n\n\n"),
        "far_position": bvh(rows="0 90 0 0 0 0\n0 9e9 0 0 0 0\n0 90 0 0 0 0"),
        "far_offset": bvh(hier="ROOT Hips\n{\n  OFFSET 0 1e300 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n}\n",
                          rows="0 0 0\n0 0 0\n0 0 0"),
    }


async def raw_ws(port: int, host: str | None = None) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    r, w = await asyncio.open_connection("127.0.0.1", port)
    key = base64.b64encode(os.urandom(16)).decode()
    w.write((f"GET /ws HTTP/1.1\r\nHost: {host or f'127.0.0.1:{port}'}\r\nUpgrade: websocket\r\n"
             f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n").encode())
    await w.drain()
    return r, w


def ws_frame(opcode: int, payload: bytes, mask: bool = True, fin: bool = True) -> bytes:
    head = bytes([(0x80 if fin else 0) | opcode])
    n = len(payload)
    mbit = 0x80 if mask else 0
    if n < 126:
        head += bytes([mbit | n])
    elif n < 65536:
        head += bytes([mbit | 126]) + struct.pack(">H", n)
    else:
        head += bytes([mbit | 127]) + struct.pack(">Q", n)
    if not mask:
        return head + payload
    key = os.urandom(4)
    return head + key + bytes(b ^ key[i % 4] for i, b in enumerate(payload))


def bad_ws_bytes(g: np.random.Generator) -> bytes:
    """Frames a browser would never send; each closes (only) its own connection."""
    kind = int(g.integers(0, 7))
    if kind == 0:  # reserved bits set (a whole frame: a cut one would just wait for its bytes)
        f = bytearray(ws_frame(int(g.choice([0x1, 0x2, 0x9])), g.bytes(int(g.integers(0, 120)))))
        f[0] |= 0x70
        return bytes(f)
    if kind == 1:
        return ws_frame(0x1, b'{"op":"strength"}', mask=False)  # unmasked client frame
    if kind == 2:
        return ws_frame(int(g.choice([0x3, 0x7, 0xB, 0xF])), b"x")  # reserved opcodes
    if kind == 3:
        return ws_frame(0x1, b"\xff\xfe\xfd")  # text that is not UTF-8
    if kind == 4:
        return ws_frame(0x1, b"x" * 70_000)  # over MAX_WS_FRAME
    if kind == 5:
        return ws_frame(0x9, b"p" * 200)  # a control frame over 125 bytes
    return ws_frame(0x0, b"continuation without a start")


def bad_control_text(g: np.random.Generator) -> str | bytes:
    kind = int(g.integers(0, 9))
    if kind == 0:
        return g.bytes(int(g.integers(1, 200))).decode("latin-1")
    if kind == 1:
        return json.dumps({"op": "strength", "avatar": "d", "value": float(g.uniform(2.01, 1e6))})
    if kind == 2:
        return '{"op":"strength","avatar":"d","value":' + str(g.choice(["NaN", "Infinity", "-Infinity"])) + "}"
    if kind == 3:
        return json.dumps({"op": "style", "avatar": "d", "style": "x" * int(g.integers(MAX_JSON_BYTES, 20_000))})
    if kind == 4:
        return json.dumps({"op": "add_avatar", "spec": str(g.choice(["demo:100000", "demo:inf", "demo:1e-300",
                                                                      "demo:nan", "bvh:/no/such.bvh", "vmc:x"]))})
    if kind == 5:
        return "[" * int(g.integers(1000, 4000)) + "]" * 10
    if kind == 6:
        return json.dumps({"op": "remove_avatar", "avatar": "ghost"})
    if kind == 7:
        return json.dumps({"op": "blend", "avatar": "d", "a": "old", "b": "proud", "w": float(g.uniform(1.01, 9))})
    return json.dumps({"op": "style", "avatar": "d", "style": "old", "extra": [1] * 10})


def test_fuzz_websocket_frames_control_messages_and_bad_bvh_files(tmp_path):
    g = np.random.default_rng(13)
    bvhs = bad_bvh_texts()
    paths = {}
    for name, data in bvhs.items():
        p = tmp_path / f"{name}.bvh"
        p.write_bytes(data)
        paths[name] = str(p)
        t0 = time.perf_counter()
        with pytest.raises(BvhError):
            read_bvh(p)
        assert time.perf_counter() - t0 < 1.0, name
    n_ctl, n_frames = 500, 60

    async def scenario():
        # no --duration here (the other two fuzz tests check it): on a loaded machine the round trips
        # below take a varying time, and the server must outlive them
        server, keep = make([{"spec": "demo", "name": "d"}], duration=None, osc_control=False)
        outputs = Outputs()
        finish = await with_outputs(server, outputs)
        d = server.avatars["d"]
        t0, out0 = time.monotonic(), d.stats.frames_out
        replies = {"ack": 0, "error": 0}
        async with connect(f"ws://127.0.0.1:{server.ws.port}/ws", max_size=2 ** 20) as ws:
            async def call(text):
                await ws.send(text)
                while (m := json.loads(await ws.recv()))["type"] not in ("ack", "error"):
                    pass
                replies[m["type"]] += 1
                return m

            for _ in range(n_ctl):
                await call(bad_control_text(g))
            t_ctl = time.monotonic() - t0
            bvh_errors = {}
            for name, p in paths.items():
                m = await call(json.dumps({"op": "add_avatar", "spec": f"bvh:{p}", "name": "b"}))
                bvh_errors[name] = m.get("error", "")
            closed = 0
            for _ in range(n_frames):  # bad frames on their own connections
                r, w = await raw_ws(server.ws.port)
                frame = bad_ws_bytes(g)
                w.write(frame)
                try:
                    await asyncio.wait_for(r.read(), 10)  # the server closes it
                    closed += 1
                except asyncio.TimeoutError:
                    raise AssertionError(f"still open after a bad frame {frame[:12]!r} ({len(frame)} bytes), "
                                         f"{time.monotonic() - t0:.1f} s in") from None
                finally:
                    w.close()
            ok = await call(json.dumps({"op": "strength", "avatar": "d", "value": 0.5}))
        elapsed = time.monotonic() - t0
        res = {"replies": replies, "bvh_errors": bvh_errors, "closed": closed, "ok": ok["type"],
               "avatars": sorted(server.avatars), "strength": d.strength, "style": d.style,
               "d_rate": (d.stats.frames_out - out0) / elapsed, "elapsed": elapsed,
               "d_shed": shed(server, "d"),
               "control": server.ws.control.as_dict(),
               "keep_nonfinite": sum(not np.isfinite(f.rot).all() for f in keep.frames)}
        res["stopped_after_s"] = await finish()
        res["bad_out"], res["outputs"] = outputs.bad(), outputs.counts()
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 40))
    assert_clean(res)
    assert res["replies"] == {"ack": 1, "error": n_ctl + len(bvhs)} and res["ok"] == "ack"
    assert all(res["bvh_errors"].values()) and res["avatars"] == ["d"]
    assert res["closed"] == n_frames
    assert (res["strength"], res["style"]) == (0.5, "neutral")
    # frames the machine's load made late (newest wins: "superseded", the replay's "late") are
    # counted, not lost to the fuzz; at load 7-8 on 2 cores they were 5-8 % of the demo's
    shed_rate = res["d_shed"] / res["elapsed"]
    assert res["d_rate"] + shed_rate >= 0.95 * 60 and res["d_rate"] >= 0.8 * 60, (res["d_rate"], shed_rate)
