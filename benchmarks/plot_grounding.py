"""Before/after picture of the grounding stage: a clip through the streaming student, then
grounded, toe trajectories from above and toe height over time (input, styled, styled +
grounding), plus the planted fraction of each.

    python benchmarks/plot_grounding.py --input $UMSD_DATA/bandai/dataset-2/dataset-2_walk_normal_008.bvh \
        --style old --out docs/grounding_walk_old.png
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def stream_and_ground(path: str, style: str, strength: float, checkpoint=None):
    """(fps, input Motion, styled (rot, root), grounded (rot, root), contacts (T, K)) through exactly
    the streaming path (one frame per call, as live), with the stylizer's own grounding off and
    on (same seed, so the styled motion is the one the grounded output corrects)."""
    import torch

    from umsd_live.model.motion.reader import read_canonical
    from umsd_live.model.motion.frames import PoseFrames
    from umsd_live.model.motion.ground import GroundSettings
    from umsd_live.model.motion.resample import nominal_fps
    from umsd_live.runtime.stream import StreamSettings, Stylizer

    torch.set_num_threads(1)
    mo = read_canonical(path)
    fps = nominal_fps(mo.fps)
    T = mo.num_frames
    fr = PoseFrames(np.arange(T) / fps, mo.rot.astype(np.float32), mo.root_pos.astype(np.float32))
    res = []
    for on in (False, True):
        sty = Stylizer.from_checkpoint(checkpoint, settings=StreamSettings(ground=GroundSettings(enabled=on)))
        st = sty.init_state(style, strength=strength)
        outs = []
        for a in range(T):
            o, st = sty.step(fr.slice(a, a + 1), st)
            outs.append(o)
        o, st = sty.flush(st)
        outs.append(o)
        res.append(PoseFrames.concat(outs))
    return fps, mo, res[0], res[1]


def toe_track(rot, root, fps):
    from umsd_live.model.motion.skeleton import Motion

    P = Motion(np.asarray(rot, np.float64), np.asarray(root, np.float64), fps).positions()
    return P[:, [16, 20]]  # (T, 2, 3) Toes_L, Toes_R


def planted(toe, fps, speed=20.0, margin=2.5):
    v = np.hypot(*np.gradient(toe[..., [0, 2]], axis=0).transpose(2, 0, 1)) * fps
    low = toe[..., 1] < np.percentile(toe[..., 1], 5) + margin
    return (v < speed) & low


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--input", required=True)
    p.add_argument("--style", default="old")
    p.add_argument("--strength", type=float, default=1.0)
    p.add_argument("--out", required=True)
    p.add_argument("--checkpoint", help="a student other than the committed one")
    a = p.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fps, mo, styled, grounded = stream_and_ground(a.input, a.style, a.strength, a.checkpoint)
    rows = [("input", toe_track(mo.rot, mo.root_pos, fps), "tab:blue"),
            ("styled", toe_track(styled.rot, styled.root_pos, fps), "tab:red"),
            ("styled + grounding", toe_track(grounded.rot, grounded.root_pos, fps), "tab:green")]
    fig, ax = plt.subplots(3, 1, figsize=(11, 10))
    t = np.arange(len(rows[0][1])) / fps
    for name, toe, c in rows:
        pl = planted(toe, fps)
        lab = f"{name}: planted {pl.any(1).mean() * 100:.0f} % of frames, lowest toe {toe[..., 1].min():.1f} cm"
        for s, ls in ((0, "-"), (1, "--")):
            ax[0].plot(toe[:, s, 0], toe[:, s, 2], ls, color=c, lw=1, label=lab if s == 0 else None)
            ax[1 + s].plot(t, toe[:, s, 1], color=c, lw=1, label=lab)
            ax[1 + s].scatter(t[pl[:, s]], toe[pl[:, s], s, 1], color=c, s=4)
    ax[0].set_title(f"toes from above (x, z cm; left solid, right dashed): {Path(a.input).name} as {a.style!r}")
    ax[0].legend(fontsize=8)
    for s, side in ((1, "left"), (2, "right")):
        ax[s].set_title(f"{side} toe height (cm) over time (s); dots: planted (< 20 cm/s near the floor)")
        ax[s].axhline(0, color="k", lw=0.5)
        ax[s].legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=90)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
