"""The knees of a clip through the grounding stage: how fast each knee moves, frame by frame, and
the kicking foot's height, for an input and its outputs (BVH files, any of them). A knee the IK
swings round a raised leg shows as a spike far above the input's and the ungrounded output's.

    umsd stream --input .../dataset-1_kick_normal_001.bvh --style-name normal --out new.bvh
    umsd stream --input ... --style-name normal --no-ground --out raw.bvh
    python benchmarks/plot_knee_jumps.py --input .../dataset-1_kick_normal_001.bvh \\
        raw.bvh:"no grounding" old.bvh:"grounded, at 7515fe7" new.bvh:grounded --out docs/grounding_kick_knees.png
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--input", required=True, help="the performer's clip")
    p.add_argument("outputs", nargs="+", metavar="BVH:LABEL")
    p.add_argument("--out", required=True, help="PNG")
    a = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from umsd_live.model.motion.reader import read_canonical
    from umsd_live.model.motion.skeleton import JOINTS

    inp = read_canonical(a.input)
    clips = [("input", inp)] + [(lab or path, read_canonical(path)) for path, _, lab in
                                (o.partition(":") for o in a.outputs)]
    T = min(m.num_frames for _, m in clips)
    t = np.arange(T - 1) / inp.fps
    fig, axes = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
    colours = ["0.25", "tab:blue", "tab:red", "tab:green", "tab:orange"]
    for k, side in enumerate("LR"):
        j = JOINTS.index(f"LowerLeg_{side}")
        for (label, m), c in zip(clips, colours):
            v = np.linalg.norm(np.diff(m.positions()[:T, j], axis=0), axis=-1)  # (T - 1,) cm a frame
            axes[k].plot(t, v, color=c, lw=1.6 if label == "input" else 1.0,
                         label=f"{label} (max {v.max():.1f})")
        axes[k].set_ylabel(f"knee {side}, cm / frame")
        axes[k].legend(fontsize=7, loc="upper right")
    toe = [JOINTS.index("Toes_L"), JOINTS.index("Toes_R")]
    h = inp.positions()[:T, toe, 1]
    for k, side in enumerate("LR"):
        axes[2].plot(t, h[1:, k], color=("tab:purple", "tab:brown")[k], lw=1.2, label=f"input toe {side}")
    axes[2].set_ylabel("toe height, cm")
    axes[2].set_xlabel("s")
    axes[2].legend(fontsize=7, loc="upper right")
    fig.suptitle("knee speed through the grounding stage (spikes: a knee swung round the leg)", fontsize=10)
    fig.tight_layout()
    fig.savefig(a.out, dpi=100)
    plt.close(fig)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
