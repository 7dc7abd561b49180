"""CPU time of the viewer page per second of stream, in headless Chromium, before and after the
render cap (render only when a new frame came; nothing while hidden). Prints one JSON object.

    python benchmarks/bench_viewer_cpu.py [--seconds 10] [--fps 30] [--before-ref REF]

"before" is web_viewer/ as of REF (git archive; default: the commit before the VRM preview),
"after" this checkout's. One server in this process (pass-through stylizer, `demo:FPS` input),
the page in Chromium driven by benchmarks/bench_viewer_cpu.mjs, which reports per second of
stream: the renderer main thread's task time (CDP Performance.getMetrics TaskDuration), its
script time, and the CPU time of the whole browser process tree (/proc: renderer, GPU and
utility processes; WebGL runs on SwiftShader, on the CPU, there). "after_cap_only" keeps 4x
MSAA on (?aa=1), as before, so it shows the render cap alone; plain "after" is the page as
shipped, which also turns MSAA off on a software renderer. "hidden" sets
document.hidden and sends visibilitychange (headless Chromium never hides a page by itself).
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from umsd_live.runtime.live import build_server  # noqa: E402
from umsd_live.runtime.passthrough import PassThroughStylizer  # noqa: E402
from umsd_live.runtime.server import LiveConfig  # noqa: E402

DRIVER = REPO / "benchmarks" / "bench_viewer_cpu.mjs"
BEFORE_REF = "846fcf3"  # the last commit whose viewer rendered on every animation frame


def export_viewer(ref: str, into: str) -> str:
    tar = subprocess.run(["git", "archive", ref, "web_viewer"], cwd=REPO, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", into], input=tar, check=True)
    return os.path.join(into, "web_viewer")


async def measure(web_dir: str, fps: int, seconds: float, mode: str, hidden: bool, query: str = "") -> dict:
    cfg = LiveConfig(inputs=[{"spec": f"demo:{fps}"}], zmq_pub=None, vmc_out=None, http_port=0,
                     osc_control_port=None, stats_every_s=0, web_dir=web_dir)
    server = build_server(cfg, PassThroughStylizer(), log=lambda s: None)
    await server.start()
    task = asyncio.get_running_loop().create_task(server.serve())
    try:
        proc = await asyncio.create_subprocess_exec(
            shutil.which("node"), str(DRIVER), f"http://127.0.0.1:{server.ws.port}/{query}", str(seconds), mode,
            "1" if hidden else "0", cwd=REPO, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
        out, err = await proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"driver failed: {err.decode()[-2000:]}")
        return json.loads(out.decode().strip().splitlines()[-1])
    finally:
        server.request_stop()
        await task
        await server.shutdown()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--fps", type=int, nargs="+", default=[30, 10])
    ap.add_argument("--only", nargs="*", default=None, help="run only these variants (names as printed)")
    ap.add_argument("--before-ref", default=BEFORE_REF)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        before = export_viewer(args.before_ref, tmp)
        after = str(REPO / "web_viewer")
        runs = []
        for fps in args.fps:
            runs += [(f"before_{fps}fps", before, fps, "-", False, ""),
                     (f"after_cap_only_sticks_{fps}fps", after, fps, "sticks", False, "?aa=1"),
                     (f"after_sticks_{fps}fps", after, fps, "sticks", False, ""),
                     (f"after_avatar_{fps}fps", after, fps, "avatar", False, "")]
        fps = args.fps[0]
        runs += [(f"before_hidden_{fps}fps", before, fps, "-", True, ""),
                 (f"after_avatar_hidden_{fps}fps", after, fps, "avatar", True, "")]
        res = {name: asyncio.run(measure(d, f, args.seconds, mode, hidden, q)) for name, d, f, mode, hidden, q in runs
               if args.only is None or name in args.only}
    print(json.dumps({"seconds": args.seconds, "before_ref": args.before_ref,
                      "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(), "runs": res}, indent=1))


if __name__ == "__main__":
    main()
