"""Cost of the grounding stage per output frame and avatar, 1 thread, printed as JSON (the same
measurement `umsd bench` reports as "grounding"); beside it, in the same run, the fast path
(ground.ground_frames, model/motion/ground_fast.py) against its NumPy reference twin
(ground.ground_frames_ref), the two called in turn on every frame so the machine's drift hits
both alike, and the whole streaming step per input frame (the student, traced graphs, one frame
per call as live) with grounding on and off, interleaved in rounds.

    python benchmarks/bench_ground.py [--seconds 10] [--json docs/bench/ground_bench.json]
"""
from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def twin_costs(frames, seconds: float) -> dict:
    """ground_frames (fast) and ground_frames_ref, one frame per call, each on its own stream
    state, alternating frame by frame; the same styled stand-in as runtime.bench.grounding_cost
    (legs half a step out of phase); the first second not scored."""
    import time

    import numpy as np

    from umsd_live.model.motion import ground as gnd
    from umsd_live.model.motion import quat_np as qn

    n = min(len(frames), int(seconds * 60))
    rot = frames.rot[:n].astype(np.float64)
    styled = rot.copy()
    styled[:, 13:] = qn.slerp(rot[:, 13:], np.roll(rot[:, 13:], 20, axis=0), 0.5)
    out = {}
    for name, limits in (("strength_1", None), ("strength_above_1", gnd.load_limits())):
        fns = {"fast": gnd.ground_frames, "ref": gnd.ground_frames_ref}
        sts = {k: gnd.init_state() for k in fns}
        costs = {k: [] for k in fns}
        for i in range(n):
            for k, fn in fns.items():
                t0 = time.perf_counter()
                _, _, _, sts[k] = fn(frames.t[i:i + 1], rot[i:i + 1], frames.root_pos[i:i + 1], styled[i:i + 1],
                                     frames.root_pos[i:i + 1], sts[k], None, limits)
                costs[k].append(time.perf_counter() - t0)
        row = {}
        for k, c in costs.items():
            c = np.array(c[60:]) * 1e3
            row[k] = {"ms_per_frame_median": round(float(np.median(c)), 4),
                      "ms_per_frame_p99": round(float(np.percentile(c, 99)), 4)}
        row["ref_over_fast_median"] = round(row["ref"]["ms_per_frame_median"] / row["fast"]["ms_per_frame_median"], 2)
        out[name] = row
    return out


def step_costs(frames, seconds: float, rounds: int = 3) -> dict:
    import time

    import numpy as np

    from umsd_live.model.motion.ground import GroundSettings
    from umsd_live.runtime.stream import StreamSettings, Stylizer

    n = min(len(frames), int(seconds * 60))
    runs = {}
    for on in (True, False):
        sty = Stylizer.from_checkpoint(settings=StreamSettings(ground=GroundSettings(enabled=on)))
        sty.warmup(1)
        runs[on] = (sty, [])
    for _ in range(rounds):
        for on, (sty, costs) in runs.items():
            st = sty.init_state()
            for i in range(n):
                t0 = time.perf_counter()
                _, st = sty.step(frames.slice(i, i + 1), st)
                costs.append(time.perf_counter() - t0)
    res = {}
    for on, (_, costs) in runs.items():
        c = np.array(costs) * 1e3
        res["ground_on" if on else "ground_off"] = {"ms_per_input_frame_median": round(float(np.median(c)), 4),
                                                    "ms_per_input_frame_mean": round(float(c.mean()), 4),
                                                    "ms_per_input_frame_p99": round(float(np.percentile(c, 99)), 4)}
    res["mean_added_ms"] = round(res["ground_on"]["ms_per_input_frame_mean"] - res["ground_off"]["ms_per_input_frame_mean"], 4)
    return res


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--json")
    a = p.parse_args(argv)
    import torch

    from umsd_live.runtime.bench import demo_frames, grounding_cost, machine_noise

    torch.set_num_threads(1)
    frames = demo_frames(a.seconds + 1.0)
    out = {"machine_noise": machine_noise(2.0), "grounding": grounding_cost(frames, a.seconds + 1.0),
           "fast_vs_ref": twin_costs(frames, a.seconds + 1.0), "stylizer_step": step_costs(frames, a.seconds)}
    from umsd_live.model.eval.evaluate import emit_json

    emit_json(out, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
