"""`umsd stream`: run a BVH file through exactly the live streaming path, as fast as possible.

    umsd stream --input C.bvh (--style S.bvh | --style-name NAME) --out O.bvh
                [--sampling-steps K] [--lookahead L] [--hop H] [--chunk N] [--checkpoint P] [--strength X]
                [--png P]

The file is fed to `Stylizer.step` `--chunk` frames at a time with its own timestamps
(so a 60 or 120 Hz file goes through the resampler like a live feed), then flushed; the
result is written at the input's frame rate. --png draws content, style example and result
side by side (model/motion/viz.py, the picture `umsd transfer --png` draws for the teacher).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass

import numpy as np

from umsd_live.model.settings import add_flags, setting


@dataclass(frozen=True)
class StreamCommandSettings:
    """`umsd stream`'s flags, one per field (model/settings.py); not the stylizer's StreamSettings."""

    input: str | None = setting(None, required=True,
                                help="content BVH (canonical skeleton or a rig umsd retarget knows)")
    style: str | None = setting(None, group="style", help="style example clip (BVH)")
    style_name: str | None = setting(None, group="style", help="a style from the checkpoint's style bank")
    out: str | None = setting(None, required=True, help="output BVH")
    steps: int = setting(2, flag="--sampling-steps", renamed=("--steps",), choices=(1, 2, 4),
                         help="sampling steps K (default 2)")
    hop: int | None = setting(None, help="model frames per window (default: runtime default)")
    lookahead: int | None = setting(None, help="look-ahead model frames (0 = causal)")
    chunk: int = setting(1, help="input frames per step call (1 = frame by frame)")
    strength: float = setting(1.0)
    checkpoint: str | None = setting(None, help="student or default checkpoint (default: the committed student)")
    seed: int = setting(0)
    threads: int = setting(1)
    json: bool = setting(False, action="store_true", help="print a JSON summary")
    no_ground: bool = setting(False, action="store_true", help="skip the grounding stage (the performer's foot "
                              "plants, leg IK, the floor, body limits)")
    no_condition: bool = setting(False, action="store_true", help="feed the model the input's joints as they come, "
                                 "even outside every range the training data reaches (model/motion/condition.py)")
    png: str | None = setting(None, help="also draw content, style example and result side by side into this PNG "
                                         "(needs --style: a bank style has no clip to draw)")


SETTINGS = StreamCommandSettings


def add_arguments(p) -> None:
    add_flags(p, StreamCommandSettings, toml=False)


def stream_clip(sty, state, motion, chunk: int = 1, name: str = ""):
    """A canonical clip through `Stylizer.step`, `chunk` frames a call with the file's own
    timestamps (a 60 or 120 Hz file goes through the resampler like a live feed), then flushed
    -> the result (Motion) at the clip's rate. `umsd stream` and `umsd transfer` with a student."""
    from umsd_live.model.motion.frames import PoseFrames
    from umsd_live.model.motion.resample import nominal_fps
    from umsd_live.model.motion.skeleton import Motion

    fps = nominal_fps(motion.fps)  # Bandai's 0.0333333 s frame time means 30 Hz
    T = motion.num_frames
    frames = PoseFrames(np.arange(T) / fps, motion.rot.astype(np.float32), motion.root_pos.astype(np.float32))
    outs = []
    for a in range(0, T, max(1, chunk)):
        o, state = sty.step(frames.slice(a, a + chunk), state)
        outs.append(o)
    o, state = sty.flush(state)
    outs.append(o)
    out = PoseFrames.concat(outs)
    return Motion(out.rot.astype(np.float64), out.root_pos.astype(np.float64), motion.fps, name)


def run(args) -> int:
    import torch

    from umsd_live.model.motion.bvh import write_bvh
    from umsd_live.model.motion.reader import read_canonical
    from umsd_live.model.motion.skeleton import canonical_to_bvh

    from .stream import StreamSettings, Stylizer

    torch.set_num_threads(max(1, args.threads))
    d = StreamSettings()
    from umsd_live.model.motion.ground import GroundSettings

    settings = StreamSettings(hop=args.hop if args.hop is not None else d.hop,
                              lookahead=args.lookahead if args.lookahead is not None else d.lookahead,
                              steps=args.steps, ground=GroundSettings(enabled=not args.no_ground),
                              condition=not args.no_condition)
    if args.png and not args.style:
        print("umsd stream: --png needs --style CLIP.bvh (a bank style has no example clip to draw)")
        return 2
    try:
        mo = read_canonical(args.input)
        example = read_canonical(args.style) if args.png else None
        sty = Stylizer.from_checkpoint(args.checkpoint, settings=settings)
        style = args.style or args.style_name or sty.default_style
        st = sty.init_state(style, seed=args.seed, strength=args.strength)
    except (ValueError, OSError) as e:  # TransferError, CheckpointError, bad style: all ValueErrors
        print(f"umsd stream: {e}")
        return 2
    T = mo.num_frames
    t0 = time.perf_counter()
    result = stream_clip(sty, st, mo, args.chunk, name=args.out)
    dt = time.perf_counter() - t0
    write_bvh(args.out, canonical_to_bvh(result))
    if args.png:
        from pathlib import Path

        from umsd_live.model.motion.viz import plot_transfer

        plot_transfer(mo, example, result, args.png,
                      title=f"umsd stream: {Path(args.input).name} in the style of {Path(args.style).name} "
                            f"(K={settings.steps}, hop {settings.hop}, lookahead {settings.lookahead}"
                            f"{', grounded' if not args.no_ground else ''})")
    summary = {"input": args.input, "style": style, "out": args.out, "frames_in": T, "frames_out": result.num_frames,
               "fps": mo.fps, "steps": settings.steps, "hop": settings.hop, "lookahead": settings.lookahead,
               "checkpoint": sty.checkpoint_path, "distilled": sty.distilled, "ground": not args.no_ground,
               "png": args.png, "seconds": round(dt, 3), "ms_per_frame": round(1000 * dt / max(T, 1), 3),
               "realtime_factor": round((T / mo.fps) / max(dt, 1e-9), 2)}
    print(json.dumps(summary) if args.json else
          f"umsd stream: {T} frames ({T / mo.fps:.1f} s) in {dt:.2f} s ({summary['ms_per_frame']} ms/frame, "
          f"{summary['realtime_factor']}x real time), style {style!r}, K={settings.steps} hop={settings.hop} "
          f"lookahead={settings.lookahead} -> {args.out}")
    return 0
