"""Whose swing is in the streaming student's legs: the raw (ungrounded) output's toe height on
real walks against the performer's, with the style-offset low-pass as configured and off.

    python benchmarks/leg_swing_probe.py --styles proud,old

For each clip and style: the toe-height spread of the output over the input's (amplitude) and
the lag (ms, > 0: the output later) at which the two toe-height curves correlate best. The
student restyles by per-joint offsets on the performer's pose, low-passed (StreamSettings.
smooth_s); if the model's own legs barely swing, the offsets cancel the performer's swing,
and what is left with the low-pass on is the performer's swing minus a delayed copy of it:
smaller and late. Prints one JSON line per (smooth_s, style).
"""
from __future__ import annotations

import argparse
import glob
import json
import sys
from dataclasses import replace

import numpy as np


def toe_heights(rot: np.ndarray, root: np.ndarray) -> np.ndarray:
    """(T, J, 4), (T, 3) -> (T, L) world toe heights, cm."""
    from umsd_live.model.motion.ground import leg_fk

    pos, _ = leg_fk(rot.astype(np.float64), root.astype(np.float64))  # (T, L, 4, 3)
    return pos[:, :, 3, 1]


def best_lag(a: np.ndarray, b: np.ndarray, max_lag: int = 15) -> int:
    """Frames by which b lags a at their best correlation."""
    a, b = a - a.mean(), b - b.mean()
    cc = [float(np.dot(a[max_lag:-max_lag], np.roll(b, -k)[max_lag:-max_lag])) for k in range(-max_lag, max_lag + 1)]
    return int(np.argmax(cc)) - max_lag


def main(argv=None) -> int:
    import torch

    from umsd_live.model.motion.dataset import data_root
    from umsd_live.model.motion.frames import PoseFrames
    from umsd_live.model.motion.reader import read_canonical
    from umsd_live.model.motion.resample import nominal_fps
    from umsd_live.runtime.stream import StreamSettings, Stylizer

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--clips", default="bandai/dataset-2/dataset-2_walk_normal_00[1-4].bvh",
                   help="glob under the data root (default: four normal walks)")
    p.add_argument("--styles", default="proud,old")
    p.add_argument("--max-frames", type=int, default=600)
    p.add_argument("--checkpoint", help="a student other than the committed one")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    clips = sorted(glob.glob(str(data_root() / a.clips)))
    if not clips:
        print(f"leg_swing_probe: no clip matches {a.clips!r} under {data_root()}", file=sys.stderr)
        return 2
    d = StreamSettings()
    for smooth in (d.smooth_s, 0.0):
        s = replace(d, smooth_s=smooth, ground=replace(d.ground, enabled=False))
        sty = Stylizer.from_checkpoint(a.checkpoint, settings=s)
        for style in a.styles.split(","):
            lags, amps = [], []
            for c in clips:
                m = read_canonical(c)
                T, fps = min(m.num_frames, a.max_frames), nominal_fps(m.fps)
                fr = PoseFrames(np.arange(T) / fps, m.rot[:T].astype(np.float32), m.root_pos[:T].astype(np.float32))
                st, outs = sty.init_state(style), []
                for i in range(T):
                    o, st = sty.step(fr.slice(i, i + 1), st)
                    outs.append(o)
                out = PoseFrames.concat(outs)
                n = len(out)
                yi = toe_heights(m.rot[:n], m.root_pos[:n])[60:]  # after the first 2 s (the stream's start)
                yo = toe_heights(out.rot, out.root_pos)[60:]
                lags.append(1000.0 * np.mean([best_lag(yi[:, L], yo[:, L]) for L in range(2)]) / fps)
                amps.append(float(yo.std() / yi.std()))
            print(json.dumps({"smooth_s": smooth, "style": style, "clips": [c.rsplit("/", 1)[-1] for c in clips],
                              "toe_amplitude": [round(x, 2) for x in amps], "toe_lag_ms": [round(x) for x in lags]}),
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
