"""Issue 19, defect 6: a ZeroMQ garbage flood must not starve the other avatars. The flood
comes from another process over a real loopback socket (as an attacker's would); the demo
avatar on the same server keeps its frame rate, and the flooded input parses no more than its
budget, the newest first, the rest counted as dropped ("budget")."""
from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time

import numpy as np

from umsd_live.adapters.base import Budget, now
from umsd_live.adapters.zmq_io import PARSE_BURST, PARSE_RATE_HZ

from test_live_server import make_server, running, stop, until

FLOOD_S = 3.0

# binds a PUB, prints its endpoint, then on "go": FLOOD_S s of garbage as fast as it can send,
# with one valid frame of avatar z per 1/60 s among it; prints what it sent
FLOOD = r'''
import sys, time, zmq
from umsd_live.adapters.demo import DemoWalk
from umsd_live.adapters.pose_schema import encode_pose
pub = zmq.Context().socket(zmq.PUB)
pub.setsockopt(zmq.LINGER, 0)
pub.setsockopt(zmq.SNDHWM, 1000)
pub.bind("tcp://127.0.0.1:*")
print(pub.getsockopt_string(zmq.LAST_ENDPOINT), flush=True)
rot, root = DemoWalk().pose(0.0)
seq = 0
while sys.stdin.readline().strip() == "probe":
    seq += 1
    pub.send_multipart(encode_pose("z", seq, 0.0, 0.0, 60.0, "", 1.0, False, rot, root))
garbage = [b"pose.v1.z", b"\x93\xff" * 40]
t0 = time.monotonic(); sent = valid = 0
while (t := time.monotonic()) - t0 < float(sys.argv[1]):
    if t - t0 >= valid / 60:
        seq += 1; valid += 1
        pub.send_multipart(encode_pose("z", seq, 0.0, 0.0, 60.0, "", 1.0, False, rot, root))
    for _ in range(100):
        try:
            pub.send_multipart(garbage, zmq.NOBLOCK)
            sent += 1
        except zmq.Again:
            pass
print(sent, valid, flush=True)
'''


def test_budget_grants_rate_times_time_plus_burst():
    # a fake clock in steps of 1/1024 s at 1024 tokens/s: every sum is exact in binary, so the
    # grants are integers to compare exactly (the real clock made this depend on the machine's
    # stalls: a 55 ms pause once granted 55 tokens after the loop)
    t = [0.0]
    b = Budget(1024.0, 128, clock=lambda: t[0])
    got = b.take(50) + b.take(50) + b.take(50)
    assert got == 128  # the burst, at once
    for _ in range(205):
        t[0] += 1.0 / 1024.0
        got += b.take(50)
    assert got == 128 + 205  # rate x time + burst
    assert b.take(10**6) == 0 and b.wait_s(32) == 32 / 1024.0
    t[0] += 1.0  # a long idle refills only up to the burst
    assert b.take(10**6) == 128


def test_a_zeromq_garbage_flood_does_not_starve_the_demo_avatar():
    flood = subprocess.Popen([sys.executable, "-c", FLOOD, str(FLOOD_S)], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    try:
        endpoint = flood.stdout.readline().strip()

        async def scenario():
            server, keep = make_server([{"spec": f"zmq:{endpoint}", "name": "z"}, {"spec": "demo", "name": "d"}],
                                       ws=False, osc=False)
            task = await running(server)
            z, d = server.avatars["z"], server.avatars["d"]
            while z.source.counters.frames == 0:  # PUB/SUB slow joiner: probe until connected
                flood.stdin.write("probe\n")
                flood.stdin.flush()
                await asyncio.sleep(0.05)
            c = z.source.counters
            rx0, d0, lat0 = c.received, d.stats.frames_out, len(d.stats.latencies_ms)
            t0 = now()
            flood.stdin.write("go\n")
            flood.stdin.flush()
            await asyncio.sleep(FLOOD_S)
            t1 = now()
            d_out = d.stats.frames_out - d0
            lat = list(d.stats.latencies_ms)[lat0:]
            parsed = c.received - rx0 - c.reasons.get("budget", 0)
            res = {"flood_s": round(t1 - t0, 2), "d_out": d_out, "d_fps": round(d_out / (t1 - t0), 1),
                   "d_p99_ms": round(float(np.percentile(lat, 99)), 1) if lat else None,
                   "z_received": c.received - rx0, "z_parsed": parsed, "z_reasons": dict(c.reasons),
                   "z_frames": c.frames}
            await stop(server, task)
            return res

        res = asyncio.run(asyncio.wait_for(scenario(), 60))
        sent, valid = map(int, flood.communicate(timeout=30)[0].split())
    finally:
        flood.kill()
    res.update(sent=sent, valid_sent=valid)
    print(json.dumps(res))
    assert sent > 20 * res["z_parsed"]  # a real flood: far more than the budget
    # the budget: what the flooded input parsed in the flood window, at most rate x time + burst
    # (+ the frames of the last wake-up that began inside the window)
    assert res["z_parsed"] <= PARSE_RATE_HZ * (res["flood_s"] + 0.2) + PARSE_BURST
    assert res["z_reasons"].get("budget", 0) > 0
    # the demo avatar kept its rate (it was at 0 frames during such a flood)
    assert res["d_out"] >= 0.8 * 60 * res["flood_s"], res
