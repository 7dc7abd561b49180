"""`umsd stream`: run a BVH file through exactly the live streaming path, as fast as possible.

    umsd stream --input C.bvh (--style S.bvh | --style-name NAME) --out O.bvh
                [--sampling-steps K] [--lookahead L] [--hop H] [--chunk N] [--checkpoint P] [--strength X]

The file is fed to `Stylizer.step` `--chunk` frames at a time with its own timestamps
(so a 60 or 120 Hz file goes through the resampler like a live feed), then flushed; the
result is written at the input's frame rate.
"""
from __future__ import annotations

import json
import time

import numpy as np


def add_arguments(p) -> None:
    from umsd_live.model.settings import renamed_flag

    p.add_argument("--input", required=True, help="content BVH (canonical skeleton or a rig umsd retarget knows)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--style", help="style example clip (BVH)")
    g.add_argument("--style-name", help="a style from the checkpoint's style bank")
    p.add_argument("--out", required=True, help="output BVH")
    p.add_argument("--sampling-steps", dest="steps", type=int, default=2, choices=(1, 2, 4),
                   help="sampling steps K (default 2)")
    renamed_flag(p, "--steps", "--sampling-steps", dest="steps", type=int, choices=(1, 2, 4))
    p.add_argument("--hop", type=int, default=None, help="model frames per window (default: runtime default)")
    p.add_argument("--lookahead", type=int, default=None, help="look-ahead model frames (0 = causal)")
    p.add_argument("--chunk", type=int, default=1, help="input frames per step call (1 = frame by frame)")
    p.add_argument("--strength", type=float, default=1.0)
    p.add_argument("--checkpoint", help="student or default checkpoint (default: the committed student)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.add_argument("--no-ground", action="store_true",
                   help="skip the grounding stage (the performer's foot plants, leg IK, the floor, body limits)")


def run(args) -> int:
    import torch

    from umsd_live.model.motion.bvh import write_bvh
    from umsd_live.model.motion.frames import PoseFrames
    from umsd_live.model.motion.reader import read_canonical
    from umsd_live.model.motion.skeleton import Motion, canonical_to_bvh

    from .stream import StreamSettings, Stylizer

    torch.set_num_threads(max(1, args.threads))
    d = StreamSettings()
    from umsd_live.model.motion.ground import GroundSettings

    settings = StreamSettings(hop=args.hop if args.hop is not None else d.hop,
                              lookahead=args.lookahead if args.lookahead is not None else d.lookahead,
                              steps=args.steps, ground=GroundSettings(enabled=not args.no_ground))
    try:
        mo = read_canonical(args.input)
        sty = Stylizer.from_checkpoint(args.checkpoint, settings=settings)
        style = args.style or args.style_name or sty.default_style
        st = sty.init_state(style, seed=args.seed, strength=args.strength)
    except (ValueError, OSError) as e:  # TransferError, CheckpointError, bad style: all ValueErrors
        print(f"umsd stream: {e}")
        return 2
    from umsd_live.model.motion.resample import nominal_fps

    fps = nominal_fps(mo.fps)  # Bandai's 0.0333333 s frame time means 30 Hz
    T = mo.num_frames
    frames = PoseFrames(np.arange(T) / fps, mo.rot.astype(np.float32), mo.root_pos.astype(np.float32))
    outs = []
    t0 = time.perf_counter()
    for a in range(0, T, max(1, args.chunk)):
        o, st = sty.step(frames.slice(a, a + args.chunk), st)
        outs.append(o)
    o, st = sty.flush(st)
    outs.append(o)
    dt = time.perf_counter() - t0
    out = PoseFrames.concat(outs)
    write_bvh(args.out, canonical_to_bvh(Motion(out.rot.astype(np.float64), out.root_pos.astype(np.float64),
                                                 mo.fps, args.out)))
    summary = {"input": args.input, "style": style, "out": args.out, "frames_in": T, "frames_out": len(out),
               "fps": mo.fps, "steps": settings.steps, "hop": settings.hop, "lookahead": settings.lookahead,
               "checkpoint": sty.checkpoint_path, "distilled": sty.distilled, "ground": not args.no_ground,
               "seconds": round(dt, 3), "ms_per_frame": round(1000 * dt / max(T, 1), 3),
               "realtime_factor": round((T / mo.fps) / max(dt, 1e-9), 2)}
    print(json.dumps(summary) if args.json else
          f"umsd stream: {T} frames ({T / mo.fps:.1f} s) in {dt:.2f} s ({summary['ms_per_frame']} ms/frame, "
          f"{summary['realtime_factor']}x real time), style {style!r}, K={settings.steps} hop={settings.hop} "
          f"lookahead={settings.lookahead} -> {args.out}")
    return 0
