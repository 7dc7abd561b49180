"""The one "any BVH on disk -> canonical clip" reader, used by every command and source.

    mo = read_canonical("walk.bvh")      # -> skeleton.Motion, canonical joints, the file's rate
    mo = to_model_rate(mo)               # -> the same clip at MODEL_FPS (slerp when it differs)

Bandai files are on the canonical skeleton already (skeleton.canonical_from_bvh); any other
humanoid rig goes through model/retarget (`any_to_canonical`), imported when first needed
because model/retarget itself builds on this package. Every failure is one MotionReadError
whose message names the file and what is wrong.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from .bvh import BvhError, read_bvh
from .resample import MODEL_FPS, nominal_fps, resample_motion
from .skeleton import Motion, SkeletonError


class MotionReadError(ValueError):
    """A BVH that does not become a canonical clip: missing, malformed, empty or not retargetable."""


def read_canonical(path: str | Path) -> Motion:
    """Any BVH -> a canonical clip; rigs that are not the canonical one go through retargeting."""
    path = str(path)
    if not Path(path).is_file():
        raise MotionReadError(f"BVH file not found: {path}")
    try:
        bvh = read_bvh(path)
    except BvhError as e:
        raise MotionReadError(f"cannot read BVH: {e}") from None
    if bvh.num_frames < 1:
        raise MotionReadError(f"{path}: BVH has no frames")
    from umsd_live.model.retarget import any_to_canonical

    try:
        return any_to_canonical(bvh)
    except (SkeletonError, ValueError) as e:
        raise MotionReadError(f"{path}: not on the canonical skeleton, and retargeting it failed: {e}") from None


def to_model_rate(m: Motion) -> Motion:
    """m at MODEL_FPS: relabelled when its nominal rate is the model's, else resampled."""
    src = nominal_fps(m.fps)
    if abs(src - MODEL_FPS) < 1e-9:
        return replace(m, fps=MODEL_FPS)
    return resample_motion(m, MODEL_FPS)


__all__ = ["MotionReadError", "read_canonical", "to_model_rate"]
