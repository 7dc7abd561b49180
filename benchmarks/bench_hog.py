"""`umsd live` under a CPU hog (issue 19, defect 12): end-to-end latency per avatar with 2
busy-loop processes on the machine, drops counted by reason.

    python benchmarks/bench_hog.py [--baseline-s 30] [--hog-s 60]   # JSON to stdout, docs/bench/hog.json

One server (real model, default checkpoint) with three avatars: a0 the demo walk, a1 a BVH
replay (both clocked: ingest = the frame's due time), a2 a ZeroMQ input fed by this script at
60 fps. First --baseline-s without the hog, then --hog-s with two `while True: pass` processes
(normal priority, like a browser rendering on the same cores). Latency = the subscriber's decode
time - the message's t_src (see bench_soak.py); for a2 also from this script's own send time
(`a2_from_send`: the newest frame sent before the server's arrival stamp), which adds the time
a frame waited before the server read it. Target (issue): p99 <= 100 ms under the hog.
"""
from __future__ import annotations

import argparse
import bisect
import json
import os
import shlex
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import zmq

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_soak import (CLIP, FPS, REPO, Server, Subscriber, free_port, loadavg, parse_log, pct,  # noqa: E402
                        stop_thread, write_json)

from umsd_live.adapters.demo import DemoWalk  # noqa: E402
from umsd_live.adapters.pose_schema import encode_pose  # noqa: E402

TARGET_P99_MS = 100.0


class Feed(threading.Thread):
    """60 fps valid frames to the server's ZeroMQ input; keeps its send times (wall clock)."""

    def __init__(self, endpoint: str) -> None:
        super().__init__(daemon=True)
        self.pub = zmq.Context.instance().socket(zmq.PUB)
        self.pub.setsockopt(zmq.LINGER, 0)
        self.pub.bind(endpoint)
        self.sent: list[float] = []
        self.stop_ev = threading.Event()

    def run(self) -> None:
        walk, t0, k = DemoWalk(), time.monotonic(), 0
        while not self.stop_ev.is_set():
            wait = t0 + k / FPS - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            rot, root = walk.pose(k / FPS)
            t = time.time()
            self.pub.send_multipart(encode_pose("z", k + 1, t, 0.0, FPS, "", 1.0, False, rot, root))
            self.sent.append(t)
            k += 1

    def close(self) -> None:
        stop_thread(self, self.pub)


class SendTimes(Subscriber):
    """The soak's subscriber, plus a2's latency from the feed's send time."""

    def __init__(self, endpoint: str, feed: Feed) -> None:
        super().__init__(endpoint)
        self.feed = feed
        self.from_send: list[float] = []

    def measured(self, m, t: float) -> None:  # a2's latency from the feed's send time
        if m.avatar == "a2":
            sent = self.feed.sent
            i = bisect.bisect_right(sent, m.t_src) - 1
            if i >= 0:
                self.from_send.append((t - sent[i]) * 1e3)


def phase(sub: SendTimes, log: Path, offset: int, seconds: float, frames0: dict, fs0: int) -> tuple[dict, int]:
    p = sub.take_period()
    text = log.read_text(errors="replace")
    with sub.lock:
        frames = dict(sub.frames)
        fs = sub.from_send[fs0:]
    parsed = parse_log(text[offset:])
    lat = {a: {"n": len(v), "p50_ms": pct(v, 50), "p99_ms": pct(v, 99), "max_ms": round(float(max(v)), 1),
               "rate_fps": round((frames.get(a, 0) - frames0.get(a, 0)) / seconds, 1)} for a, v in sorted(p.items()) if v}
    if fs:
        lat["a2_from_send"] = {"n": len(fs), "p50_ms": pct(fs, 50), "p99_ms": pct(fs, 99),
                               "max_ms": round(float(max(fs)), 1)}
    return {"seconds": seconds, "latency_ms": lat, "drops": parsed["by_reason"],
            "last_stats_lines": parsed["last_stats"], "loadavg": loadavg(),
            "p99_target_met": {a: v["p99_ms"] <= TARGET_P99_MS for a, v in lat.items()}}, len(text)


def run_mode(args, extra: list[str], log: Path) -> dict:
    """One server, its no-hog phase, then its hog phase."""
    zmq_in, zmq_pub = f"tcp://127.0.0.1:{free_port()}", f"tcp://127.0.0.1:{free_port()}"
    total = args.baseline_s + args.hog_s
    server_args = ["--input", "demo", "--input", f"bvh:{CLIP}", "--input", f"zmq:{zmq_in}#z", "--zmq-pub", zmq_pub,
                   "--vmc-out", "off", "--http-port", "0", "--osc-control-port", "0", "--stats-every", "5",
                   "--duration", f"{total + 30:.0f}", *extra]
    feed = Feed(zmq_in)
    server = Server(server_args, log)
    hogs: list[subprocess.Popen] = []
    res = {"command": " ".join(["umsd live", *server_args])}
    try:
        server.wait_for("running")
        feed.start()
        sub = SendTimes(zmq_pub, feed)
        sub.start()
        time.sleep(3.0)  # connections up, first windows out
        sub.take_period()
        offset = len(log.read_text(errors="replace"))
        with sub.lock:
            frames0, fs0 = dict(sub.frames), len(sub.from_send)
        time.sleep(args.baseline_s)
        res["baseline"], offset = phase(sub, log, offset, args.baseline_s, frames0, fs0)
        hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.hogs)]
        with sub.lock:
            frames0, fs0 = dict(sub.frames), len(sub.from_send)
        time.sleep(args.hog_s)
        res["hog"], _ = phase(sub, log, offset, args.hog_s, frames0, fs0)
        res["nonfinite_or_malformed_out"] = sub.bad
        res["subscriber_seq_gaps"] = dict(sub.gaps)
        sub.close()
    finally:
        for h in hogs:
            h.kill()
            h.wait()
        feed.close()
        res["server_exit"] = server.stop()
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline-s", type=float, default=30.0)
    ap.add_argument("--hog-s", type=float, default=60.0)
    ap.add_argument("--hogs", type=int, default=2)
    ap.add_argument("--modes", default="threaded,inline",
                    help="threaded: the default (the stylizer on its own thread); inline: TOML step_inline = true")
    ap.add_argument("--out", default=str(REPO / "docs" / "bench" / "hog.json"))
    ap.add_argument("--log", default=str(REPO / "runs" / "hog_server.log"))
    ap.add_argument("--extra", default="", help="more umsd live flags, one string: --extra='--no-ground'")
    args = ap.parse_args()
    log = Path(args.log)
    log.parent.mkdir(parents=True, exist_ok=True)
    res = {"what": "umsd live under a CPU hog (issue 19, defect 12)",
           "hog": f"{args.hogs} x python -c 'while True: pass' (normal priority)", "target_p99_ms": TARGET_P99_MS,
           "machine": {"cpus": os.cpu_count(), "note": "2 cores shared with four other engineers' work during the "
                       "run (their load is in loadavg, on top of the hog)"},
           "latency_def": "subscriber decode wall clock - t_src (server ingest: due time for the clocked a0, a1; "
                          "arrival for a2); a2_from_send: from this script's send time", "modes": {}}
    for mode in args.modes.split(","):
        extra = shlex.split(args.extra)
        if mode == "inline":
            cfg = log.with_name("hog_inline.toml")
            cfg.write_text("step_inline = true\n")
            extra += ["--config", str(cfg)]
        elif mode != "threaded":
            raise SystemExit(f"--modes: unknown mode {mode!r} (threaded, inline)")
        res["modes"][mode] = run_mode(args, extra, log.with_name(f"{log.stem}_{mode}{log.suffix}"))
        write_json(Path(args.out), res)
    print(json.dumps({m: {ph: {a: v["p99_ms"] for a, v in r[ph]["latency_ms"].items()} for ph in ("baseline", "hog")}
                      for m, r in res["modes"].items()}, indent=1))


if __name__ == "__main__":
    main()
