"""VMC/OSC on loopback: python-osc's own server decodes what we send; our receiver takes a
Performer's stream (here: a second server's VMC output) back to the canonical pose; fuzz."""
from __future__ import annotations

import asyncio
import json
import math
import socket

import numpy as np
import pytest
from pythonosc import osc_packet
from pythonosc.dispatcher import Dispatcher
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.osc_server import AsyncIOOSCUDPServer

from conftest import until
from umsd_live.adapters.base import NullSink, now
from umsd_live.adapters.vmc_codec import to_wire
from umsd_live.adapters.vmc_io import VmcSenderSink
from umsd_live.model.motion.skeleton import UNITY_NAMES
from umsd_live.runtime.live import build_server
from umsd_live.runtime.passthrough import PassThroughStylizer
from umsd_live.runtime.server import LiveConfig

vrm = pytest.importorskip("umsd_live.model.retarget.vrm", reason="VMC needs model/retarget/vrm.py (issue 6)")


def osc_type_tags(dgram: bytes) -> str:
    end = dgram.index(b"\0")
    start = (end + 4) & ~3
    return dgram[start:dgram.index(b"\0", start)].decode()


class RecordingDispatcher(Dispatcher):
    """python-osc's Dispatcher, also keeping each datagram's size and each message's type tags."""

    def __init__(self) -> None:
        super().__init__(strict_timing=False)
        self.sizes: list[int] = []
        self.bundles = 0
        self.log: list[tuple[str, list, str]] = []  # (address, args, type tags) in arrival order
        self.map("/VMC/*", lambda address, *args: None)  # decoded through the normal handler path

    def call_handlers_for_packet(self, data, client_address):
        self.sizes.append(len(data))
        self.bundles += data.startswith(b"#bundle")
        for tm in osc_packet.OscPacket(data).messages:
            m = tm.message
            self.log.append((m.address, list(m.params), osc_type_tags(m.dgram)))
        return super().call_handlers_for_packet(data, client_address)


def make(inputs, **kw):
    cfg = LiveConfig(inputs=inputs, zmq_pub=None, vmc_out=None, http_port=None, osc_control_port=None,
                     stats_every_s=0, **kw)
    server = build_server(cfg, PassThroughStylizer(), log=lambda s: None)
    keep = NullSink(keep=100000)
    server.sinks.append(keep)
    return server, keep


def frames_of(log):
    """Split the message stream into frames at /VMC/Ext/T (each frame ends with exactly one T)."""
    frames, cur = [], []
    for entry in log:
        cur.append(entry)
        if entry[0] == "/VMC/Ext/T":
            frames.append(cur)
            cur = []
    return frames


@pytest.mark.parametrize("bundle", [True, False])
def test_vmc_sender_decoded_by_python_osc_server(bundle):
    async def scenario():
        disp = RecordingDispatcher()
        transport, _ = await AsyncIOOSCUDPServer(("127.0.0.1", 0), disp, asyncio.get_running_loop()) \
            .create_serve_endpoint()
        port = transport.get_extra_info("sockname")[1]
        server, keep = make([{"spec": "demo", "name": "d"}])
        sink = VmcSenderSink("127.0.0.1", port, bundle=bundle)
        server.sinks.insert(0, sink)
        await server.start()
        task = asyncio.get_running_loop().create_task(server.serve())
        await until(lambda: len(keep.frames) >= 120, what="120 published frames")  # ~2 s at 60 fps
        server.request_stop()
        await task
        await server.shutdown()
        # python-osc's server shares this loop: let it decode what is still queued in the socket
        n = -1
        while n != len(disp.log):
            n = len(disp.log)
            await asyncio.sleep(0.2)
        transport.close()
        return disp, keep, sink

    disp, keep, sink = asyncio.run(scenario())
    assert max(disp.sizes) <= 1500
    assert disp.bundles == (len(disp.sizes) if bundle else 0)
    for a, args, tags in disp.log:
        if a != "/VMC/Ext/OK":
            assert set(tags[1:].lstrip("s")) == {"f"}, (a, tags)  # every number float32
    # Loopback UDP loses datagrams when this loop (sender and receiver both) stalls on a loaded
    # machine; a lost datagram leaves its frame short or merges two. A frame that arrived whole
    # must be exact, and most must arrive whole (a sender that skipped a bone never would).
    def is_whole(fr) -> bool:  # one T, one root, all 21 mapped bones once each in order
        addrs = [a for a, _, _ in fr]
        bones = [args[0] for a, args, _ in fr if a == "/VMC/Ext/Bone/Pos"]
        return addrs.count("/VMC/Ext/T") == 1 and addrs.count("/VMC/Ext/Root/Pos") == 1 and bones == UNITY_NAMES

    frames = frames_of(disp.log)
    whole = [fr for fr in frames if is_whole(fr)]
    print(json.dumps({"bundle": bundle, "published": len(keep.frames), "decoded": len(frames),
                      "whole": len(whole)}))
    assert len(whole) > 30 and len(whole) >= 0.8 * len(frames)
    rest = vrm.vrm_rest_offsets()
    published = {round(f.t - sink.t0, 4): f for f in keep.frames}
    checked = 0
    for fr in whole:
        bones = [(args, tags) for a, args, tags in fr if a == "/VMC/Ext/Bone/Pos"]
        pos = np.array([args[1:4] for args, _ in bones])
        rot = np.array([args[4:8] for args, _ in bones])
        np.testing.assert_allclose(pos[1:], rest[1:], atol=1e-6)  # rest offsets, never zeros
        assert np.abs(pos[1:]).sum(axis=1).min() > 0.01
        t = round(float(fr[-1][1][0]), 4)
        f = published.get(t)
        if f is not None:  # the same frame published to the other sinks: same pose, retargeted
            want = vrm.canonical_to_vrm(f.rot[None], f.root_pos[None])
            np.testing.assert_allclose(np.abs((rot * to_wire(want.rot[0])).sum(-1)), 1.0, atol=1e-5)
            assert pos[0][1] == pytest.approx(float(want.root_pos[0, 1]), abs=1e-5)
            checked += 1
    assert checked > 20


def test_vmc_receiver_takes_a_performer_stream_back_to_canonical():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]

    async def scenario():
        recv_server, got = make([{"spec": f"vmc:127.0.0.1:{port}", "name": "m"}])
        send_server, sent = make([{"spec": "demo", "name": "d"}])
        send_server.sinks.insert(0, VmcSenderSink("127.0.0.1", port))
        await recv_server.start()
        await send_server.start()
        loop = asyncio.get_running_loop()
        tasks = [loop.create_task(recv_server.serve()), loop.create_task(send_server.serve())]
        await until(lambda: len(got.frames) >= 60, what="60 frames back through VMC")
        for srv in (send_server, recv_server):
            srv.request_stop()
        for t in tasks:
            await t
        await send_server.shutdown()
        counters = recv_server.avatars["m"].source.counters.as_dict()
        await recv_server.shutdown()
        return sent.frames, got.frames, counters

    sent, got, counters = asyncio.run(scenario())
    assert len(got) > 30 and counters["dropped"] == 0
    sent_rot = np.stack([f.rot for f in sent])
    errs = []
    for f in got[5:]:
        dots = np.abs((sent_rot * f.rot[None]).sum(-1)).min(axis=1)  # per sent frame: worst joint
        k = int(dots.argmax())
        errs.append(math.degrees(2 * math.acos(min(1.0, float(dots[k])))))
        np.testing.assert_allclose(f.root_pos, sent[k].root_pos, atol=0.05)  # cm
    print(json.dumps({"vmc_roundtrip_max_joint_error_deg": max(errs), "frames": len(got)}))
    assert max(errs) < 0.1


def _bone(name, vals, types="sfffffff"):
    b = OscMessageBuilder("/VMC/Ext/Bone/Pos")
    for v, t in zip([name, *vals], types):
        b.add_arg(v, t)
    return b.build().dgram


def fuzz_vmc(g: np.random.Generator) -> bytes:
    kind = g.integers(0, 8)
    ok = [0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0]
    if kind == 0:
        return g.bytes(int(g.integers(1, 200)))
    if kind == 1:
        d = _bone("Hips", ok)
        return d[: int(g.integers(1, len(d) - 1))]
    if kind == 2:
        v = list(ok)
        v[int(g.integers(0, 7))] = float(g.choice([np.nan, np.inf, -np.inf]))
        return _bone(str(g.choice(UNITY_NAMES)), v)
    if kind == 3:
        return _bone("Hips", ["x"] * 7, "ssssssss")
    if kind == 4:
        return b"/VMC/Ext/Bone/Pos\0\0\0,b\0\0" + b"\0" * int(g.integers(17_000, 20_000))
    if kind == 5:
        b = OscMessageBuilder("/" + "".join(g.choice(list("abcdef"), 5)))
        b.add_arg(1.0, "f")
        return b.build().dgram
    if kind == 6:
        b = OscMessageBuilder("/VMC/Ext/Root/Pos")
        b.add_arg("root", "s")
        b.add_arg(1.0, "f")
        return b.build().dgram
    return _bone("Hips", [0.0, 1e9, 0.0, 0.0, 0.0, 0.0, 1.0])  # 1e9 m: out of range


def test_fuzzed_vmc_input_dropped_and_counted_other_streams_unaffected():
    g = np.random.default_rng(5)
    n_bad = 1100
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]

    async def scenario():
        server, keep = make([{"spec": f"vmc:127.0.0.1:{port}", "name": "m"}, {"spec": "demo", "name": "d"}])
        await server.start()
        task = asyncio.get_running_loop().create_task(server.serve())
        m, d = server.avatars["m"], server.avatars["d"]
        c = m.source.counters
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        d0 = d.stats.frames_out
        sent = 0
        for _ in range(n_bad // 10):  # small chunks so UDP never overflows the receive buffer
            for _ in range(10):
                tx.sendto(fuzz_vmc(g), ("127.0.0.1", port))
                sent += 1
            t_end = now() + 5
            while c.received < sent and now() < t_end:
                await asyncio.sleep(0.002)
        bad, ignored, received = c.dropped, sum(c.ignored.values()), c.received
        for k in range(10):  # then a valid Performer frame stream
            from umsd_live.adapters.vmc_codec import encode_vmc_frame
            rot = np.tile([0.0, 0.0, 0.0, 1.0], (21, 1))
            for dg in encode_vmc_frame(k / 60, (0, 0, 0), (0, 0, 0, 1), vrm.vrm_rest_offsets(), rot):
                tx.sendto(dg, ("127.0.0.1", port))
            await asyncio.sleep(1 / 60)
        await asyncio.sleep(0.1)
        res = {"sent": sent, "received": received, "bad": bad, "ignored": ignored, "reasons": dict(c.reasons),
               "m_out": m.stats.frames_out, "d_out": d.stats.frames_out - d0, "d_stale": d.stats.stale_events}
        tx.close()
        server.request_stop()
        await task
        await server.shutdown()
        return res

    res = asyncio.run(scenario())
    print(json.dumps(res))
    assert res["received"] == res["sent"] == n_bad
    # each malformed datagram dropped and counted once (a truncation that leaves another
    # well-formed /VMC/... address is ignored, like the blend-shape messages we do not use)
    assert res["bad"] + res["ignored"] == n_bad and res["bad"] >= n_bad - 20
    assert res["m_out"] >= 10  # the stream works after the fuzz
    assert res["d_out"] > 15 and res["d_stale"] == 0
