"""The bounded OSC parser (adapters/vmc_codec.py `parse_packet`), bytes in, messages out, and
its drivers on real loopback sockets: the datagrams of the robustness report (issues 1, 7, 8)."""
from __future__ import annotations

import asyncio
import json
import math
import socket
import struct
import time

import numpy as np
import pytest
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from umsd_live.adapters.vmc_codec import (MAX_DEPTH, MAX_MESSAGES, OscError, VmcAssembler, encode_vmc_frame,
                                          parse_packet)

TAG = b"\0" * 7 + b"\1"  # time tag "immediately"
NEG4 = b"#bundle\0" + TAG + struct.pack(">i", -4)  # issue 1: 20 bytes that looped python-osc for good


def osc(address: str, *args_types) -> bytes:
    b = OscMessageBuilder(address)
    for v, t in args_types:
        b.add_arg(v, t)
    return b.build().dgram


def bundle(*elements: bytes) -> bytes:
    return b"#bundle\0" + TAG + b"".join(struct.pack(">i", len(e)) + e for e in elements)


def pad(s: bytes) -> bytes:
    return s + b"\0" * (4 - len(s) % 4)


# -- the codec, bytes in ------------------------------------------------------------------------
def test_parser_reads_what_python_osc_builds():
    m = osc("/VMC/Ext/Bone/Pos", ("Hips", "s"), (0.5, "f"), (2, "i"), (1.25, "d"), (b"xyz", "b"), (True, "T"),
            (-(2 ** 40), "h"))
    (got,) = parse_packet(m)
    assert got.address == "/VMC/Ext/Bone/Pos" and got.types == "sfidbTh"
    assert got.args == ("Hips", 0.5, 2, 1.25, b"xyz", True, -(2 ** 40))
    b = OscBundleBuilder(IMMEDIATELY)
    for k in range(3):
        b.add_content(OscMessageBuilder(f"/a/{k}").build())
    inner = OscBundleBuilder(IMMEDIATELY)
    inner.add_content(OscMessageBuilder("/in").build())
    b.add_content(inner.build())
    assert [m.address for m in parse_packet(b.build().dgram)] == ["/a/0", "/a/1", "/a/2", "/in"]
    dgs = encode_vmc_frame(0.5, (0, 0, 0), (0, 0, 0, 1), np.zeros((21, 3)), np.tile([0, 0, 0, 1.0], (21, 1)))
    msgs = [m for d in dgs for m in parse_packet(d)]
    assert len(msgs) == 24 and msgs[-1].address == "/VMC/Ext/T" and msgs[-1].args == (0.5,)


@pytest.mark.parametrize("data, reason", [
    (NEG4, "bad_size"),  # issue 1
    (bundle() + struct.pack(">i", 0), "bad_size"),  # empty element
    (b"#bundle\0" + TAG + struct.pack(">i", 4096), "bad_size"),  # size beyond the datagram
    (bundle(osc("/a")) + struct.pack(">i", 6) + b"/b\0\0\0\0\0\0", "bad_size"),  # not a multiple of 4
    (b"#bundle\0" + TAG[:4], "truncated"),
    (osc("/umsd/strength", ("a0", "s"), (1.0, "f"))[:-4], "truncated"),  # issue 8: ",sf", float cut off
    (pad(b"/umsd/strength") + pad(b",sf") + pad(b"a0"), "truncated"),
    (osc("/x", (1.0, "f")) + b"\0" * 4, "trailing"),
    (osc("/x", (1, "i"))[:-1], "alignment"),
    (b"", "alignment"),
    (pad(b"nope") + pad(b","), "address"),
    (pad(b"/x") + pad(b"sf"), "type_tag"),
    (pad(b"/x") + pad(b",[f]") + b"\0" * 4, "type_tag"),
    (pad(b"/x") + pad(b",b") + struct.pack(">i", -8), "bad_size"),
    (pad(b"/x") + pad(b",b") + struct.pack(">i", 1 << 30), "bad_size"),
    (pad(b"/\xff\xfe"), "bad_string"),
    (b"/abc", "truncated"),
    (b"x" * 20000, "oversize"),
])
def test_parser_rejects_with_reason(data, reason):
    with pytest.raises(OscError) as e:
        parse_packet(data)
    assert e.value.reason == reason


def test_parser_depth_and_count_limits_bound_the_work():
    m = osc("/a")
    deep = m
    for _ in range(MAX_DEPTH):
        deep = bundle(deep)
    assert len(parse_packet(deep)) == 1
    with pytest.raises(OscError, match="depth"):
        parse_packet(bundle(deep))
    assert len(parse_packet(bundle(*[m] * MAX_MESSAGES))) == MAX_MESSAGES
    with pytest.raises(OscError, match="too_many"):
        parse_packet(bundle(*[m] * (MAX_MESSAGES + 1)))
    # the worst a 16 KiB datagram can ask for, parsed in well under a millisecond each
    g = np.random.default_rng(1)
    worst = [bundle(*[b"#bundle\0" + TAG] * 1000), bundle(*[m] * 2000), g.bytes(16000)]
    t0 = time.perf_counter()
    for d in worst * 20:
        with pytest.raises(OscError):
            parse_packet(d)
    per_ms = (time.perf_counter() - t0) * 1e3 / 60
    print(json.dumps({"worst_datagram_parse_ms": per_ms}))
    assert per_ms < 5.0


def test_a_bone_cut_before_w_never_reads_as_a_rotation():
    """Issue 8: a Bone/Pos whose w is cut off was read as w = 0 (the bone flipped 180 deg)."""
    full = osc("/VMC/Ext/Bone/Pos", ("Hips", "s"), *[(v, "f") for v in (0, 1, 0, 0, 0, 0, 1)])
    with pytest.raises(OscError, match="truncated"):
        parse_packet(full[:-4])
    asm = VmcAssembler()
    assert asm.feed("/VMC/Ext/Bone/Pos", ("Hips", 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)) is None  # 7 args: refused
    assert asm.counters.reasons == {"arity": 1}


# -- the drivers, on real loopback sockets -------------------------------------------------------
def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_20_byte_bundle_no_longer_hangs_vmc_input_or_osc_control():
    """Issue 1 end to end: the datagram to both UDP ports, then valid traffic still works and
    the server stops on time."""
    from test_live_server import make_server, running, stop, until

    port = _free_udp_port()

    async def scenario():
        server, keep = make_server([{"spec": f"vmc:127.0.0.1:{port}", "name": "m"}])
        task = await running(server)
        m, ctl = server.avatars["m"], server.osc_control
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for _ in range(5):
            tx.sendto(NEG4, ("127.0.0.1", port))
            tx.sendto(NEG4, ("127.0.0.1", ctl.port))
        await until(lambda: m.source.counters.received >= 5 and ctl.counters.received >= 5, 5.0, "datagrams")
        tx.sendto(osc("/umsd/strength", ("m", "s"), (0.5, "f")), ("127.0.0.1", ctl.port))
        await until(lambda: m.strength == 0.5, 5.0, "valid control after the bad bundle")
        rot = np.tile([0.0, 0.0, 0.0, 1.0], (21, 1))
        from umsd_live.adapters.vmc_codec import load_vrm
        for k in range(6):
            for dg in encode_vmc_frame(k / 60, (0, 0, 0), (0, 0, 0, 1), load_vrm().vrm_rest_offsets(), rot):
                tx.sendto(dg, ("127.0.0.1", port))
            await asyncio.sleep(1 / 60)
        await until(lambda: m.stats.frames_out >= 5, 5.0, "valid VMC frames")
        tx.close()
        t0 = time.monotonic()
        await stop(server, task)
        return {"vmc": dict(m.source.counters.reasons), "ctl": dict(ctl.counters.reasons),
                "out": m.stats.frames_out, "stop_s": time.monotonic() - t0}

    res = asyncio.run(asyncio.wait_for(scenario(), 30))
    print(json.dumps(res))
    assert res["vmc"] == {"bad_size": 5} and res["ctl"] == {"bad_size": 5}
    assert res["out"] >= 5 and res["stop_s"] < 2.0


def test_a_cut_strength_message_sets_nothing():
    """Issue 8 over the control port: `/umsd/strength a0` tagged ",sf" without its float."""
    from test_live_server import make_server, running, stop, until

    async def scenario():
        server, _ = make_server([{"spec": "demo", "name": "a0"}])
        task = await running(server)
        ctl, a = server.osc_control, server.avatars["a0"]
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.sendto(pad(b"/umsd/strength") + pad(b",sf") + pad(b"a0"), ("127.0.0.1", ctl.port))
        await until(lambda: ctl.counters.received >= 1, 5.0, "datagram")
        await asyncio.sleep(0.05)
        res = {"strength": a.strength, "reasons": dict(ctl.counters.reasons), "applied": ctl.counters.frames}
        tx.close()
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 30))
    assert res == {"strength": 1.0, "reasons": {"truncated": 1}, "applied": 0}
