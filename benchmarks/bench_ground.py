"""Cost of the grounding stage per output frame and avatar, 1 thread, printed as JSON (the same
measurement `umsd bench` reports as "grounding").

    python benchmarks/bench_ground.py [--seconds 10] [--json docs/bench/ground_bench.json]
"""
from __future__ import annotations

import argparse
import json
import os
import sys

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--json")
    a = p.parse_args(argv)
    import torch

    from umsd_live.runtime.bench import demo_frames, grounding_cost, machine_noise

    torch.set_num_threads(1)
    frames = demo_frames(a.seconds + 1.0)
    out = {"machine_noise": machine_noise(2.0), "grounding": grounding_cost(frames, a.seconds + 1.0)}
    text = json.dumps(out, indent=1)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
