"""Inputs the data never had: other rigs' clips and a Bandai walk with its wrists twisted,
through the streaming student with the model's input conditioned (the default) and as it
comes (`--no-condition`). Prints JSON; draws the hands' height over time.

Per clip (every BVH under other-skeletons/ with more than one frame, or the paths given):
  - conditioned: the share of joint rotations model/motion/condition.py moved into the data's
    range;
  - the median height change of each hand and of the head, output against input (cm), beside
    the same for dataset-2's validation walk and run (a rig the model knows: the default style,
    active, bends the elbows and lifts the hands by a few cm there);
  - `--compare OUT.bvh ...`: the same change for outputs made elsewhere (say by an older commit).
The step's cost per input frame on the first clip and on dataset-2's walk, the two stylizers
called in turn (traced window graphs, as `umsd stream` runs them).
The twist probe: dataset-2's validation walk with both wrists turned 90 deg (a leaf joint: no
joint position changes, but no clip holds such a wrist); how far the styled body (all joints
but the hands) moves from the untwisted walk's (cm).

    python benchmarks/unseen_rig_probe.py [--json docs/eval/unseen_rig_probe.json] [--png docs/eval/unseen_rig_mt19.png]
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
PARTS = ("Hand_L", "Hand_R", "Head")


def _stream(sty, mo):
    from umsd_live.runtime.stream_cli import stream_clip

    return stream_clip(sty, sty.init_state(), mo)


def _heights(mo) -> np.ndarray:
    """(T, 3) world heights of PARTS (cm)."""
    from umsd_live.model.motion.skeleton import JOINTS

    return mo.positions()[:, [JOINTS.index(p) for p in PARTS], 1]


def _change(inp, out) -> dict:
    d = np.median(_heights(out), 0) - np.median(_heights(inp), 0)
    return {p: round(float(v), 1) for p, v in zip(PARTS, d)}


def twist_probe(stys: dict, walk) -> dict:
    from umsd_live.model.motion import quat_np as qn
    from umsd_live.model.motion.skeleton import JOINTS, NUM_JOINTS, Motion

    hands = [JOINTS.index("Hand_L"), JOINTS.index("Hand_R")]
    body = [j for j in range(NUM_JOINTS) if j not in hands]
    rot = walk.rot.copy()
    rot[:, hands] = qn.mul(rot[:, hands], np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]))
    twisted = Motion(rot, walk.root_pos, walk.fps, walk.name)
    res = {}
    for name, sty in stys.items():
        a = _stream(sty, walk).positions()[:, body]
        b = _stream(sty, twisted).positions()[:, body]
        d = np.linalg.norm(a - b, axis=-1)
        res[name] = {"mean_cm": round(float(d.mean()), 2), "p99_cm": round(float(np.percentile(d, 99)), 2),
                     "max_cm": round(float(d.max()), 2)}
    return res


def step_cost(stys: dict, mo, rounds: int = 3) -> dict:
    """ms per input frame of Stylizer.step, one frame per call as live, each stylizer on its own
    stream and the two called in turn on every frame, first one then the other (the machine's
    drift and the caches hit both alike)."""
    import time

    from umsd_live.model.motion.frames import PoseFrames
    from umsd_live.model.motion.resample import nominal_fps

    T = mo.num_frames
    fr = PoseFrames(np.arange(T) / nominal_fps(mo.fps), mo.rot.astype(np.float32), mo.root_pos.astype(np.float32))
    costs = {k: [] for k in stys}
    for _ in range(rounds):
        sts = {k: s.init_state() for k, s in stys.items()}
        for i in range(T):
            # the order swaps every frame: the one called first pays for the other's cache misses
            for k, s in (list(stys.items()) if i % 2 == 0 else list(stys.items())[::-1]):
                t0 = time.perf_counter()
                _, sts[k] = s.step(fr.slice(i, i + 1), sts[k])
                costs[k].append(time.perf_counter() - t0)
    res = {}
    for k, c in costs.items():
        c = np.array(c) * 1e3
        res[k] = {"ms_per_input_frame_median": round(float(np.median(c)), 4),
                  "ms_per_input_frame_mean": round(float(c.mean()), 4),
                  "ms_per_input_frame_p99": round(float(np.percentile(c, 99)), 4)}
    return res


def draw(path: str, name: str, inp, outs: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True)
    t = np.arange(inp.num_frames) / inp.fps
    for ax, k, part in zip(axes, (0, 1), PARTS[:2]):
        ax.plot(t, _heights(inp)[:, k], color="0.3", lw=2, label="input")
        for (label, mo), c in zip(outs.items(), ("tab:red", "tab:orange", "tab:blue")):
            h = _heights(mo)[:, k]
            ax.plot(np.arange(len(h)) / mo.fps, h, color=c, lw=1.2, label=label)
        ax.set_title(f"{part} height")
        ax.set_xlabel("s")
    axes[0].set_ylabel("cm")
    axes[1].legend(fontsize=8)
    fig.suptitle(f"{name} through the streaming student (the style bank's default)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("clips", nargs="*", help="BVH files (default: every multi-frame BVH under other-skeletons/)")
    p.add_argument("--compare", nargs="*", default=[], metavar="OUT.bvh",
                   help="outputs made elsewhere, one per clip in order, scored beside (the first also drawn)")
    p.add_argument("--json")
    p.add_argument("--png")
    a = p.parse_args(argv)
    import torch

    from umsd_live.model.motion.condition import condition
    from umsd_live.model.motion.ground import load_limits
    from umsd_live.model.motion.reader import read_canonical
    from umsd_live.model.motion.skeleton import Motion
    from umsd_live.runtime.stream import StreamSettings, Stylizer

    torch.set_num_threads(1)
    data = Path(os.environ.get("UMSD_DATA") or Path(__file__).resolve().parents[2] / "shared" / "data")
    d2 = data / "bandai" / "dataset-2"
    clips = a.clips or [str(f) for f in sorted((data / "other-skeletons").glob("*.bvh"))]
    refs = [] if a.clips else [str(d2 / "dataset-2_walk_normal_008.bvh"), str(d2 / "dataset-2_run_normal_008.bvh")]
    stys = {"conditioned": Stylizer.from_checkpoint(settings=StreamSettings(condition=True)),
            "as it comes": Stylizer.from_checkpoint(settings=StreamSettings(condition=False))}
    lim = load_limits()
    out = {"clips": {}}
    drawn, i = None, -1
    for c in clips:
        mo = read_canonical(c)
        if mo.num_frames < 2:
            continue
        i += 1
        _, moved = condition(mo.rot, lim)
        row = {"frames": mo.num_frames, "conditioned_share": round(moved / (mo.num_frames * (mo.rot.shape[1] - 1)), 3)}
        outs = {k: _stream(s, mo) for k, s in stys.items()}
        row.update({f"height_change_cm_{k}": _change(mo, o) for k, o in outs.items()})
        if i < len(a.compare):
            cmp = read_canonical(a.compare[i])
            row["height_change_cm_compare"] = _change(mo, cmp)
            outs = {f"compare: {Path(a.compare[i]).name}": cmp, **outs}
        out["clips"][Path(c).name] = row
        if drawn is None:
            drawn = (Path(c).name, mo, outs)
    walk = read_canonical(d2 / "dataset-2_walk_normal_008.bvh")
    out["reference_bandai"] = {}
    for c in refs:
        mo = read_canonical(c)
        out["reference_bandai"][Path(c).name] = {f"height_change_cm_{k}": _change(mo, _stream(s, mo))
                                                 for k, s in stys.items()}
    out["twist_probe"] = twist_probe(stys, Motion(walk.rot, walk.root_pos, walk.fps, walk.name))
    for s in stys.values():
        s.warmup(1)
    out["step_cost"] = {}  # the first clip and dataset-2's walk, the two stylizers interleaved
    for name, mo in ([drawn[:2]] if drawn else []) + [(walk.name, walk)]:
        out["step_cost"][Path(name).name] = step_cost(stys, mo)
    if a.png and drawn:
        draw(a.png, *drawn)
    from umsd_live.model.eval.evaluate import emit_json

    emit_json(out, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
