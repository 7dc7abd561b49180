"""Retargeting between humanoid rigs: any BVH in (CMU, 19-joint captures, mocap suits, Bandai),
VRM / Unity HumanBodyBones out, all through the canonical 21-joint skeleton.

profiles.py  named rigs and the T-pose reference      guess.py  role maps: profiles, guesser, map files
align.py     rest-pose alignment + the retarget map   api.py    BVH-level calls, streaming plan
vrm.py       canonical <-> VRM/Unity (VMC) poses      plot.py   side-by-side PNG
cli.py       `umsd retarget IN.bvh --to PROFILE --out OUT.bvh`
"""
from .align import RetargetPlan, Rig, build_rig, make_plan, rig_from_profile, rig_positions
from .api import (RetargetResult, any_to_canonical, plan_to_canonical, profile_rig, retarget_bvh, retarget_to_canonical,
                  rig_from_skeleton, target_rig)
from .guess import MappingError, RoleMap, guess_roles, load_map_file, resolve_map
from .profiles import Profile, get_profile, profile_names
from .vrm import VrmPose, canonical_to_vrm, vrm_positions, vrm_rest_offsets, vrm_to_canonical

__all__ = [
    "RetargetPlan", "Rig", "build_rig", "make_plan", "rig_from_profile", "rig_positions",
    "RetargetResult", "any_to_canonical", "plan_to_canonical", "profile_rig", "retarget_bvh", "retarget_to_canonical",
    "rig_from_skeleton", "target_rig", "MappingError", "RoleMap", "guess_roles", "load_map_file",
    "resolve_map", "Profile", "get_profile", "profile_names", "VrmPose", "canonical_to_vrm",
    "vrm_positions", "vrm_rest_offsets", "vrm_to_canonical",
]
