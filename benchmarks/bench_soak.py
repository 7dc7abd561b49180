"""Soak test of `umsd live` (issue 19): 4 avatars for --minutes (30 by default) with malformed
traffic mixed in; memory (RSS) over time, end-to-end latency per avatar, drops by reason.

    python benchmarks/bench_soak.py --minutes 30      # JSON to stdout and docs/bench/soak.json

The server runs as `umsd live` in its own process with the real model (default checkpoint):
  a0  demo walk (60 fps, clocked)
  a1  BVH replay of a Bandai walk (looping, clocked)
  a2  ZeroMQ input: this script's PUB sends 60 fps valid frames plus ZMQ_BAD_HZ malformed ones
  a3  VMC performer over real UDP whose bone lengths are not the reference (rest offsets x1.1),
      plus VMC_BAD_HZ malformed datagrams
plus CONTROL_BAD_HZ malformed OSC control datagrams, and every STYLE_EVERY_S a style switch of
a1 to a clip given by path, spelled a new way each time (the style cache must not grow).

Latency: a ZeroMQ subscriber here decodes every pose.v1 message; latency = its wall clock at
decode - the message's t_src (the server's ingest stamp: arrival for a0-a3's live inputs, the
due time for the clocked a0 and a1), so it covers ingest -> stylizer -> PUB -> subscriber.
Drops: the server's own drop report lines (one per input/stream and period, by reason) summed,
and the subscriber's seq gaps (frames lost between the server and us). RSS: /proc/PID/status
every SAMPLE_S; flat = the median of the last 2 minutes within 5 % of the median of minutes
1-2 (after warm-up). The JSON is rewritten every minute (partial: true until the end).
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import re
import socket
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import zmq

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from umsd_live.adapters.demo import DemoWalk  # noqa: E402
from umsd_live.adapters.pose_schema import SchemaError, decode_pose, encode_pose  # noqa: E402
from umsd_live.adapters.vmc_codec import encode_canonical_frame, load_vrm  # noqa: E402

DATA = Path(os.environ.get("UMSD_DATA", "/work/shared/data"))
CLIP = DATA / "bandai" / "dataset-1" / "dataset-1_walk_normal_001.bvh"
STYLE_CLIPS = [DATA / "bandai" / "dataset-1" / f"dataset-1_walk_{s}_001.bvh" for s in ("old", "proud", "angry")]
FPS = 60.0
ZMQ_BAD_HZ = 10.0
VMC_BAD_HZ = 10.0
CONTROL_BAD_HZ = 5.0
STYLE_EVERY_S = 30.0
SAMPLE_S = 10.0
DROP_LINE = re.compile(r"^\s+(.+?): dropped (\d+) in the last [\d.]+ s \((.*)\)\s*$")


def free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_mb(pid: int, field: str = "VmRSS") -> float | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def loadavg() -> list[float]:
    with open("/proc/loadavg") as f:
        return [float(x) for x in f.read().split()[:3]]


class Server:
    """`umsd live` in a subprocess, its output into a log file."""

    def __init__(self, args: list[str], log: Path) -> None:
        self.cmd = [sys.executable, "-m", "umsd_live.runtime.cli", "live", *args]
        self.log = log
        self._f = open(log, "w")
        self.proc = subprocess.Popen(self.cmd, stdout=self._f, stderr=subprocess.STDOUT, cwd=REPO)

    def wait_for(self, text: str, timeout: float = 300.0) -> None:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if text in self.log.read_text(errors="replace"):
                return
            if self.proc.poll() is not None:
                raise RuntimeError(f"umsd live exited ({self.proc.returncode}):\n{self.log.read_text()[-2000:]}")
            time.sleep(0.2)
        raise RuntimeError(f"umsd live did not print {text!r} in {timeout:.0f} s")

    def stop(self, timeout: float = 60.0) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()
        finally:
            self._f.close()


class Subscriber(threading.Thread):
    """Decodes every pose.v1 message of the server's PUB: latency, frames, seq gaps, non-finite."""

    def __init__(self, endpoint: str) -> None:
        super().__init__(daemon=True)
        self.sock = zmq.Context.instance().socket(zmq.SUB)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.setsockopt(zmq.RCVHWM, 100000)
        self.sock.setsockopt(zmq.SUBSCRIBE, b"pose.v1.")
        self.sock.connect(endpoint)
        self.stop_ev = threading.Event()
        self.lock = threading.Lock()
        self.lat = defaultdict(list)  # avatar -> ms, whole run
        self.period = defaultdict(list)  # avatar -> ms since the last sample
        self.frames = defaultdict(int)
        self.held = defaultdict(int)
        self.gaps = defaultdict(int)
        self.bad = 0
        self.refused: dict[str, int] = {}  # "avatar reason" -> output messages decode_pose refused
        self._seq = {}

    def run(self) -> None:
        while not self.stop_ev.is_set():
            if not self.sock.poll(100):
                continue
            while True:
                try:
                    parts = self.sock.recv_multipart(zmq.NOBLOCK)
                except zmq.Again:
                    break
                t = time.time()
                try:
                    m = decode_pose(parts)
                except SchemaError as e:  # an output frame the schema refuses: must never happen
                    self.bad += 1
                    who = f"{parts[0][len(b'pose.v1.'):].decode(errors='replace')} {e.reason}" if parts else e.reason
                    self.refused[who] = self.refused.get(who, 0) + 1
                    continue
                with self.lock:
                    last = self._seq.get(m.avatar)
                    if last is not None and m.seq > last + 1:
                        self.gaps[m.avatar] += m.seq - last - 1
                    self._seq[m.avatar] = m.seq
                    if m.stale:
                        self.held[m.avatar] += 1
                        continue
                    ms = (t - m.t_src) * 1e3
                    self.frames[m.avatar] += 1
                    self.lat[m.avatar].append(ms)
                    self.period[m.avatar].append(ms)
                    self.measured(m, t)

    def measured(self, m, t: float) -> None:
        """One more measurement of a decoded frame m received at t (under the lock): none here."""

    def take_period(self) -> dict:
        with self.lock:
            p, self.period = self.period, defaultdict(list)
        return p

    def close(self) -> None:
        self.stop_ev.set()
        if self.is_alive():
            self.join(5)
        self.sock.close()


class Traffic(threading.Thread):
    """The bench's inputs: ZeroMQ and VMC streams at 60 fps with malformed messages among them,
    malformed OSC control, and style-by-path switches."""

    def __init__(self, zmq_ep: str, vmc_port: int, ctl_port: int, seed: int = 0) -> None:
        super().__init__(daemon=True)
        import test_live_fuzz as fz  # the fuzz suite's generators

        self.fz = fz
        self.g = np.random.default_rng(seed)
        self.pub = zmq.Context.instance().socket(zmq.PUB)
        self.pub.setsockopt(zmq.LINGER, 0)
        self.pub.setsockopt(zmq.SNDHWM, 10000)
        self.pub.bind(zmq_ep)
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vmc = ("127.0.0.1", vmc_port)
        self.ctl = ("127.0.0.1", ctl_port)
        self.rest = load_vrm().vrm_rest_offsets() * 1.1  # not the reference bone lengths
        self.walk = DemoWalk()
        self.stop_ev = threading.Event()
        self.sent = defaultdict(int)
        self.error = None

    def run(self) -> None:
        try:
            self._run()
        except Exception as e:  # noqa: BLE001 - reported in the JSON
            self.error = f"{type(e).__name__}: {e}"

    def _run(self) -> None:
        fz, g = self.fz, self.g
        t0 = time.monotonic()
        k = 0
        next_style = t0 + STYLE_EVERY_S
        spell = 0
        while not self.stop_ev.is_set():
            due = t0 + k / FPS
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            elif wait < -1.0:  # this process was starved: skip ahead rather than burst
                k = int((time.monotonic() - t0) * FPS)
                continue
            rot, root = self.walk.pose(k / FPS)
            self.pub.send_multipart(encode_pose("z", k + 1, time.time(), 0.0, FPS, "", 1.0, False, rot, root))
            self.sent["zmq_valid"] += 1
            for dg in encode_canonical_frame(k / FPS, rot, root, rest=self.rest):
                self.udp.sendto(dg, self.vmc)
            self.sent["vmc_valid_frames"] += 1
            if g.random() < ZMQ_BAD_HZ / FPS:
                self.pub.send_multipart(fz.fuzz_zmq(g, rot, root))
                self.sent["zmq_malformed"] += 1
            if g.random() < VMC_BAD_HZ / FPS:
                self.udp.sendto(fz.fuzz_vmc(g), self.vmc)
                self.sent["vmc_malformed"] += 1
            if g.random() < CONTROL_BAD_HZ / FPS:
                self.udp.sendto(fz.fuzz_control(g), self.ctl)
                self.sent["osc_control_malformed"] += 1
            if time.monotonic() >= next_style:
                next_style += STYLE_EVERY_S
                spell += 1
                clip = STYLE_CLIPS[spell % len(STYLE_CLIPS)]
                path = str(clip.parent) + "/." * spell + "/" + clip.name  # a new spelling each time
                self.udp.sendto(fz.osc("/umsd/style", ("a1", "s"), (path, "s"), (0.5, "f")), self.ctl)
                self.sent["style_by_path"] += 1
            k += 1

    def close(self) -> None:
        stop_thread(self, self.pub, self.udp)


def stop_thread(th: threading.Thread, *socks) -> None:
    """Stop a sender thread (its stop_ev), wait for it a while, close its sockets."""
    th.stop_ev.set()
    if th.is_alive():
        th.join(5)
    for s in socks:
        s.close()


def parse_log(text: str) -> dict:
    """The server's drop report lines summed per counter set and reason, and its last stats line
    per avatar."""
    drops: dict = defaultdict(lambda: defaultdict(int))
    totals: dict = defaultdict(int)
    last_stats = {}
    for line in text.splitlines():
        m = DROP_LINE.match(line)
        if m:
            who, n, why = m.group(1), int(m.group(2)), m.group(3)
            totals[who] += n
            listed = 0
            for part in why.split(", "):
                name, _, v = part.rpartition(" ")
                if v.isdigit():
                    drops[who][name] += int(v)
                    listed += int(v)
            if n > listed:  # the report lists the 6 largest reasons
                drops[who]["(unlisted)"] += n - listed
            continue
        s = re.match(r"^\s+\[(\S+)\] \S+\s+in .*dropped (\d+)", line)
        if s:
            last_stats[s.group(1)] = line.strip()
    return {"by_reason": {k: dict(v) for k, v in drops.items()}, "totals": dict(totals), "last_stats": last_stats}


def pct(a, q) -> float | None:
    return round(float(np.percentile(a, q)), 2) if len(a) else None


def summary(lat: dict) -> dict:
    return {av: {"n": len(v), "p50_ms": pct(v, 50), "p99_ms": pct(v, 99), "max_ms": round(float(np.max(v)), 2)}
            for av, v in sorted(lat.items()) if v}


def rss_verdict(samples: list, minutes: float) -> dict:
    t = np.array([s[0] for s in samples], float)
    mb = np.array([s[1] for s in samples], float)
    if len(t) < 2:
        return {"baseline_mb": None, "final_mb": None, "growth_pct": None, "flat_within_5pct": None}
    base_sel = (t >= 60) & (t < 180) if minutes >= 5 else t >= t[len(t) // 2]
    end_sel = t >= t[-1] - 120 if minutes >= 5 else t >= t[-1] - 20
    base = float(np.median(mb[base_sel])) if base_sel.any() else float(mb[0])
    final = float(np.median(mb[end_sel]))
    growth = (final - base) / base * 100
    return {"baseline_mb": round(base, 1), "final_mb": round(final, 1), "growth_pct": round(growth, 2),
            "min_mb": round(float(mb.min()), 1), "max_mb": round(float(mb.max()), 1),
            "flat_within_5pct": bool(abs(growth) <= 5.0),
            "how": "baseline = median RSS of minutes 1-3 (after warm-up), final = median of the last 2 minutes"
            if minutes >= 5 else "short run: baseline = median of the second half's start, final = last 20 s"}


def write_json(path: Path, obj: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=1))
    tmp.replace(path)


def plot(path: Path, timeline: list, rss: list) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax1.plot([s[0] / 60 for s in rss], [s[1] for s in rss])
    ax1.set_ylabel("server RSS (MB)")
    for av in sorted({a for row in timeline for a in row["p99_ms"]}):
        ax2.plot([row["t_s"] / 60 for row in timeline], [row["p99_ms"].get(av) for row in timeline], label=av)
    ax2.set_ylabel(f"latency p99 per {SAMPLE_S:.0f} s (ms)")
    ax2.set_xlabel("minutes")
    ax2.legend()
    ax1.set_title("umsd live soak: 4 avatars, malformed traffic mixed in")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--out", default=str(REPO / "docs" / "bench" / "soak.json"))
    ap.add_argument("--png", default=str(REPO / "docs" / "bench" / "soak.png"))
    ap.add_argument("--log", default=str(REPO / "runs" / "soak_server.log"))
    ap.add_argument("--extra", default="", help="more umsd live flags, one string: --extra='--no-compile'")
    args = ap.parse_args()
    out, log = Path(args.out), Path(args.log)
    log.parent.mkdir(parents=True, exist_ok=True)
    zmq_in, zmq_pub = f"tcp://127.0.0.1:{free_port()}", f"tcp://127.0.0.1:{free_port()}"
    vmc_port, ctl_port = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    duration = args.minutes * 60
    server_args = ["--input", "demo", "--input", f"bvh:{CLIP}", "--input", f"zmq:{zmq_in}#z",
                   "--input", f"vmc:127.0.0.1:{vmc_port}", "--zmq-pub", zmq_pub, "--vmc-out", "off",
                   "--http-port", "0", "--osc-control-port", str(ctl_port), "--stats-every", "10",
                   "--duration", f"{duration + 30:.0f}", *shlex.split(args.extra)]
    traffic = Traffic(zmq_in, vmc_port, ctl_port)  # binds the ZeroMQ input before the server connects
    server = Server(server_args, log)
    result = {"what": "umsd live soak (issue 19): 4 avatars, malformed traffic mixed in",
              "command": " ".join(["umsd live", *server_args]), "minutes": args.minutes,
              "avatars": {"a0": "demo walk 60 fps (clocked)", "a1": f"bvh replay {CLIP.name} (clocked, looping)",
                          "a2": "ZeroMQ input, 60 fps valid + malformed", "a3": "VMC performer over UDP, rest offsets "
                          "x1.1 (not the reference bone lengths), 60 fps + malformed"},
              "machine": {"cpus": os.cpu_count(), "note": "2 cores shared with four other engineers' work (tests, "
                          "builds, benchmarks) during this run: see loadavg; the timings include that contention"},
              "latency_def": "subscriber decode wall clock - t_src (the server's ingest stamp: arrival for live "
                             "inputs, due time for clocked ones), non-stale frames",
              "partial": True}
    try:
        server.wait_for("running")
        sub = Subscriber(zmq_pub)
        sub.start()
        traffic.start()
        t0 = time.monotonic()
        rss, loads, timeline = [], [], []
        next_sample, next_write = t0 + SAMPLE_S, t0 + 60
        while time.monotonic() - t0 < duration and server.proc.poll() is None:
            time.sleep(0.5)
            t = time.monotonic()
            if t >= next_sample:
                next_sample += SAMPLE_S
                mb, la = rss_mb(server.proc.pid), loadavg()
                if mb is not None:
                    rss.append((round(t - t0, 1), round(mb, 1)))
                loads.append((round(t - t0, 1), la[0]))
                p = sub.take_period()
                anon = rss_mb(server.proc.pid, "RssAnon")  # heap growth shows here, mapped libraries in RssFile
                timeline.append({"t_s": round(t - t0, 1), "rss_mb": None if mb is None else round(mb, 1),
                                 "rss_anon_mb": None if anon is None else round(anon, 1),
                                 "load1": la[0], "fps": {a: round(len(v) / SAMPLE_S, 1) for a, v in p.items()},
                                 "p99_ms": {a: pct(v, 99) for a, v in p.items()}})
            if t >= next_write:
                next_write += 60
                result.update(snapshot(t - t0, sub, traffic, rss, loads, timeline, log, args.minutes))
                write_json(out, result)
        elapsed = time.monotonic() - t0
        traffic.close()
        time.sleep(1.0)
        sub.close()
        result["server_exit"] = server.stop()
        result.update(snapshot(elapsed, sub, traffic, rss, loads, timeline, log, args.minutes))
        result["partial"] = False
        try:
            plot(Path(args.png), timeline, rss)
            result["png"] = os.path.relpath(args.png, REPO)
        except Exception as e:  # noqa: BLE001 - the JSON matters more than the picture
            result["png_error"] = f"{type(e).__name__}: {e}"
    finally:
        if server.proc.poll() is None:
            server.stop()
    write_json(out, result)
    print(json.dumps({k: result[k] for k in ("rss", "latency_ms", "drops", "loadavg", "partial") if k in result}))


def snapshot(elapsed, sub, traffic, rss, loads, timeline, log: Path, minutes: float) -> dict:
    with sub.lock:
        lat = {a: list(v) for a, v in sub.lat.items()}
        frames, held, gaps = dict(sub.frames), dict(sub.held), dict(sub.gaps)
    parsed = parse_log(log.read_text(errors="replace"))
    la = [x[1] for x in loads]
    return {"elapsed_s": round(elapsed, 1), "rss": {**rss_verdict(rss, minutes), "samples": rss},
            "latency_ms": summary(lat),
            "frames": {a: {"out": frames.get(a, 0), "rate_fps": round(frames.get(a, 0) / max(elapsed, 1e-9), 2),
                           "held": held.get(a, 0), "subscriber_seq_gaps": gaps.get(a, 0)} for a in sorted(frames)},
            "nonfinite_or_malformed_out": sub.bad, "refused_out_by_avatar_reason": dict(sub.refused),
            "sent": dict(traffic.sent), "traffic_error": traffic.error,
            "drops": {"server_reports": parsed["by_reason"], "server_report_totals": parsed["totals"],
                      "last_stats_lines": parsed["last_stats"],
                      "explained": "input = the adapter's drops of malformed or excess messages by reason (every "
                                   "malformed message sent shows up here); stream = frames the server did not "
                                   "stylise (superseded: waited past max_lag_s; nonfinite_output); late = a "
                                   "clocked replay far behind its clock; subscriber_seq_gaps = lost between the "
                                   "server and this subscriber"},
            "loadavg": {"min": min(la) if la else None, "median": float(np.median(la)) if la else None,
                        "max": max(la) if la else None, "samples_1min": loads},
            "timeline": timeline}


if __name__ == "__main__":
    main()
