"""Checkpoints: plain dicts of tensors and python values, loadable with torch.load(weights_only=True).

Layout (FORMAT = "umsd-checkpoint", FORMAT_VERSION = 1):
    format, format_version, config (UMSDConfig.to_dict()), stats (normalisation mean/std lists),
    step, model (state_dict; float16 in the committed default), and in training checkpoints
    also optimizer (AdamW state_dict), rng (torch / sampler / generator states), elapsed_s.
    A distilled student also holds student (StudentConfig.to_dict(): its K and timesteps);
    older students hold student_timesteps ({str(K): [t, ...]}) instead, which
    `student_config_of` converts on load.
Written atomically (temp file + rename), so an interrupted save never leaves a torn file.
"""
from __future__ import annotations

import os
import pickle
import zipfile
from pathlib import Path

import torch

from .config import UMSDConfig
from .denoiser import UMSDNet
from .diffusion import StudentConfig
from .losses import Normalizer

FORMAT = "umsd-checkpoint"
FORMAT_VERSION = 1
CHECKPOINT_ENV = "UMSD_CHECKPOINT"
_CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"  # model/checkpoints, in the tree and in an installed wheel


class CheckpointError(ValueError):
    """A checkpoint that cannot be used; the message names the file and the reason."""


def default_checkpoint_path() -> Path:
    """The committed default model (model/checkpoints/default.pt); env UMSD_CHECKPOINT overrides."""
    env = os.environ.get(CHECKPOINT_ENV)
    return Path(env) if env else _CHECKPOINTS / "default.pt"


def save_checkpoint(path: str | Path, model: UMSDNet, config: UMSDConfig, stats: dict, step: int,
                    half: bool = False, student: StudentConfig | None = None, **extra) -> Path:
    path = Path(path)
    if student is not None:
        extra["student"] = student.to_dict()
    path.parent.mkdir(parents=True, exist_ok=True)
    sd = {k: (v.half() if half and v.is_floating_point() else v).detach().cpu().clone()
          for k, v in model.state_dict().items()}
    obj = {"format": FORMAT, "format_version": FORMAT_VERSION, "config": config.to_dict(),
           "stats": dict(stats), "step": int(step), "model": sd, **extra}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)
    return path


def read_checkpoint(path: str | Path, map_location="cpu") -> dict:
    """torch.load(weights_only=True) with clear errors for missing, corrupt and foreign files."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        obj = torch.load(path, map_location=map_location, weights_only=True)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, OSError, ValueError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise CheckpointError(f"{path}: not a readable checkpoint (corrupt, truncated or not a torch file): {first}") from None
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a UMSD checkpoint (no format={FORMAT!r} field)")
    if obj.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format version {obj.get('format_version')} "
                              f"(this code reads {FORMAT_VERSION})")
    for k in ("config", "stats", "model", "step"):
        if k not in obj:
            raise CheckpointError(f"{path}: checkpoint lacks {k!r}")
    return obj


def config_of(obj: dict, path: str | Path = "checkpoint") -> UMSDConfig:
    d = dict(obj["config"])
    try:
        return UMSDConfig.from_dict(d)
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: checkpoint config does not fit this code's UMSDConfig: {e}") from None


def student_config_of(obj: dict, path: str | Path = "checkpoint") -> StudentConfig | None:
    """The checkpoint's StudentConfig: its "student" field, or an older student's
    "student_timesteps" extra converted (over the config's schedule); None for a teacher."""
    cfg = obj.get("config") or {}
    try:
        if obj.get("student") is not None:
            return StudentConfig.from_dict(obj["student"])
        legacy = obj.get("student_timesteps")
        if legacy:
            return StudentConfig.from_legacy(legacy, int(cfg.get("diffusion_steps", 1000)),
                                             str(cfg.get("schedule", "cosine")))
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: checkpoint student sampling config is not usable: {e}") from None
    return None


def arch_mismatch(a: UMSDConfig, b: UMSDConfig) -> list[str]:
    """Network-defining keys that differ, as 'key: a != b'."""
    return [f"{k}: {getattr(a, k)!r} != {getattr(b, k)!r}" for k in UMSDConfig.ARCH_KEYS if getattr(a, k) != getattr(b, k)]


def load_state(model: UMSDNet, sd: dict, path: str | Path = "checkpoint") -> None:
    own = model.state_dict()
    missing = sorted(set(own) - set(sd))
    unexpected = sorted(set(sd) - set(own))
    shapes = [f"{k} {tuple(sd[k].shape)} vs {tuple(own[k].shape)}" for k in own if k in sd and sd[k].shape != own[k].shape]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"missing keys: {', '.join(missing[:8])}{' ...' if len(missing) > 8 else ''}")
        if unexpected:
            parts.append(f"unexpected keys: {', '.join(unexpected[:8])}{' ...' if len(unexpected) > 8 else ''}")
        if shapes:
            parts.append(f"shape mismatches: {'; '.join(shapes[:8])}")
        raise CheckpointError(f"{path}: weights do not fit the model built from its config ({'; '.join(parts)})")
    model.load_state_dict({k: v.to(own[k].dtype) for k, v in sd.items()})


def load_checkpoint(path: str | Path | None = None, device: str | torch.device = "cpu",
                    expect: UMSDConfig | None = None) -> tuple[UMSDNet, UMSDConfig, Normalizer]:
    """Checkpoint (default: default_checkpoint_path()) -> (model in eval mode, float32, config, stats).

    expect: a config the caller needs; differing network keys raise CheckpointError naming them.
    """
    return load_checkpoint_obj(path, device, expect)[:3]


def load_checkpoint_obj(path: str | Path | None = None, device: str | torch.device = "cpu",
                        expect: UMSDConfig | None = None) -> tuple[UMSDNet, UMSDConfig, Normalizer, dict]:
    """`load_checkpoint` plus the checkpoint dict itself (extras such as a style bank), from one read."""
    path = Path(path) if path is not None else default_checkpoint_path()
    obj = read_checkpoint(path)
    cfg = config_of(obj, path)
    if expect is not None:
        diff = arch_mismatch(cfg, expect)
        if diff:
            raise CheckpointError(f"{path}: checkpoint from another config: {'; '.join(diff)}")
    model = UMSDNet(cfg)
    load_state(model, obj["model"], path)
    try:
        stats = Normalizer.from_dict(obj["stats"])
    except ValueError as e:
        raise CheckpointError(f"{path}: {e}") from None
    return model.to(device).eval(), cfg, stats, obj


def export_half(src: str | Path, dst: str | Path) -> dict:
    """Training checkpoint -> model-only float16 checkpoint (the committed default); returns its summary."""
    obj = read_checkpoint(src)
    cfg = config_of(obj, src)
    model = UMSDNet(cfg)
    load_state(model, obj["model"], src)
    keep = {k: obj[k] for k in ("elapsed_s", "train_summary", "hold_out_styles") if k in obj}
    save_checkpoint(dst, model, cfg, obj["stats"], obj["step"], half=True, **keep)
    return {"step": obj["step"], "bytes": Path(dst).stat().st_size, **keep}
