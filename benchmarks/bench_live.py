"""End-to-end latency of `umsd live`: BVH replay -> stylizer -> ZeroMQ PUB -> a subscriber in
another process, for 1 and 8 avatars, with the pass-through and (when a checkpoint exists)
the UMSD streaming model. Prints one JSON object.

    python benchmarks/bench_live.py [--seconds 8] [--avatars 1 8] [--clip PATH]

ingest_to_publish: frame handed to the server -> handed to the ZeroMQ socket (server clocks).
ingest_to_subscriber: the same start -> decoded by the subscriber (wall clock, same machine).
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from umsd_live.runtime.live import build_server, choose_stylizer  # noqa: E402
from umsd_live.runtime.passthrough import PassThroughStylizer  # noqa: E402
from umsd_live.runtime.server import LiveConfig  # noqa: E402

SUBSCRIBER = r"""
import json, sys, time, zmq
from umsd_live.adapters.pose_schema import decode_pose
ctx = zmq.Context(); s = ctx.socket(zmq.SUB); s.setsockopt(zmq.LINGER, 0)
s.setsockopt(zmq.RCVHWM, 100000); s.setsockopt(zmq.SUBSCRIBE, b"pose.v1."); s.connect(sys.argv[1])
print("ready", flush=True)
lat, t_end = [], time.time() + float(sys.argv[2])
while time.time() < t_end:
    if s.poll(100):
        m = decode_pose(s.recv_multipart())
        if not m.stale:
            lat.append((time.time() - m.t_src) * 1e3)
print(json.dumps(lat))
"""


def summary(x) -> dict:
    a = np.asarray(x, np.float64)
    if a.size == 0:
        return {"median": None, "p99": None, "n": 0}
    return {"median": round(float(np.median(a)), 3), "p99": round(float(np.percentile(a, 99)), 3), "n": int(a.size)}


async def run_config(stylizer, n_avatars: int, clip: str | None, seconds: float, endpoint: str) -> dict:
    spec = f"bvh:{clip}" if clip else "demo:30"
    cfg = LiveConfig(inputs=[{"spec": spec, "name": f"a{i}"} for i in range(n_avatars)], zmq_pub=endpoint,
                     vmc_out=None, http_port=None, osc_control_port=None, stats_every_s=0)
    server = build_server(cfg, stylizer, log=lambda s: None)
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, endpoint, str(seconds + 1.5)], cwd=REPO, env=env,
                           stdout=subprocess.PIPE, text=True)
    assert sub.stdout.readline().strip() == "ready"
    await server.start()
    task = asyncio.get_running_loop().create_task(server.serve())
    await asyncio.sleep(1.0)  # warm-up: stylizer first calls, subscriber connect
    for a in server.avatars.values():
        a.stats.latencies_ms.clear()
    steps0 = len(server.step_ms)
    await asyncio.sleep(seconds)
    server.request_stop()
    await task
    pub_lat = [x for a in server.avatars.values() for x in a.stats.latencies_ms]
    dropped = sum(a.stats.dropped + a.source.counters.dropped for a in server.avatars.values())
    step_ms = server.step_ms[steps0:]
    frames_out = sum(a.stats.frames_out for a in server.avatars.values())
    await server.shutdown()
    out, _ = sub.communicate(timeout=30)
    sub_lat = json.loads(out.strip().splitlines()[-1])
    sub_lat = sub_lat[int(len(sub_lat) * 0.1):]  # drop the warm-up share
    return {"stylizer": getattr(stylizer, "name", type(stylizer).__name__), "avatars": n_avatars,
            "input": "BVH replay " + os.path.basename(clip) if clip else "demo walk 30 fps",
            "ingest_to_publish_ms": summary(pub_lat), "ingest_to_subscriber_ms": summary(sub_lat),
            "step_ms": summary(step_ms), "frames_out": frames_out, "dropped": dropped}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--avatars", type=int, nargs="+", default=[1, 8])
    data = Path(os.environ.get("UMSD_DATA", REPO.parent / "shared" / "data"))
    p.add_argument("--clip", default=str(data / "bandai/dataset-1/dataset-1_walk_normal_001.bvh"))
    p.add_argument("--port", type=int, default=5591)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--no-compile", dest="compile", action="store_false",
                   help="trace the window graphs instead of compiling them (as umsd live --no-compile)")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    clip = args.clip if os.path.isfile(args.clip) else None
    stylizers = [PassThroughStylizer()]
    real, why = choose_stylizer(None, None, False, args.compile)
    if not isinstance(real, PassThroughStylizer):
        stylizers.append(real)
    results = []
    for st in stylizers:
        for n in args.avatars:
            if hasattr(st, "warmup"):  # as umsd live does before it serves: graphs for n avatars
                st.warmup(n)
            results.append(asyncio.run(run_config(st, n, clip, args.seconds, f"tcp://127.0.0.1:{args.port}")))
            if hasattr(st, "graphs"):
                results[-1]["graphs"] = st.graphs()
            time.sleep(0.3)
    print(json.dumps({"bench": "live", "machine": platform.processor() or platform.machine(),
                      "cpus": os.cpu_count(), "threads": args.threads, "seconds": args.seconds, "compile": args.compile,
                      "model": why, "results": results}, indent=1))


if __name__ == "__main__":
    main()
