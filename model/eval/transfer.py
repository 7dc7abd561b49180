"""Offline style transfer of BVH files with the UMSD teacher: `umsd transfer --checkpoint TEACHER.pt`.

    umsd transfer --content C.bvh --style S.bvh --out O.bvh --checkpoint model/checkpoints/default.pt [--png F]

`umsd transfer` itself is runtime/transfer_cli.py: by default it runs the committed streaming
student over the whole clip (its output moves: this teacher's upper body is nearly still,
docs/eval/README.md), and this module's `run` when the checkpoint is a teacher.

Pipeline: BVH -> canonical skeleton (model/motion/reader.py: canonical_from_bvh; other humanoid rigs
through model.retarget.retarget_to_canonical) -> the model rate (30 fps, slerp) -> features ->
model.net.sample.sample_clip (DDIM, the whole clip as one bidirectional span) -> decode
from the content's start pose -> back to the content file's rate -> BVH (canonical rig).

Decisions:
- Root motion: by default (`--root content`) the output travels exactly along the
  content's path: its ground velocity and yaw rate are the content's, and only the Hips
  height comes from the model (a style that crouches must lower the hips, or the feet
  would sink into the floor). `--root model` keeps the network's whole root track (a
  style may then change the walking speed, at the price of drifting off the user's path).
- Short inputs are padded, not refused: a content clip shorter than the checkpoint's
  training window is padded to the window by repeating its last frame (as training pads
  short clips) and the output is cut back to the clip's length; a style clip shorter than
  MIN_STYLE_FRAMES (a one-frame pose included) is repeated to that length, i.e. a held pose.
- Default steps (DEFAULT_STEPS = 50 DDIM steps): on the 2-core CPU with the default
  checkpoint a 10 s clip (300 frames) samples in 1.5 s (2.6 s for the whole command, one
  thread); 11 s with two threads fighting a training run for the cores. So ~500 steps would
  still fit in 30 s, but `umsd eval` stops moving past 50 (FMD 17.91 / 17.67 / 17.65 and
  SRA 26.6 / 29.7 / 29.7 % at 10 / 50 / 200 steps): more steps buy nothing.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from umsd_live.model.motion import quat_np as qn
from umsd_live.model.motion.bvh import write_bvh
from umsd_live.model.motion.condition import condition_ref as condition_pose
from umsd_live.model.motion.features import D_MOTION, D_ROT, D_STYLE, MotionFeatures, decode, encode, style_positions
from umsd_live.model.motion.ground import load_limits
from umsd_live.model.motion.reader import MotionReadError, read_canonical, to_model_rate
from umsd_live.model.motion.resample import MODEL_FPS, nominal_fps, resample_motion
from umsd_live.model.motion.skeleton import Motion, canonical_to_bvh
from umsd_live.model.settings import add_flags, setting

DEFAULT_STEPS = 50
MIN_STYLE_FRAMES = 16
DEFAULT_GUIDANCE = 0.5  # style guidance weight (model/net/sample.py): chosen on the validation pairs, docs/eval/README.md
ROOT_MODES = ("content", "model")


class TransferError(ValueError):
    """Bad input to a transfer: the message names the file and what is wrong."""


# --------------------------------------------------------------------------------------- input

def pad_frames(x: np.ndarray, length: int) -> np.ndarray:
    """(T, D) -> (max(T, length), D), padded by repeating the last frame."""
    if x.shape[0] >= length:
        return x
    return np.concatenate([x, np.repeat(x[-1:], length - x.shape[0], 0)], 0)


# --------------------------------------------------------------------------------------- model

def load_model(path: str | Path | None = None):
    """(model, config, stats) from a checkpoint, default model/checkpoints/default.pt.

    Every failure (missing, corrupt, foreign, another config) is a TransferError naming the file.
    """
    from umsd_live.model.net.checkpoint import CheckpointError, default_checkpoint_path, load_checkpoint

    path = Path(path) if path is not None else default_checkpoint_path()
    try:
        return load_checkpoint(path)
    except CheckpointError as e:
        raise TransferError(str(e)) from None
    except Exception as e:  # noqa: BLE001 - anything else from deep inside torch: say which file
        raise TransferError(f"{path}: cannot load checkpoint ({type(e).__name__}: {e})") from None


def apply_root(out: np.ndarray, content: np.ndarray, mode: str) -> np.ndarray:
    """Output (T, 88) raw with its root track per `mode` (module docstring)."""
    if mode == "model":
        return out
    if mode != "content":
        raise ValueError(f"root mode must be one of {ROOT_MODES}, got {mode!r}")
    out = out.copy()
    out[:, D_ROT:D_ROT + 3] = content[:out.shape[0], D_ROT:D_ROT + 3]  # vx, vz, yaw rate
    return out


def sample_features(model, stats, content: np.ndarray, style_pos: np.ndarray, steps: int, seed: int = 0,
                    hop: int | None = None, lookahead: int = 0, sampler: str = "ddim",
                    guidance: float = DEFAULT_GUIDANCE) -> np.ndarray:
    """content (T, 88) raw motion, style_pos (S, 63) raw -> stylised (T, 88) raw, root as the model made it.

    Applies the padding rules of the module docstring around model.net.sample.sample_clip.
    """
    from umsd_live.model.net.sample import sample_clip

    content = np.asarray(content, np.float32)
    style_pos = np.asarray(style_pos, np.float32).reshape(len(style_pos), -1)
    if content.ndim != 2 or content.shape[1] != D_MOTION or content.shape[0] < 1:
        raise TransferError(f"content must be (T >= 1, {D_MOTION}) motion features, got {content.shape}")
    if style_pos.shape[1] != D_STYLE or style_pos.shape[0] < 1:
        raise TransferError(f"style must be (S >= 1, {D_STYLE}) style positions, got {style_pos.shape}")
    if not (np.isfinite(content).all() and np.isfinite(style_pos).all()):
        raise TransferError("content or style features hold NaN/inf")
    if steps < 1:
        raise TransferError(f"--sampling-steps must be >= 1, got {steps}")
    T = content.shape[0]
    window = int(getattr(model.config, "window", 1))
    c = pad_frames(content, window)
    s = pad_frames(style_pos, MIN_STYLE_FRAMES)
    g = torch.Generator().manual_seed(int(seed))
    out = sample_clip(model, stats, torch.from_numpy(c)[None], torch.from_numpy(s)[None], steps=steps,
                      sampler=sampler, hop=hop, lookahead=lookahead, generator=g, guidance=guidance)
    return out[0, :T].numpy().astype(np.float32)


class ModelTransfer:
    """The model as an evaluation transfer function (model/eval/evaluate.py TransferFn).

    Keeps the network's raw outputs by (content path, style path) so that a second row with
    another root mode (`with_root`) costs no second sampling run.
    """

    def __init__(self, model, stats, steps: int = DEFAULT_STEPS, seed: int = 0, root: str = "content",
                 hop: int | None = None, lookahead: int = 0, sampler: str = "ddim",
                 guidance: float = DEFAULT_GUIDANCE):
        if root not in ROOT_MODES:
            raise ValueError(f"root mode must be one of {ROOT_MODES}, got {root!r}")
        self.model, self.stats, self.steps, self.seed = model, stats, steps, seed
        self.root, self.hop, self.lookahead, self.sampler = root, hop, lookahead, sampler
        self.guidance = float(guidance)
        self.raw: dict[tuple[str, str], np.ndarray] = {}

    def __call__(self, content, style_pos, content_info, style_info) -> np.ndarray:
        key = (getattr(content_info, "path", ""), getattr(style_info, "path", ""))
        if key not in self.raw or self.raw[key].shape[0] != len(content):
            self.raw[key] = sample_features(self.model, self.stats, content, style_pos, self.steps, self.seed,
                                            self.hop, self.lookahead, self.sampler, self.guidance)
        return apply_root(self.raw[key], np.asarray(content, np.float32), self.root)

    def with_root(self, root: str) -> "ModelTransfer":
        other = ModelTransfer(self.model, self.stats, self.steps, self.seed, root, self.hop, self.lookahead,
                              self.sampler, self.guidance)
        other.raw = self.raw  # shared on purpose: same samples, other root handling
        return other


def transfer_motion(model, stats, content: Motion, style: Motion, steps: int = DEFAULT_STEPS, seed: int = 0,
                    root: str = "content", out_fps: float | None = None, guidance: float = DEFAULT_GUIDANCE,
                    ground=None, condition: bool = True) -> Motion:
    """Canonical content + style clips (any rate) -> the stylised clip at out_fps (default: content's rate).
    ground: GroundSettings (model/motion/ground.py) to ground the result against the content at
    the model's rate (the performer's plants, leg IK, the floor), or None. condition: the model
    sees the content's joints inside the data's range, and the style's change of a joint it moved
    goes onto the content's own (model/motion/condition.py), as in the stream."""
    c30, s30 = to_model_rate(content), to_model_rate(style)
    c_rot, moved = c30.rot, 0
    lim = load_limits() if condition else None
    if lim is not None:
        c_rot, moved = condition_pose(c30.rot, lim)
    cf, sf = encode(Motion(c_rot, c30.root_pos, c30.fps, c30.name) if moved else c30), encode(s30)
    sp = style_positions(sf).reshape(s30.num_frames, D_STYLE)
    raw = sample_features(model, stats, cf.vector(), sp, steps, seed, guidance=guidance)
    x = apply_root(raw, cf.vector(), root)
    T = x.shape[0]
    feats = MotionFeatures(x[:, :D_ROT].reshape(T, -1, 4).astype(np.float64), x[:, D_ROT:].astype(np.float64),
                           cf.init_yaw, np.asarray(cf.init_xz, np.float64), MODEL_FPS)
    rot = torch.from_numpy(feats.rot)
    feats.rot = (rot / rot.norm(dim=-1, keepdim=True).clamp_min(1e-8)).numpy()
    out = decode(feats, name=f"{Path(content.name).stem}+{Path(style.name).stem}")
    if moved:  # the style's change of each joint condition moved, onto the content's own joint
        n = min(out.num_frames, c30.num_frames)
        m = (c_rot[:n] != c30.rot[:n]).any(-1)  # (n, J)
        rot = out.rot.copy()
        head = rot[:n]  # a view: written through
        head[m] = qn.mul(qn.mul(head[m], qn.conj(c_rot[:n][m])), c30.rot[:n][m])
        out = Motion(rot, out.root_pos, out.fps, out.name)
    if ground is not None and ground.enabled:
        from umsd_live.model.motion.ground import ground_motion

        n = min(out.num_frames, c30.num_frames)
        r, p, _ = ground_motion(c30.rot[:n], c30.root_pos[:n], out.rot[:n], out.root_pos[:n], MODEL_FPS, ground)
        out = Motion(r, p, out.fps, out.name)
    fps = nominal_fps(content.fps) if out_fps is None else float(out_fps)
    return out if abs(fps - MODEL_FPS) < 1e-9 else resample_motion(out, fps)


# --------------------------------------------------------------------------------------- CLI

@dataclass(frozen=True)
class TransferSettings:
    """`umsd transfer`'s flags, one per field (model/settings.py)."""

    content: str | None = setting(None, required=True, help="content BVH (what to do)")
    style: str | None = setting(None, required=True, help="style example BVH (how to do it)")
    out: str | None = setting(None, required=True, help="output BVH (canonical 21-joint rig)")
    steps: int | None = setting(None, flag="--sampling-steps", renamed=("--steps",), metavar="K",
                                help=f"sampling steps: the student's K in {{1, 2, 4}} (default 2), the teacher's "
                                     f"DDIM steps (default {DEFAULT_STEPS}: a 10 s clip within 30 s on 2 CPU cores)")
    checkpoint: str | None = setting(None, help="a distilled student (default: model/checkpoints/student.pt or "
                                                "$UMSD_STUDENT) or the offline diffusion teacher "
                                                "(model/checkpoints/default.pt): the checkpoint says which")
    png: str | None = setting(None, help="also draw content, style example and result side by side into this PNG")
    root: str = setting("content", choices=ROOT_MODES,
                        help="trajectory: the content's path (default) or the model's own root track")
    seed: int = setting(0, help="sampler noise seed")
    guidance: float | None = setting(None, help=f"the teacher's style guidance weight w (model/net/sample.py; "
                                                f"default {DEFAULT_GUIDANCE}, 0 = off)")
    fps: float | None = setting(None, help="output frame rate (default: the content file's)")
    no_ground: bool = setting(False, action="store_true",
                              help="skip the grounding stage (the content's foot plants, leg IK, the floor; on by "
                                   "default with --root content)")
    no_condition: bool = setting(False, action="store_true",
                                 help="feed the model the content's joints as they come, even outside every range the "
                                      "training data reaches (model/motion/condition.py)")
    threads: int = setting(1, help="torch CPU threads (default 1: batch-1 sampling of this model gains nothing from "
                                   "more, and loses much when the cores are shared; 0 = torch default)")


SETTINGS = TransferSettings


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_flags(p, TransferSettings, toml=False)


def run(args: argparse.Namespace) -> int:
    """`umsd transfer` with the offline teacher (runtime/transfer_cli.py picks it for a teacher checkpoint)."""
    steps = DEFAULT_STEPS if args.steps is None else args.steps
    guidance = DEFAULT_GUIDANCE if args.guidance is None else args.guidance
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    try:
        content = read_canonical(args.content)
        style = read_canonical(args.style)
        model, cfg, stats = load_model(args.checkpoint)
        t0 = time.perf_counter()
        from umsd_live.model.motion.ground import GroundSettings

        # grounding locks the content's plants in world space: it needs the content's root path
        ground = None if args.no_ground or args.root != "content" else GroundSettings()
        out = transfer_motion(model, stats, content, style, steps, args.seed, args.root, args.fps, guidance, ground,
                              condition=not args.no_condition)
        dt = time.perf_counter() - t0
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_bvh(args.out, canonical_to_bvh(out))
    except (TransferError, MotionReadError, OSError) as e:
        print(f"umsd transfer: {e}", file=sys.stderr)
        return 2
    report(args, content, style, out, f"the offline teacher, {steps} DDIM steps", dt, ground is not None)
    return 0


def report(args, content: Motion, style: Motion, out: Motion, model: str, seconds: float, grounded: bool) -> None:
    """`umsd transfer`'s summary line and, with --png, its picture (both models' runs)."""
    print(f"wrote {args.out}: {out.num_frames} frames at {out.fps:g} fps ({content.num_frames / content.fps:.1f} s "
          f"content, {model}, {seconds:.1f} s, grounding {'on' if grounded else 'off'})")
    if args.png:
        from umsd_live.model.motion.viz import plot_transfer

        plot_transfer(content, style, out, args.png,
                      title=f"{Path(args.content).name}  +  style of {Path(args.style).name}  ({model})")
        print(f"wrote {args.png}")


__all__ = ["DEFAULT_STEPS", "MIN_STYLE_FRAMES", "ROOT_MODES", "TransferError", "pad_frames", "load_model", "apply_root",
           "sample_features", "ModelTransfer", "transfer_motion", "add_arguments", "report", "run"]
