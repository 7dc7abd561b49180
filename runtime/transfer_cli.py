"""`umsd transfer`: restyle a whole BVH clip offline, with the best model the checkpoint holds.

    umsd transfer --content C.bvh --style S.bvh --out O.bvh [--checkpoint P] [--png F]

Which model: the checkpoint says. A distilled student (the default: the committed
model/checkpoints/student.pt) runs over the clip exactly as `umsd stream` does, frame by frame
through the runtime's stylizer (windows, carried state, K steps, style offsets, grounding). A
teacher checkpoint (model/checkpoints/default.pt) runs the paper's offline sampler, the whole
clip as one bidirectional span (model/eval/transfer.py).

Why the student by default (issue "style a person recognises"): on the evaluation's 64
validation pairs, both grounded, the student's paired error is 0.760 against the teacher's
1.001 (1 = copying the input) and its hands keep 0.91 of the performer's swing against 0.66;
on the validation walk restyled "old" the teacher's hands move 1.5-2.0 cm (input 14-15 cm,
the real elderly take 5-6 cm), a still upper body. The teacher scores higher on SRA (35.9 %
against 29.7) and FMD (17.86 against 20.30), which a still pose of the right posture can pass.
Numbers and commands: docs/eval/README.md.

This is a command beside the runtime, like runtime/stream_eval.py: the one runtime module
besides that one allowed to import model/eval (for the teacher's path; tests/test_layers.py).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from umsd_live.model.eval import transfer as teacher
from umsd_live.model.eval.transfer import SETTINGS, add_arguments  # noqa: F401 - the command's flags

STUDENT_STEPS = (1, 2, 4)


def _fail(msg: str) -> int:
    print(f"umsd transfer: {msg}", file=sys.stderr)
    return 2


def resolve_checkpoint(path: str | None) -> Path:
    """--checkpoint, else what the runtime runs (the committed student, else the teacher)."""
    from .stream import default_stream_checkpoint

    return Path(path) if path is not None else default_stream_checkpoint()


def run(args) -> int:
    import torch

    from umsd_live.model.motion.ground import GroundSettings
    from umsd_live.model.motion.reader import read_canonical
    from umsd_live.model.net.checkpoint import CheckpointError, read_checkpoint, student_config_of

    path = resolve_checkpoint(args.checkpoint)
    try:
        obj = read_checkpoint(path)
        plan = student_config_of(obj, path)
    except CheckpointError as e:
        return _fail(str(e))
    except Exception as e:  # noqa: BLE001 - anything else from deep inside torch: say which file
        return _fail(f"{path}: cannot load checkpoint ({type(e).__name__}: {e})")
    if plan is None:  # a teacher: the offline sampler
        args.checkpoint = str(path)
        return teacher.run(args)
    steps = 2 if args.steps is None else args.steps
    if steps not in STUDENT_STEPS:
        return _fail(f"--sampling-steps {steps}: the student {path} samples in 1, 2 or 4 steps "
                     f"(DDIM step counts are for a teacher checkpoint)")
    if args.guidance is not None:
        return _fail(f"--guidance is the offline teacher's; {path} is a distilled student (pass "
                     f"--checkpoint model/checkpoints/default.pt for the teacher)")
    if args.root != "content":
        return _fail(f"--root {args.root} is the offline teacher's; the student {path} keeps the content's path")
    torch.set_num_threads(max(1, args.threads))
    from umsd_live.model.motion.bvh import write_bvh
    from umsd_live.model.motion.resample import resample_motion
    from umsd_live.model.motion.skeleton import canonical_to_bvh

    from .stream import StreamSettings, Stylizer
    from .stream_cli import stream_clip

    settings = StreamSettings(steps=steps, ground=GroundSettings(enabled=not args.no_ground),
                              condition=not args.no_condition)
    try:
        content = read_canonical(args.content)
        style = read_canonical(args.style)
        sty = Stylizer.from_checkpoint(path, settings=settings)
        st = sty.init_state(args.style, seed=args.seed)
        t0 = time.perf_counter()
        out = stream_clip(sty, st, content, name=f"{Path(args.content).stem}+{Path(args.style).stem}")
        if args.fps is not None and abs(float(args.fps) - out.fps) > 1e-9:
            out = resample_motion(out, float(args.fps))
        dt = time.perf_counter() - t0
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_bvh(args.out, canonical_to_bvh(out))
    except (ValueError, OSError) as e:  # the reader's MotionReadError, a bad checkpoint or style: all name the file
        return _fail(str(e))
    teacher.report(args, content, style, out, f"the streaming student, K={steps}", dt, not args.no_ground)
    return 0


__all__ = ["STUDENT_STEPS", "resolve_checkpoint", "run"]
