"""BVH-level retargeting: any humanoid BVH onto a profile (or onto another file's rig), and the
canonical entry point the streaming sources use.

    res = retarget_bvh(read_bvh("walk.bvh"), "cmu31")      # -> RetargetResult (.motion BvhMotion)
    mo = retarget_to_canonical(read_bvh("mocap.bvh"))       # -> model.motion.skeleton.Motion
    plan = plan_to_canonical(skeleton)                      # once per live source, then per chunk:
    rot, root = plan.apply(rot, trans)                      #   (T, Js, 4), (T, Js, 3) -> (T, 21, 4), (T, 3)
"""
from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from umsd_live.model.motion.bvh import BvhMotion, BvhSkeleton, read_bvh
from umsd_live.model.motion.skeleton import Motion

from .align import (RetargetPlan, Rig, build_rig, initial_misalignment, make_plan, rest_axes_local,
                    rig_from_profile)
from .guess import RoleMap, resolve_map
from .profiles import get_profile

# a zero pose further than this (mean degrees between bones and their T-pose directions) from
# a T-pose is reported: the rig's rest frames are not a pose, retarget with --rest-frame
NOT_A_TPOSE_DEG = 45.0


@functools.lru_cache(maxsize=None)
def profile_rig(name: str) -> Rig:
    """The aligned rig of a built-in profile (cached; treat as read-only)."""
    return rig_from_profile(get_profile(name))


def rig_from_skeleton(skel: BvhSkeleton, role_map: RoleMap, rest_pose: np.ndarray | None = None,
                      name: str = "") -> tuple[Rig, list[str]]:
    """Align a file's skeleton with its role map. rest_pose (J, 4): local rotations of a frame
    to use as the rig's rest instead of its zero pose. Returns the rig and notes for the user."""
    roles = {r: skel.names.index(n) for r, n in role_map.roles.items()}
    notes: list[str] = []
    init = None
    if rest_pose is not None:
        init = np.asarray(rest_pose, dtype=np.float64)
    elif role_map.profile is not None and role_map.profile.rest_axes:
        cand = rest_axes_local(skel.parents, roles, role_map.profile.rest_axes)
        # keep the profile's rest axes only where they pose this file's rig better than its zero pose
        if initial_misalignment(skel.names, skel.parents, skel.offsets, roles, cand) < \
                initial_misalignment(skel.names, skel.parents, skel.offsets, roles):
            init = cand
    mis = initial_misalignment(skel.names, skel.parents, skel.offsets, roles, init)
    if mis > NOT_A_TPOSE_DEG:
        notes.append(f"rest pose is {mis:.0f} degrees from a T-pose on average: its joint frames may "
                     f"not be a pose; if the result looks twisted, pass --rest-frame N (a frame "
                     f"where the performer stands)")
    rig = build_rig(name or (role_map.profile.name if role_map.profile else "source"), skel.names,
                    skel.parents, skel.offsets, roles, init, skel.end_sites, skel.channels,
                    role_map.profile.units if role_map.profile else "cm")
    return rig, notes


def source_rig(m: BvhMotion, source_profile=None, map_file=None,
               rest_frame: int | None = None) -> tuple[Rig, RoleMap, list[str]]:
    rm = resolve_map(m.skeleton, source_profile, map_file, where=m.path or "input")
    rest = None
    if rest_frame is not None:
        if not 0 <= rest_frame < m.num_frames:
            raise ValueError(f"{m.path}: --rest-frame {rest_frame} outside 0..{m.num_frames - 1}")
        rest = m.rotations[rest_frame]
    rig, notes = rig_from_skeleton(m.skeleton, rm, rest, Path(m.path).stem if m.path else "")
    return rig, rm, notes


def target_rig(to: str | os.PathLike) -> tuple[Rig, str]:
    """A profile name, or a BVH file whose own skeleton is the target. -> (rig, description)."""
    s = os.fspath(to)
    if s.lower().endswith(".bvh") or os.path.sep in s:
        m = read_bvh(s)
        rm = resolve_map(m.skeleton, where=s)
        rig, _ = rig_from_skeleton(m.skeleton, rm, name=Path(s).stem)
        return rig, f"{s} ({rm.source})"
    p = get_profile(s)
    return profile_rig(p.name), f"profile {p.name}: {p.description}"


def rig_skeleton(rig: Rig) -> BvhSkeleton:
    chans = rig.channels or ([["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"]]
                             + [["Zrotation", "Xrotation", "Yrotation"]] * (rig.num_joints - 1))
    if not any(c.endswith("position") for c in chans[0]):
        chans = [["Xposition", "Yposition", "Zposition"] + list(chans[0])] + list(chans[1:])
    return BvhSkeleton(list(rig.names), list(rig.parents), rig.offsets.copy(), [list(c) for c in chans],
                       {k: np.asarray(v, float).copy() for k, v in rig.end_sites.items()})


@dataclass
class RetargetResult:
    motion: BvhMotion
    plan: RetargetPlan
    role_map: RoleMap
    target: str
    notes: list[str]

    def summary(self) -> str:
        p = self.plan
        src_used = {p.src.names[j] for j in p.src_joint if j >= 0}
        folded = [n for n in p.src.names if n not in src_used]
        extra = [p.tgt.names[j] for j, s in enumerate(p.src_joint) if s < 0]
        lines = [
            f"source map: {self.role_map.source}",
            "  " + ", ".join(f"{r}={n}" for r, n in self.role_map.roles.items()),
            f"target: {self.target}",
            f"mapped roles: {len(p.mapped_roles())}; source joints folded into parents: "
            f"{', '.join(folded) or '(none)'}",
            f"target joints kept at the rest pose: {', '.join(extra) or '(none)'}",
            f"root scale {p.scale:.4g} (leg length {p.src.leg_length:.4g} -> {p.tgt.leg_length:.4g})",
        ]
        big = {r: d for r, d in p.src.corrections.items() if d > 1.0}
        if big:
            lines.append("source rest aligned to the T-pose: " + ", ".join(f"{r} {d:.1f} deg" for r, d in big.items()))
        return "\n".join(lines + [f"note: {n}" for n in self.notes])


def retarget_bvh(m: BvhMotion, to: str | os.PathLike, source_profile=None, map_file=None,
                 rest_frame: int | None = None, floor_y: float | None = 0.0) -> RetargetResult:
    """Retarget a parsed BVH onto a profile ('canonical', 'cmu31', 'mt19', 'vrm') or a BVH's rig.
    floor_y: ground the result's feet on this floor (`ground_feet`); None leaves the height as
    the root scale made it."""
    src, rm, notes = source_rig(m, source_profile, map_file, rest_frame)
    tgt, desc = target_rig(to)
    plan = make_plan(src, tgt)
    rot, root = plan.apply(m.rotations, m.positions)
    skel = rig_skeleton(tgt)
    pos = np.broadcast_to(tgt.offsets, (m.num_frames, tgt.num_joints, 3)).copy()
    pos[:, 0] = root
    out = BvhMotion(skel, rot, pos, m.frame_time, m.path)
    # the plan's ground term already keeps the source's lowest foot joint per frame; a foot
    # joint the source lacks (toes, kept at the rest pose) is not in it, and goes through the
    # floor whenever the foot pitches: then the whole clip is grounded on the floor instead
    undriven = [r for r in FOOT_ROLES if r in tgt.roles and plan.src_joint[tgt.roles[r]] < 0]
    if floor_y is not None and undriven:
        out, shift = ground_feet(out, tgt, floor_y)
        if abs(shift) >= 0.05:
            notes = notes + [f"feet grounded on the floor at y = {floor_y:g}: root moved {shift:+.1f} cm"]
    return RetargetResult(out, plan, rm, desc, notes)


FOOT_ROLES = ("Foot_L", "Toes_L", "Foot_R", "Toes_R")


def ground_feet(motion: BvhMotion, rig: Rig, floor_y: float = 0.0) -> tuple[BvhMotion, float]:
    """Ground a retargeted clip: the other rig's proportions and rest pose leave its feet under
    (or over) the floor, so the whole clip moves up or down (one constant: every plant and the
    timing stay as they were) until its soles stand on the floor. A sole is where a foot joint
    rests over the floor in the rig's reference T-pose (feet flat), and the clip's floor contact is the 5th percentile of its lowest sole
    per frame (single-frame dips ignored, as model/motion/contacts.py does). Returns the clip and
    the shift (cm)."""
    from umsd_live.model.motion.fk import bvh_positions

    feet = [rig.roles[r] for r in FOOT_ROLES if r in rig.roles]
    if not feet or motion.num_frames == 0:
        return motion, 0.0
    # (F,) over the floor in the T-pose: its root offset is the Hips' height over the ground (the
    # BVH rest convention of the data and the profiles); a rig whose rest pose reaches below
    # y = 0 does not follow it, and its lowest foot joint is taken to be on the floor
    ref = rig.ref_pos[:, 1]
    above = ref[feet] if ref.min() > -1.0 else ref[feet] - ref[feet].min()
    P = bvh_positions(motion).numpy()[:, feet]  # (T, F, 3)
    sole = (P[..., 1] - above).min(1)  # (T,)
    shift = float(floor_y - np.percentile(sole, 5))
    pos = motion.positions.copy()
    pos[:, 0, 1] += shift
    return BvhMotion(motion.skeleton, motion.rotations, pos, motion.frame_time, motion.path), shift


def plan_to_canonical(skel: BvhSkeleton, source_profile=None, map_file=None,
                      rest_pose: np.ndarray | None = None, where: str = "") -> RetargetPlan:
    """The frame-independent part of retargeting a rig to the canonical skeleton (build once
    per live source; `plan.apply(rot, trans)` per chunk of frames)."""
    rm = resolve_map(skel, source_profile, map_file, where=where or "source")
    src, _ = rig_from_skeleton(skel, rm, rest_pose)
    return make_plan(src, profile_rig("canonical"))


def any_to_canonical(bvh_motion: BvhMotion) -> Motion:
    """Any BVH -> canonical clip: the Bandai rig directly (exact, no plan to build), every other
    humanoid rig through `retarget_to_canonical`. Raises SkeletonError (MappingError) naming
    the joints that could not be placed."""
    from umsd_live.model.motion.skeleton import SkeletonError, canonical_from_bvh

    try:
        return canonical_from_bvh(bvh_motion)
    except SkeletonError:
        return retarget_to_canonical(bvh_motion)


def retarget_to_canonical(bvh_motion: BvhMotion, source_profile=None, map_file=None) -> Motion:
    """Any humanoid BVH -> a clip on the canonical skeleton (Hips rotation = world, cm)."""
    plan = plan_to_canonical(bvh_motion.skeleton, source_profile, map_file, where=bvh_motion.path)
    rot, root = plan.apply(bvh_motion.rotations, bvh_motion.positions)
    return Motion(rot, root, bvh_motion.fps, bvh_motion.path)
