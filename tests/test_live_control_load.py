"""Issue 19, defects 11 and 12 on real loopback sockets and real BVH files: control work that
reads files runs off the event loop (add_avatar of a large BVH, a style clip by path), with a
bounded style cache and size limits; an avatar beyond what the machine sustains is refused with
a reason; under contention the newest frame wins and latency stays bounded, every frame that is
not stylised counted."""
from __future__ import annotations

import asyncio
import json
import os
import shutil
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from websockets.asyncio.client import connect

from umsd_live.adapters.base import now
from umsd_live.adapters.control import ControlCommand
from umsd_live.runtime.passthrough import PassThroughStylizer
from umsd_live.runtime.live import build_server
from umsd_live.runtime.server import LiveConfig

from test_adapters_osc import osc

from test_live_server import STYLES, running, stop, until

DATA = Path(os.environ.get("UMSD_DATA", "/work/shared/data"))
CLIP = DATA / "bandai" / "dataset-1" / "dataset-1_walk_proud_001.bvh"


class ClipStylizer(PassThroughStylizer):
    """The pass-through plus the style bank calls the server's clip cache uses."""

    loads_clips = True  # StylizerProtocol: the server's StyleClips registers clips through add_style

    def __init__(self):
        super().__init__(styles=STYLES)
        self.added, self.removed = [], []

    def add_style(self, name, positions):
        assert positions.shape[1] == 63 and np.isfinite(np.asarray(positions)).all()
        self.styles.append(name)
        self.added.append(name)

    def remove_style(self, name):
        self.styles.remove(name)
        self.removed.append(name)


class SlowStylizer(PassThroughStylizer):
    """The pass-through at a fixed cost per frame (a stand-in for a heavy model or a slow CPU)."""

    runs_inline = False  # steps on the server's stylizer thread, as the real model does

    def __init__(self, ms_per_frame: float):
        super().__init__(styles=STYLES)
        self.cost = ms_per_frame / 1e3

    def step_many(self, batch):
        time.sleep(self.cost * sum(len(f) for f, _ in batch))
        return super().step_many(batch)


def server_with(stylizer, inputs, **kw):
    cfg = LiveConfig(**{"inputs": inputs, "zmq_pub": None, "vmc_out": None, "http_port": None,
                        "osc_control_port": None, "stats_every_s": 0, **kw})
    return build_server(cfg, stylizer, log=lambda s: None)




def big_bvh(path: Path, repeat: int) -> int:
    """A real Bandai clip with its motion repeated `repeat` times -> bytes written."""
    text = CLIP.read_text()
    head, _, motion = text.partition("MOTION\n")
    lines = motion.splitlines()
    n = int(lines[0].split()[1])
    rows = lines[2:2 + n]
    with open(path, "w") as f:
        f.write(head + "MOTION\n" + f"Frames: {n * repeat}\n" + lines[1] + "\n")
        for _ in range(repeat):
            f.write("\n".join(rows) + "\n")
    return path.stat().st_size


# -- 11: add_avatar of a large BVH, off the loop --------------------------------------------------
def test_add_avatar_of_a_large_bvh_does_not_freeze_the_other_avatars(tmp_path):
    big = tmp_path / "big.bvh"
    size = big_bvh(big, 30)
    huge = tmp_path / "huge.bvh"
    with open(huge, "wb") as f:  # sparse: over the 64 MiB limit without writing it
        f.truncate(65 << 20)

    async def scenario():
        server = server_with(PassThroughStylizer(styles=STYLES), [{"spec": "demo", "name": "d"}],
                             http_port=0, osc_control_port=0)
        task = await running(server)
        d = server.avatars["d"]
        await until(lambda: d.stats.frames_out > 10, 5.0, "demo frames")
        pubs: list[float] = []
        orig = d.finish

        def finish(out, t_pub):  # every publish time of the demo avatar
            pubs.append(t_pub)
            return orig(out, t_pub)

        d.finish = finish
        t0 = now()
        async with connect(f"ws://127.0.0.1:{server.ws.port}/ws") as ws:  # the viewer's control channel
            await ws.send(json.dumps({"op": "add_avatar", "spec": f"bvh:{big}", "name": "b"}))
            while (res := json.loads(await ws.recv()))["type"] not in ("ack", "error"):
                pass
        took = now() - t0
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # and over OSC
        tx.sendto(osc("/umsd/avatar/add", (f"bvh:{huge}", "s"), ("h", "s")), ("127.0.0.1", server.osc_control.port))
        tx.close()
        await until(lambda: server.osc_control.counters.reasons.get("rejected", 0) == 1, 10.0, "OSC refusal")
        refused = {"ok": False, "error": server.osc_control.last_error}
        await asyncio.sleep(0.2)
        gap = float(np.max(np.diff(pubs))) if len(pubs) > 1 else None
        out = {"reply": res, "took_s": round(took, 2), "d_published_during": len(pubs), "max_gap_s": gap,
               "refused": refused, "avatars": sorted(server.avatars), "mb": round(size / 2**20, 1)}
        await stop(server, task)
        return out

    res = asyncio.run(asyncio.wait_for(scenario(), 120))
    print(json.dumps(res))
    assert res["reply"]["type"] == "ack" and res["avatars"] == ["b", "d"]
    assert not res["refused"]["ok"] and "64 MiB" in res["refused"]["error"]
    # on the loop the parse froze every avatar for its whole length (3.8 s for 49 MB); off it,
    # the demo kept publishing while the file loaded (the GIL is shared: it slows, never stops)
    assert res["d_published_during"] >= 0.5 * 60 * res["took_s"], res
    assert res["max_gap_s"] < 1.5, res  # measured 0.07-0.33 s at load 9-11 on 2 cores


# -- 11: style clips by path: off the loop, one cache entry per file, bounded ---------------------
def test_style_clips_by_path_share_one_entry_per_file_and_the_cache_is_bounded(tmp_path):
    copies = []
    for i in range(12):
        p = tmp_path / f"clip{i}.bvh"
        shutil.copy(CLIP, p)
        copies.append(p)
    spellings = [str(CLIP.parent) + "/." * k + "/" + CLIP.name for k in range(30)]
    (tmp_path / "link.bvh").symlink_to(CLIP)
    spellings.append(str(tmp_path / "link.bvh"))
    sty = ClipStylizer()

    async def scenario():
        server = server_with(sty, [{"spec": "demo", "name": "d"}, {"spec": "demo", "name": "e"}])
        task = await running(server)
        replies = [await server.control(ControlCommand("style", avatar="d", style=s, crossfade=0.0))
                   for s in spellings]
        one_file = {"loads": server.clips.loads, "added": len(sty.added), "label": server.avatars["d"].style}
        for p in copies:  # 12 distinct files through avatar e; d keeps its clip
            replies.append(await server.control(ControlCommand("style", avatar="e", style=str(p), crossfade=0.0)))
        missing = await server.control(ControlCommand("style", avatar="e", style=str(tmp_path / "none.bvh")))
        big = tmp_path / "big.bvh"
        with open(big, "wb") as f:
            f.truncate(9 << 20)
        too_big = await server.control(ControlCommand("style", avatar="e", style=str(big)))
        res = {**one_file, "ok": sum(r["ok"] for r in replies), "n": len(replies), "cached": len(server.clips),
               "bank_clips": sum(s.startswith("clip:") for s in sty.styles), "evicted": len(sty.removed),
               "d_style_key": server._setup["d"]["style"][1][0], "missing": missing, "too_big": too_big,
               "hello_styles": server.hello()["styles"]}
        res["d_key_kept"] = res["d_style_key"] in sty.styles
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 120))
    print(json.dumps({k: v for k, v in res.items() if k != "hello_styles"}))
    assert res["ok"] == res["n"] == 43
    assert res["loads"] == 1 and res["added"] == 1 and res["label"] == CLIP.stem  # 31 spellings, one file
    assert res["cached"] <= 8 and res["bank_clips"] == res["cached"] and res["evicted"] == 13 - res["cached"]
    assert res["d_key_kept"]  # the clip avatar d still uses is never evicted
    assert not res["missing"]["ok"] and "none.bvh" in res["missing"]["error"]
    assert not res["too_big"]["ok"] and "MiB" in res["too_big"]["error"]
    assert res["hello_styles"] == list(STYLES)  # cache keys stay out of the viewer's style list


# -- 11: admission control ---------------------------------------------------------------------------
@pytest.mark.parametrize("ms,start,budget,admitted", [(3.0, 2, 0.45, False), (0.0, 1, 0.8, True)])
def test_an_avatar_beyond_the_measured_budget_is_refused_with_the_numbers(ms, start, budget, admitted):
    """3 ms per frame on the stylizer thread: one 60 fps avatar keeps the ticks at least 18 % busy.
    Two (36 %; measured 72 % at load 9: the sleeps overshoot and the thread hand-offs wait for a
    core) and a third projects 54 % or more, over a 45 % budget: refused. The pass-through on the
    loop's thread costs next to nothing: one avatar, and a second fits 80 %: admitted. (The
    measure is wall time, so contention counts: at load 10 the same pass-through with 1 ms on the
    stylizer thread measured 63 % busy for one avatar and a second was refused.)"""
    sty = SlowStylizer(ms) if ms else PassThroughStylizer(styles=STYLES)

    async def scenario():
        server = server_with(sty, [{"spec": "demo", "name": f"d{i}"} for i in range(start)], max_load=budget)
        task = await running(server)
        await asyncio.sleep(1.5)  # a measurement window (admission.MIN_WINDOW_S)
        reply = await server.control(ControlCommand("add_avatar", spec="demo", name="x"))
        load = server.stats()["load"]
        res = {"reply": reply, "avatars": sorted(server.avatars), "load": load}
        await stop(server, task)
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 60))
    print(json.dumps(res))
    assert res["load"]["busy"] >= ms * 0.06 * start * 0.9  # the sleep never undershoots
    if admitted:
        assert res["reply"]["ok"] and "x" in res["avatars"]
    else:
        assert not res["reply"]["ok"] and "x" not in res["avatars"]
        assert "busy" in res["reply"]["error"] and "budget" in res["reply"]["error"]


# -- 12: under contention the newest frame wins ---------------------------------------------------
def test_a_stylizer_slower_than_the_input_sheds_old_frames_and_latency_stays_bounded():
    """25 ms per frame against 60 fps input: stylising every frame needs 1.5 s a second. Queued,
    latency grew without bound up to the 1 s inbox; now frames that waited past max_lag_s are
    superseded (counted) and the published ones wait at most max_lag_s plus one tick."""
    sty = SlowStylizer(25.0)

    async def scenario():
        server = server_with(sty, [{"spec": "demo", "name": "d"}])
        task = await running(server)
        d = server.avatars["d"]
        await until(lambda: d.last_in_t is not None, 5.0, "first frame")
        t_first = d.last_in_t
        await asyncio.sleep(3.0)
        server.request_stop()
        await task  # the tick in flight finishes: no frame is between inbox and publish below
        lat = list(d.stats.latencies_ms)
        s = server.stats()["avatars"]["d"]
        waiting = sum(len(p) for p, _ in d.inbox)
        res = {"p50": float(np.median(lat)), "p99": float(np.percentile(lat, 99)), "in": s["frames_in"],
               "out": s["frames_out"], "dropped": s["dropped_inbox"], "drops": s["stream_drops"],
               "waiting": waiting, "late": d.source.counters.reasons.get("late", 0),
               "timeline_s": d.last_in_shifted, "wall_s": d.last_in_t - t_first}
        await server.shutdown()
        return res

    res = asyncio.run(asyncio.wait_for(scenario(), 60))
    print(json.dumps(res))
    assert res["drops"].get("superseded", 0) > 0.2 * res["in"]
    # every frame handed over is published, superseded or still waiting (the honest count)
    assert res["in"] == res["out"] + res["dropped"] + res["waiting"]
    assert res["dropped"] == res["drops"]["superseded"]
    # waited at most max_lag_s (80 ms) + one step of ~5 frames (125 ms), with room for a loaded machine
    assert res["p99"] < 500.0, res
    # the stylizer's timeline skipped the superseded frames: it covers about the frames it was
    # given (1/60 s each), not the wall time, so its work per tick stays bounded
    assert res["timeline_s"] <= (res["out"] + res["waiting"] + 10) / 60.0 < 0.9 * res["wall_s"], res
