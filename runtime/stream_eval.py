"""`umsd eval-stream`: the evaluation of `umsd eval`, run on the output of the real streaming
path (Stylizer: resampler, encoder, windows with carried state, K-step student, offsets).

    umsd eval-stream [--checkpoint P] [--sampling-steps K] [--hop H] [--lookahead L] [--pairs N] [--json OUT]

Each validation content clip is decoded to poses, streamed through `Stylizer.step` one frame
at a time at 30 fps with the pair's style example as the style, flushed, and the output
poses are encoded back to features for the same classifiers and metrics, the grounding
columns and the paired error of model/eval/paired.py included (`--paired N` cases). The
stylizer grounds its own output (runtime/stream.py), so nothing is wrapped here; `--no-ground`
turns that stage off (StreamSettings.ground.enabled) to score the student's raw output.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

from umsd_live.model.settings import add_flags, setting

FPS = 30.0


class StreamTransfer:
    """A model.eval TransferFn backed by the streaming runtime."""

    def __init__(self, sty, seed: int = 0, chunk: int = 1, strength: float = 1.0):
        self.sty, self.seed, self.chunk, self.strength = sty, seed, chunk, strength
        self.boundaries_hop = sty.settings.hop

    def __call__(self, content: np.ndarray, style_pos: np.ndarray, content_info=None, style_info=None) -> np.ndarray:
        import torch

        from umsd_live.model.motion.features import MotionFeatures, decode, encode
        from umsd_live.model.motion.frames import PoseFrames
        from umsd_live.model.motion.skeleton import Motion

        T = content.shape[0]
        rot = content[:, :84].reshape(T, 21, 4).astype(np.float64)
        rot /= np.linalg.norm(rot, axis=-1, keepdims=True)
        f = MotionFeatures(rot, content[:, 84:].astype(np.float64), 0.0, np.zeros(2), FPS)
        mo = decode(f)
        name = f"__eval_style_{id(style_pos)}"
        self.sty.add_style(name, torch.from_numpy(np.asarray(style_pos, np.float32)))
        st = self.sty.init_state(name, seed=self.seed, strength=self.strength)
        frames = PoseFrames(np.arange(T) / FPS, mo.rot.astype(np.float32), mo.root_pos.astype(np.float32))
        outs = []
        for a in range(0, T, self.chunk):
            o, st = self.sty.step(frames.slice(a, a + self.chunk), st)
            outs.append(o)
        outs.append(self.sty.flush(st)[0])
        self.sty.remove_style(name)
        out = PoseFrames.concat(outs)
        res = encode(Motion(out.rot.astype(np.float64), out.root_pos.astype(np.float64), FPS))
        v = res.vector()
        v[0, 84:87] = content[0, 84:87]  # frame 0's root velocity and yaw rate are padding in `encode`; its height is the output's
        return v


@dataclass(frozen=True)
class EvalStreamSettings:
    """`umsd eval-stream`'s flags, one per field (model/settings.py)."""

    checkpoint: str | None = setting(None, help="student checkpoint (default: the committed student)")
    steps: int = setting(2, flag="--sampling-steps", renamed=("--steps",), choices=(1, 2, 4),
                         help="sampling steps K of the student (default 2)")
    hop: int | None = setting(None)
    lookahead: int | None = setting(None)
    strength: float = setting(1.0, help="style strength (0 = input, 1 = full)")
    smooth_s: float | None = setting(None, help="time constant of the style-offset low-pass, seconds (0 = off; "
                                                "default: StreamSettings')")
    smooth_stages: int | None = setting(None, choices=(1, 2, 3, 4),
                                        help="one-pole stages of that low-pass (default: StreamSettings')")
    no_ground: bool = setting(False, action="store_true", help="turn the stylizer's grounding stage off")
    no_condition: bool = setting(False, action="store_true",
                                 help="feed the model the input's joints as they come (model/motion/condition.py)")
    pairs: int = setting(64)
    paired: int = setting(24, help="paired-error cases (dataset-2 normal takes into the dataset-2 styles; 0 = none)")
    seed: int = setting(0)
    max_frames: int = setting(240)
    json: str | None = setting(None)
    threads: int = setting(1)
    data: str | None = setting(None)
    no_progress: bool = setting(False, action="store_true")


SETTINGS = EvalStreamSettings


def add_arguments(p) -> None:
    add_flags(p, EvalStreamSettings, toml=False)


def run(args) -> int:
    import torch

    from umsd_live.model.eval.classifiers import load_or_train
    from umsd_live.model.eval.evaluate import evaluate, report
    from umsd_live.model.motion.dataset import load_dataset

    from .stream import StreamSettings, Stylizer

    torch.set_num_threads(max(1, args.threads))
    d = StreamSettings()
    try:
        s = StreamSettings(hop=args.hop if args.hop is not None else d.hop,
                           lookahead=args.lookahead if args.lookahead is not None else d.lookahead, steps=args.steps,
                           smooth_s=args.smooth_s if args.smooth_s is not None else d.smooth_s,
                           smooth_stages=args.smooth_stages or d.smooth_stages, condition=not args.no_condition)
    except ValueError as e:
        print(f"umsd eval-stream: {e}", file=sys.stderr)
        return 2
    if args.no_ground:
        from dataclasses import replace

        s = replace(s, ground=replace(s.ground, enabled=False))
    sty = Stylizer.from_checkpoint(args.checkpoint, settings=s)
    ds = load_dataset(args.data, progress=not args.no_progress)
    models = load_or_train(ds, progress=not args.no_progress)
    fn = StreamTransfer(sty, args.seed, strength=Stylizer._check_strength(args.strength))
    label = f"UMSD streaming student K={s.steps} H={s.hop} L={s.lookahead}" + ("" if sty.distilled else " (undistilled)") \
        + (f" strength {args.strength:g}" if args.strength != 1.0 else "") \
        + (f" smooth {s.smooth_stages} x {s.smooth_s:g} s"
           if (s.smooth_s, s.smooth_stages) != (d.smooth_s, d.smooth_stages) else "") \
        + (" no ground" if args.no_ground else "") + (" no condition" if args.no_condition else "")
    boundaries = list(range(s.hop, args.max_frames + 10 * s.hop, s.hop)) if s.hop > 1 else None
    result = evaluate(ds, models, [(label, fn)], args.pairs, args.seed, args.max_frames, boundaries,
                      not args.no_progress, max(args.paired, 0))
    result.update({"checkpoint": sty.checkpoint_path, "mode": "runtime", "steps": s.steps, "hop": s.hop,
                   "lookahead": s.lookahead, "distilled": sty.distilled, "strength": args.strength,
                   "smooth_s": s.smooth_s, "smooth_stages": s.smooth_stages, "grounded": not args.no_ground,
                   "conditioned": not args.no_condition})
    report(result, models, args.json)
    return 0
