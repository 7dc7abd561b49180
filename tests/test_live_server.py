"""The live server in-process on real loopback sockets: fuzzed inputs, control messages over
WebSocket and OSC, and a stopped input that holds, goes stale and resumes without a jump."""
from __future__ import annotations

import asyncio
import json
import math
import os
import socket

import msgpack
import numpy as np
import pytest
import torch
import zmq
from pythonosc.osc_message_builder import OscMessageBuilder
from websockets.asyncio.client import connect

from umsd_live.adapters.base import NullSink
from umsd_live.adapters.demo import DemoWalk
from umsd_live.adapters.pose_schema import encode_pose
from umsd_live.model.motion.quat import quat_angle, quat_from_axis_angle, quat_mul
from umsd_live.runtime.live import build_server
from umsd_live.runtime.passthrough import PassThroughStylizer
from umsd_live.runtime.server import LiveConfig

from conftest import until
from floats import assert_same_bits

STYLES = ("neutral", "old", "proud")


def make_server(inputs, ws=True, osc=True, **kw):
    cfg = LiveConfig(inputs=inputs, zmq_pub=None, vmc_out=None, http_port=0 if ws else None,
                     osc_control_port=0 if osc else None, stats_every_s=0, **kw)
    server = build_server(cfg, PassThroughStylizer(styles=STYLES), log=lambda s: None)
    keep = NullSink(keep=200000)
    server.sinks.append(keep)
    return server, keep


async def running(server):
    await server.start()
    return asyncio.get_running_loop().create_task(server.serve())


async def stop(server, task):
    server.request_stop()
    await task
    await server.shutdown()


def pub_socket():
    ctx = zmq.Context.instance()
    s = ctx.socket(zmq.PUB)
    s.setsockopt(zmq.LINGER, 0)
    s.setsockopt(zmq.SNDHWM, 100000)
    s.bind("tcp://127.0.0.1:*")
    return s, s.getsockopt_string(zmq.LAST_ENDPOINT)


def valid(avatar, seq, rot, root, fps=60.0):
    return encode_pose(avatar, seq, 0.0, 0.0, fps, "", 1.0, False, rot, root)


def fuzz_zmq(g: np.random.Generator, avatar: str, rot, root):
    """One malformed message -> (parts, category)."""
    good = valid(avatar, 1, rot, root)
    d = msgpack.unpackb(good[1])
    kind = g.integers(0, 8)
    if kind == 0:
        return [good[0], good[1][: int(g.integers(1, len(good[1]) - 1))]], "msgpack"
    if kind == 1:
        return [good[0], g.bytes(int(g.integers(1, 400)))], "garbage"
    if kind == 2:
        return [good[0], msgpack.packb({**d, "v": int(g.integers(2, 99))})], "version"
    if kind == 3:
        r = np.array(rot, np.float32)
        r.flat[int(g.integers(0, r.size))] = [np.nan, np.inf, -np.inf][int(g.integers(0, 3))]
        return [good[0], msgpack.packb({**d, "rot": r.tobytes()})], "nan"
    if kind == 4:
        return [good[0], g.bytes(int(g.integers(17_000, 60_000)))], "oversize"
    if kind == 5:
        return [good[0]] * int(g.choice([1, 3])), "frames"
    if kind == 6:
        key = str(g.choice(["seq", "t_src", "fps", "rot", "root_pos", "avatar", "stale"]))
        return [good[0], msgpack.packb({**d, key: [1, 2]})], "schema"
    return [b"pose.v2." + avatar.encode(), good[1]], "version"


def test_fuzzed_zmq_input_is_dropped_and_counted_other_streams_unaffected():
    walk = DemoWalk()
    rot, root = walk.pose(0.0)
    pub, endpoint = pub_socket()
    g = np.random.default_rng(0)
    n_bad = 1200

    async def scenario():
        server, keep = make_server([{"spec": f"zmq:{endpoint}", "name": "z"}, {"spec": "demo", "name": "d"}],
                                   ws=False, osc=False)
        task = await running(server)
        z, d = server.avatars["z"], server.avatars["d"]
        seq = 0
        while z.source.counters.frames == 0:  # PUB/SUB slow joiner: probe until connected
            seq += 1
            pub.send_multipart(valid("z", seq, rot, root))
            await asyncio.sleep(0.02)
        base = z.source.counters.received
        d_out0 = d.stats.frames_out
        sent, cats = 0, {}
        for chunk in range(n_bad // 100):
            for _ in range(100):
                parts, cat = fuzz_zmq(g, "z", rot, root)
                cats[cat] = cats.get(cat, 0) + 1
                pub.send_multipart(parts)
                sent += 1
            await until(lambda: z.source.counters.received - base >= sent, what="fuzz delivery")
            await asyncio.sleep(0.15)  # under the input's parse budget (1000/s, zmq_io.PARSE_RATE_HZ)
        good_before = z.source.counters.frames
        for k in range(20):  # the fuzzed stream still works afterwards
            seq += 1
            pub.send_multipart(valid("z", seq, *walk.pose(k / 60)))
            await asyncio.sleep(1 / 60)
        await until(lambda: z.source.counters.frames >= good_before + 20, what="valid frames after fuzz")
        await asyncio.sleep(0.1)
        res = {"dropped": z.source.counters.dropped, "reasons": dict(z.source.counters.reasons), "cats": cats,
               "d_out": d.stats.frames_out - d_out0, "d_stale": d.stats.stale_events,
               "z_out": z.stats.frames_out, "elapsed": None}
        await stop(server, task)
        return res

    res = asyncio.run(scenario())
    pub.close()
    print(json.dumps(res))
    assert res["dropped"] == n_bad
    cats = res["cats"]
    expect = {"msgpack": cats.get("msgpack", 0) + cats.get("garbage", 0), "version": cats.get("version", 0),
              "nan": cats.get("nan", 0), "size": cats.get("oversize", 0), "frames": cats.get("frames", 0),
              "schema": cats.get("schema", 0)}
    # garbage bytes usually fail msgpack, but some random bytes decode to a non-map ("schema")
    r = res["reasons"]
    assert r.get("msgpack", 0) + r.get("schema", 0) == expect["msgpack"] + expect["schema"]
    for k in ("version", "nan", "size", "frames"):
        assert r.get(k, 0) == expect[k], (k, r, expect)
    assert res["d_out"] > 15 and res["d_stale"] == 0  # the demo stream kept publishing, never stale
    assert res["z_out"] >= 20


def _osc(address, *args_types):
    b = OscMessageBuilder(address)
    for v, t in args_types:
        b.add_arg(v, t)
    return b.build().dgram


def fuzz_osc(g: np.random.Generator) -> bytes:
    kind = g.integers(0, 7)
    if kind == 0:
        return g.bytes(int(g.integers(1, 300)))
    if kind == 1:
        d = _osc("/umsd/strength", ("a0", "s"), (0.5, "f"))
        return d[: int(g.integers(1, len(d) - 1))]
    if kind == 2:
        return _osc("/umsd/strength", ("d", "s"), (float(g.choice([np.nan, np.inf, 5.0, -1.0])), "f"))
    if kind == 3:
        return _osc("/umsd/style", (int(g.integers(0, 9)), "i"), ("old", "s"))
    if kind == 4:
        return b"/umsd/style\0,s\0\0" + b"x" * int(g.integers(17_000, 20_000)) + b"\0\0\0\0"
    if kind == 5:
        return _osc("/umsd/" + "".join(g.choice(list("abcxyz"), 6)), ("d", "s"))
    return _osc("/umsd/blend", ("d", "s"), ("old", "s"), ("proud", "s"), ("w", "s"))


def test_fuzzed_osc_control_dropped_and_counted_then_valid_commands_apply():
    g = np.random.default_rng(1)
    n_bad = 1100

    async def scenario():
        server, keep = make_server([{"spec": "demo", "name": "d"}], ws=False, osc=True)
        task = await running(server)
        osc = server.osc_control
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        addr = ("127.0.0.1", osc.port)
        d = server.avatars["d"]
        out0 = d.stats.frames_out
        sent = 0
        for _ in range(n_bad // 10):  # small chunks: UDP must not overflow the receive buffer
            for _ in range(10):
                tx.sendto(fuzz_osc(g), addr)
                sent += 1
            await until(lambda: osc.counters.received >= sent, what="OSC delivery")
        await asyncio.sleep(0.05)  # let rejected commands (valid syntax, bad value) finish
        bad = osc.counters.dropped
        tx.sendto(_osc("/umsd/strength", ("d", "s"), (0.25, "f")), addr)
        tx.sendto(_osc("/umsd/style", ("d", "s"), ("proud", "s"), (0.0, "f")), addr)
        tx.sendto(_osc("/umsd/avatar/add", ("demo", "s"), ("e", "s")), addr)
        await until(lambda: "e" in server.avatars and d.strength == 0.25 and d.style == "proud", what="OSC control")
        rejected0 = osc.counters.reasons.get("rejected", 0)  # fuzz with valid syntax, e.g. unknown avatar
        tx.sendto(_osc("/umsd/strength", ("nobody", "s"), (0.5, "f")), addr)
        await until(lambda: osc.counters.reasons.get("rejected", 0) > rejected0, what="rejection")
        await asyncio.sleep(0.1)
        res = {"bad": bad, "reasons": dict(osc.counters.reasons), "applied": osc.counters.frames,
               "new_rejections": osc.counters.reasons.get("rejected", 0) - rejected0, "last_error": osc.last_error,
               "state": (d.state.strength, d.state.style), "d_out": d.stats.frames_out - out0,
               "frames_e": sum(1 for f in keep.frames if f.avatar == "e")}
        tx.close()
        await stop(server, task)
        return res

    res = asyncio.run(scenario())
    print(json.dumps(res))
    assert res["bad"] == n_bad  # every malformed/invalid datagram dropped and counted, none applied
    assert res["applied"] == 3 and res["state"] == (0.25, "proud")
    assert res["new_rejections"] == 1 and "nobody" in res["last_error"]
    assert res["d_out"] > 30 and res["frames_e"] > 0


def test_websocket_control_validated_and_fuzzed():
    g = np.random.default_rng(2)

    def bad_message() -> str:
        kind = g.integers(0, 6)
        if kind == 0:
            return g.bytes(int(g.integers(1, 200))).decode("latin-1")
        if kind == 1:
            return json.dumps({"op": "strength", "avatar": "d", "value": float(g.uniform(2.01, 1e6))})
        if kind == 2:
            return '{"op":"strength","avatar":"d","value":NaN}'
        if kind == 3:
            return json.dumps({"op": "style", "avatar": "d", "style": "x" * int(g.integers(257, 2000))})
        if kind == 4:
            return json.dumps({"op": "style", "avatar": "d", "style": "no-such-style"})  # rejected by the server
        return json.dumps({"op": str(g.integers(0, 1000)), "avatar": [1]})

    async def scenario():
        server, keep = make_server([{"spec": "demo", "name": "d"}], ws=True, osc=False)
        task = await running(server)
        url = f"ws://127.0.0.1:{server.ws.port}/ws"
        d = server.avatars["d"]
        errors = 0
        async with connect(url, max_size=2 ** 20) as ws:
            async def call(obj_or_text):
                await ws.send(obj_or_text if isinstance(obj_or_text, str) else json.dumps(obj_or_text))
                while True:
                    m = json.loads(await ws.recv())
                    if m["type"] in ("ack", "error"):
                        return m

            for _ in range(1000):
                if (await call(bad_message()))["type"] == "error":
                    errors += 1
            ok = [await call({"op": "style", "avatar": "d", "style": "old", "crossfade": 0.3, "id": 1}),
                  await call({"op": "strength", "avatar": "*", "value": 0.5}),
                  await call({"op": "blend", "avatar": "d", "a": "old", "b": "proud", "w": 0.3}),
                  await call({"op": "add_avatar", "spec": "demo", "name": "e"})]
            await until(lambda: any(f.avatar == "e" for f in keep.frames), what="new avatar frames")
            rej = [await call({"op": "add_avatar", "spec": "bvh:/no/such/file.bvh"}),
                   await call({"op": "add_avatar", "spec": "demo", "name": "e"}),  # taken
                   await call({"op": "remove_avatar", "avatar": "ghost"})]
            ok.append(await call({"op": "remove_avatar", "avatar": "e"}))
            n_e = sum(1 for f in keep.frames if f.avatar == "e")
            await asyncio.sleep(0.2)
            n_e_after = sum(1 for f in keep.frames if f.avatar == "e")
        # an oversized message closes that connection (1009) and is counted; the server lives on
        async with connect(url) as ws2:
            await ws2.send("x" * 10000)
            try:
                await ws2.recv()
                await ws2.recv()
                await ws2.recv()
            except Exception:
                pass
        await asyncio.sleep(0.1)
        last_d = [f for f in keep.frames if f.avatar == "d"][-1]
        res = {"errors": errors, "ok": [m["type"] for m in ok], "rej": [m["type"] for m in rej],
               "rej_msgs": [m.get("error", "") for m in rej], "id": ok[0].get("id"),
               "state": d.state, "last_style": last_d.style, "last_strength": last_d.strength,
               "n_e": n_e, "n_e_after": n_e_after, "avatars": sorted(server.avatars),
               "control": server.ws.control.as_dict(), "d_stale": d.stats.stale_events}
        await stop(server, task)
        return res

    res = asyncio.run(scenario())
    print(json.dumps({k: v for k, v in res.items() if k != "state"}, default=str))
    assert res["errors"] == 1000
    assert res["ok"] == ["ack"] * 5 and res["rej"] == ["error"] * 3 and res["id"] == 1
    assert "no such file" in res["rej_msgs"][0] and "taken" in res["rej_msgs"][1]
    st = res["state"]
    assert (st.style, st.strength, st.blend) == ("old", 0.5, ("old", "proud", 0.3))
    assert res["last_strength"] == 0.5 and res["last_style"].startswith("old*0.70+proud*0.30")
    assert res["n_e"] > 0 and res["n_e_after"] == res["n_e"] and res["avatars"] == ["d"]
    assert res["control"]["reasons"].get("oversize", 0) == 1
    assert res["d_stale"] == 0


def _angle_deg(a, b) -> float:
    return math.degrees(quat_angle(torch.from_numpy(np.asarray(a)), torch.from_numpy(np.asarray(b))).max().item())


def test_stopped_input_holds_goes_stale_and_resumes_without_jump():
    walk = DemoWalk()
    pub, endpoint = pub_socket()
    turn = quat_from_axis_angle(torch.tensor([0.0, 1.0, 0.0]), torch.tensor(math.pi / 2)).numpy()

    async def scenario():
        server, keep = make_server([{"spec": f"zmq:{endpoint}", "name": "z"}], ws=False, osc=False,
                                   stale_after_s=0.25, resume_s=0.2, hold_hz=20.0)
        task = await running(server)
        z = server.avatars["z"]
        seq = 0
        while z.source.counters.frames == 0:
            seq += 1
            pub.send_multipart(valid("z", seq, *walk.pose(0.0)))
            await asyncio.sleep(0.02)
        for k in range(30):  # 0.5 s of walk
            seq += 1
            pub.send_multipart(valid("z", seq, *walk.pose(k / 60)))
            await asyncio.sleep(1 / 60)
        n_before = len(keep.frames)
        await asyncio.sleep(0.8)  # input stops
        stale_now = z.stale
        n_held = len(keep.frames)
        for k in range(30):  # resumes: the performer turned 90 degrees meanwhile (a big pose jump)
            rot, root = walk.pose(3.0 + k / 60)
            rot = rot.copy()
            rot[0] = quat_mul(torch.from_numpy(turn), torch.from_numpy(rot[0])).numpy()
            seq += 1
            pub.send_multipart(valid("z", seq, rot, root))
            await asyncio.sleep(1 / 60)
        await until(lambda: z.stats.frames_out >= 30 + 30 + 1, what="resumed frames")
        res = {"frames": [f for f in keep.frames if f.avatar == "z"], "n_before": n_before, "n_held": n_held,
               "stale_now": stale_now, "stale_after": z.stale, "events": z.stats.stale_events,
               "raw_jump": None}
        await stop(server, task)
        return res

    res = asyncio.run(scenario())
    pub.close()
    frames = res["frames"]
    assert res["stale_now"] and not res["stale_after"] and res["events"] == 1
    held = [f for f in frames if f.stale]
    assert len(held) >= 5  # held pose republished while stale, flagged stale
    i0 = frames.index(held[0])
    last_live = frames[i0 - 1]
    for f in held:  # holds exactly the last pose (copied bits: the held frame is republished as is)
        assert_same_bits(f.rot, last_live.rot)
        assert_same_bits(f.root_pos, last_live.root_pos)
    assert all(b.seq == a.seq + 1 for a, b in zip(frames, frames[1:]))  # seq continues through the gap
    after = frames[frames.index(held[-1]) + 1:]
    assert not any(f.stale for f in after)
    raw_jump = _angle_deg(held[-1].rot[0], after[-1].rot[0])
    steps = [_angle_deg(a.rot, b.rot) for a, b in zip([held[-1]] + after[:-1], after)]
    normal = max(_angle_deg(a.rot, b.rot) for a, b in zip(frames[:i0 - 1], frames[1:i0]))
    print(json.dumps({"raw_jump_deg": raw_jump, "max_step_after_resume_deg": max(steps),
                      "max_step_while_live_deg": normal, "held_frames": len(held)}))
    assert raw_jump > 60  # the input really jumped
    assert max(steps) < 0.35 * raw_jump  # ...but the published stream crossfaded over several frames
    assert max(steps) < normal + raw_jump / 5


def test_real_stylizer_interface_runs_in_the_server_batched():
    """The streaming Stylizer (issue 4) on a tiny random network: the server batches avatars
    through step_many, publishes its output, and routes controls to it."""
    stream = pytest.importorskip("umsd_live.runtime.stream", reason="runtime/stream.py (issue 4) not installed")
    from umsd_live.model.net.config import UMSDConfig
    from umsd_live.model.net.denoiser import UMSDNet
    from umsd_live.model.net.losses import Normalizer
    from umsd_live.adapters.control import ControlCommand

    torch.manual_seed(0)
    net = UMSDNet(UMSDConfig(d_model=32, d_state=8, d_time=16, n_heads=4)).eval()
    g = torch.Generator().manual_seed(1)
    stats = Normalizer(torch.randn(88, generator=g) * 0.1, torch.rand(88, generator=g) + 0.5,
                       torch.randn(63, generator=g) * 10, torch.rand(63, generator=g) * 20 + 5)
    sty = stream.Stylizer(net, stats, {"a": torch.randn(20, 63) * 10, "b": torch.randn(12, 63)},
                          settings=stream.StreamSettings(hop=4, lookahead=2))
    calls = []
    many = sty.step_many
    sty.step_many = lambda items: calls.append(len(items)) or many(items)  # count batch sizes, same work

    async def scenario():
        cfg = LiveConfig(inputs=[{"spec": "demo", "name": "d"}, {"spec": "demo", "name": "e"}], zmq_pub=None,
                         vmc_out=None, http_port=None, osc_control_port=None, stats_every_s=0)
        server = build_server(cfg, sty, log=lambda s: None)
        keep = NullSink(keep=100000)
        server.sinks.append(keep)
        task = await running(server)
        await until(lambda: len(keep.frames) > 60, timeout=30, what="styled frames")
        ok = await server.control(ControlCommand("style", "d", style="b", crossfade=0.2))
        bad = await server.control(ControlCommand("style", "d", style="nope", crossfade=0.2))
        ok2 = await server.control(ControlCommand("blend", "e", a="a", b="b", w=0.5))

        def last_style(name):
            got = [f for f in list(keep.frames)[-200:] if f.avatar == name]
            return got[-1].style if got else None
        # the commands take effect on the next frames (a crossfade of 0.2 s, a blend at once);
        # waiting for them, not for a fixed time, keeps this independent of the machine's load
        await until(lambda: last_style("d") == "b" and last_style("e") == "a*0.50+b*0.50", timeout=30,
                    what="the new style and the blend on the published frames")
        frames = list(keep.frames)
        await stop(server, task)
        return frames, ok, bad, ok2

    frames, ok, bad, ok2 = asyncio.run(scenario())
    assert ok["ok"] and ok2["ok"] and not bad["ok"] and "nope" in bad["error"]
    assert {f.avatar for f in frames} == {"d", "e"}
    assert max(calls) == 2  # both avatars went through one batched call
    moved = max(float(np.abs(f.rot - f.in_rot).max()) for f in frames)
    assert moved > 1e-3  # published frames are the model's output, not the input
    last = {f.avatar: f.style for f in frames}
    assert last == {"d": "b", "e": "a*0.50+b*0.50"}


class StrictStylizer(PassThroughStylizer):
    """A stylizer that refuses implausible input (as a model with input checks would)."""

    def step(self, frames, state):
        if np.abs(frames.root_pos).max() > 5000:
            raise ValueError("root position beyond 50 m")
        return super().step(frames, state)


class SlotErrorStylizer(PassThroughStylizer):
    """As the real Stylizer and the ProcessPool do: a bad stream's error comes back in its slot
    of step_many's result (the call itself does not raise)."""

    def step_many(self, batch):
        return [ValueError("root position beyond 50 m") if np.abs(f.root_pos).max() > 5000 else self.step(f, s)
                for f, s in batch]


@pytest.mark.parametrize("stylizer", [StrictStylizer, SlotErrorStylizer], ids=["raises", "error-in-slot"])
def test_a_stream_that_breaks_the_stylizer_loses_only_its_own_frames(stylizer):
    walk = DemoWalk()
    pub, endpoint = pub_socket()

    async def scenario():
        cfg = LiveConfig(inputs=[{"spec": f"zmq:{endpoint}", "name": "z"}, {"spec": "demo", "name": "d"}],
                         zmq_pub=None, vmc_out=None, http_port=None, osc_control_port=None, stats_every_s=0)
        logs = []
        server = build_server(cfg, stylizer(), log=logs.append)
        keep = NullSink(keep=100000)
        server.sinks.append(keep)
        task = await running(server)
        z, d = server.avatars["z"], server.avatars["d"]
        rot, root = walk.pose(0.0)
        for k in range(40):
            far = root + np.array([9000.0, 0, 0], np.float32)
            pub.send_multipart(valid("z", k + 1, rot, far))
            await asyncio.sleep(1 / 60)
        await until(lambda: z.stats.dropped > 10 and d.stats.frames_out > 20, 10.0, "drops and the other stream")
        await asyncio.sleep(0.1)
        res = {"z_dropped": z.stats.dropped, "z_out": z.stats.frames_out, "d_out": d.stats.frames_out,
               "logged": sum("stylizer rejected" in line for line in logs), "err": z.last_error}
        await stop(server, task)
        return res

    res = asyncio.run(scenario())
    pub.close()
    assert res["z_out"] == 0 and res["z_dropped"] > 10 and "50 m" in res["err"]
    assert res["d_out"] > 20  # the other stream kept publishing
    assert res["logged"] == 1  # reported once, not per frame


def test_config_refuses_a_compile_setting_that_is_not_a_boolean():
    assert LiveConfig(compile=False).compile is False and LiveConfig().compile is True
    for bad in ("no", 0, None):
        with pytest.raises(ValueError, match="compile must be true or false"):
            LiveConfig(compile=bad)


def test_no_compile_flag_and_toml_key(tmp_path):
    import argparse

    from umsd_live.runtime import live

    p = argparse.ArgumentParser()
    live.add_arguments(p)
    assert live.load_settings(p.parse_args([]))[0].compile is True
    assert live.load_settings(p.parse_args(["--no-compile"]))[0].compile is False
    toml = tmp_path / "live.toml"
    toml.write_text("compile = false\n")
    assert live.load_settings(p.parse_args(["--config", str(toml)]))[0].compile is False
    toml.write_text('compile = "no"\n')
    with pytest.raises(ValueError, match="compile must be true or false"):
        live.load_settings(p.parse_args(["--config", str(toml)]))


def test_the_stylizer_thread_keeps_the_main_threads_openmp_team():
    """OpenMP's thread count is per thread: the server's stylizer thread must run with the
    intra-op thread count set in the main thread, not OpenMP's default of one per core (the
    compiled window graphs' kernels then took 3.5 instead of 0.9 ms per step)."""
    import concurrent.futures
    import ctypes

    from umsd_live.runtime.server import LiveServer

    libs = sorted({line.split()[-1] for line in open("/proc/self/maps") if "libgomp" in line.split()[-1]})
    if not libs:
        pytest.skip("torch does not use GNU OpenMP here")
    omp = ctypes.CDLL(libs[0])

    class Threaded(PassThroughStylizer):
        runs_inline = False  # steps on the server's stylizer thread, as the real Stylizer does

    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cfg = LiveConfig(inputs=[], zmq_pub=None, vmc_out=None, http_port=None, osc_control_port=None,
                         stats_every_s=0)
        server = LiveServer(cfg, Threaded(), make_source=lambda spec, cfg: None)
        assert server._executor.submit(omp.omp_get_max_threads).result() == 1
        server._executor.shutdown()
        with concurrent.futures.ThreadPoolExecutor(1) as plain:  # what a plain new thread gets
            print("OpenMP threads in a plain new thread:", plain.submit(omp.omp_get_max_threads).result())
    finally:
        torch.set_num_threads(prev)


def test_shutdown_closes_the_viewer_port_and_its_upload_folder():
    """The viewer's server is not one of the output sinks (it also takes controls and uploads);
    shutdown closed only those, so its port stayed open and its upload folder stayed behind."""
    async def main():
        server, _ = make_server([{"spec": "demo", "name": "d"}], osc=False)
        task = await running(server)
        await until(lambda: server.ws is not None and server.ws.port, what="the viewer's port")
        port = server.ws.port
        with socket.create_connection(("127.0.0.1", port), timeout=2.0):
            pass  # it listens
        up = server.ws.upload_dir
        await stop(server, task)
        return port, up

    port, up = asyncio.run(main())
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=2.0).close()
    assert up is None or not os.path.exists(up)
