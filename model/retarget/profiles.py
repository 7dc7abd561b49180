"""Named humanoid profiles: joint names, hierarchy, rest offsets and the role each joint plays.

A *role* is one of the 21 canonical joint names (model.motion.skeleton.JOINTS). Retargeting
matches roles, never names, so every rig in and out of the model is described by:

  names / parents / offsets / channels   its hierarchy, as a BVH would write it;
  roles                                  canonical role -> the joint's own name;
  rest_axes                              only for rigs whose zero pose is *not* a T-pose: per
                                         role, where the joint's local X, Y, Z axes point in
                                         the T-pose reference (world, right-handed, Y up,
                                         facing +Z, the character's left at +X).

The T-pose reference every rig is aligned to (model.retarget.align) is a standing T-pose:
spine, neck and head up (+Y), arms out along +-X (left at +X), legs down (-Y), feet forward
(+Z) and *flat on the ground*. A foot is flat in its rig's rest, whatever its bone's pitch
(a real VRM avatar's Foot -> Toes bone points forward and down to the ball of the foot; the
CMU one 10 degrees down, the 19-joint ankle-to-tip 16): feet keep their rest frame, turned
only with the body's heading, so a flat source foot lands flat on the target and an avatar
standing still does not point its toes. Rigs with an identity T-pose rest (CMU, the 19-joint
captures, VRM/Unity) need no `rest_axes`; alignment only straightens what their offsets say
is off (the CMU legs are splayed by 20 degrees).

The canonical (Bandai) rig is different: its bones all lie along local +-X, so the zero pose is
a heap of bones, and its joint frames carry large rest rotations (frame 0 of any Bandai file
has the Hips at about 90 degrees about Z). Its `rest_axes` below were read off standing frames
of the Bandai data (dataset-1 bow, dataset-2 walk: every joint frame within about 15 degrees of
these signed permutations, the upper-arm twist within 30) and are checked against the data in
tests/test_retarget_profiles.py. They put the twist where the data has it (the Spine, not the
Chest, carries the 90 degree turn from the Hips' frame), so a VRM avatar's spine is not wrung.
Feet and toes are pitched down as they stand flat in the data: over the first (standing) frames
of 38 bow / guide / raise-up clips the Foot -> Toes bone points 39.6 degrees (sd 2.3) below the
horizontal and the Toes frame's X axis 22.9 (sd 1.5).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from umsd_live.model.motion.skeleton import JOINTS, OFFSETS, PARENTS, UNITY_NAMES

ROLES: list[str] = list(JOINTS)
ROLE_PARENT: dict[str, str | None] = {r: (JOINTS[p] if p >= 0 else None) for r, p in zip(JOINTS, PARENTS)}

_X, _Y, _Z = np.eye(3)
# T-pose direction of each role's bone (joint -> next joint along its chain)
STANDARD_DIR: dict[str, np.ndarray] = {
    "Hips": _Y, "Spine": _Y, "Chest": _Y, "Neck": _Y, "Head": _Y,
    "Shoulder_L": _X, "UpperArm_L": _X, "LowerArm_L": _X, "Hand_L": _X,
    "Shoulder_R": -_X, "UpperArm_R": -_X, "LowerArm_R": -_X, "Hand_R": -_X,
    "UpperLeg_L": -_Y, "LowerLeg_L": -_Y, "Foot_L": _Z, "Toes_L": _Z,
    "UpperLeg_R": -_Y, "LowerLeg_R": -_Y, "Foot_R": _Z, "Toes_R": _Z,
}
# the joints further down each role's chain, nearest first: the bone of a role ends at the
# first of them that is mapped and not at the same place
CHAIN_NEXT: dict[str, list[str]] = {
    "Hips": ["Spine", "Chest", "Neck", "Head"], "Spine": ["Chest", "Neck", "Head"],
    "Chest": ["Neck", "Head"], "Neck": ["Head"], "Head": [],
}
for _s in ("L", "R"):
    CHAIN_NEXT.update({
        f"Shoulder_{_s}": [f"UpperArm_{_s}", f"LowerArm_{_s}", f"Hand_{_s}"],
        f"UpperArm_{_s}": [f"LowerArm_{_s}", f"Hand_{_s}"], f"LowerArm_{_s}": [f"Hand_{_s}"],
        f"Hand_{_s}": [],
        f"UpperLeg_{_s}": [f"LowerLeg_{_s}", f"Foot_{_s}", f"Toes_{_s}"],
        f"LowerLeg_{_s}": [f"Foot_{_s}", f"Toes_{_s}"], f"Foot_{_s}": [f"Toes_{_s}"], f"Toes_{_s}": [],
    })
# feet keep their rest frame (flat on the ground) instead of being aimed at STANDARD_DIR
FLAT_ROLES = {"Foot_L", "Foot_R", "Toes_L", "Toes_R"}
# leaf roles whose End Site may give the bone direction
END_SITE_ROLES = {"Head", "Foot_L", "Foot_R", "Toes_L", "Toes_R"}
# A wrist End Site is often a stub pointing anywhere, so a hand uses its own only when it is a
# hand's length (at least HAND_END_MIN of the forearm) on a wrist without fingers. mt19's is
# (14.7 cm on a 23.3 cm forearm): it points down in the rig's zero pose, and along the forearm
# (within 10-18 deg) in its captures, so a zero pose taken as the hand's rest bent every
# retargeted hand by about 85 deg at the wrist.
HAND_ROLES = {"Hand_L", "Hand_R"}
HAND_END_MIN = 0.3
# joints with several limbs: the left-minus-right vector of a limb pair fixes the twist
SECONDARY: dict[str, list[tuple[str, str]]] = {
    "Hips": [("UpperLeg_L", "UpperLeg_R")],
    "Chest": [("UpperArm_L", "UpperArm_R"), ("Shoulder_L", "Shoulder_R"), ("Hand_L", "Hand_R")],
}
# without these a pose cannot be placed on the canonical skeleton; the rest (Spine, Chest,
# Neck, Shoulders, Toes) fold into their parents or keep the rest pose when missing
REQUIRED: list[str] = [
    "Hips", "Head", "UpperArm_L", "LowerArm_L", "Hand_L", "UpperArm_R", "LowerArm_R", "Hand_R",
    "UpperLeg_L", "LowerLeg_L", "Foot_L", "UpperLeg_R", "LowerLeg_R", "Foot_R",
]
UNITY_TO_ROLE = dict(zip(UNITY_NAMES, JOINTS))


def role_name(key: str) -> str | None:
    """A canonical role from a canonical or Unity HumanBodyBones name (None if neither)."""
    if key in STANDARD_DIR:
        return key
    return UNITY_TO_ROLE.get(key)


@dataclass
class Profile:
    name: str
    description: str
    names: list[str]
    parents: list[int]
    offsets: np.ndarray  # (J, 3) rest offsets, the rig's own units
    channels: list[list[str]]
    roles: dict[str, str]  # role -> joint name
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)
    rest_axes: dict[str, np.ndarray] | None = None  # role -> (3, 3) T-pose world frame (columns = local axes)
    units: str = "cm"

    @property
    def num_joints(self) -> int:
        return len(self.names)


def _axes(x: str, y: str, z: str) -> np.ndarray:
    """Rotation matrix whose columns are the world directions of local X, Y, Z ("+Y", "-X", ...)."""
    cols = []
    for a in (x, y, z):
        v = np.zeros(3)
        v["XYZ".index(a[1])] = 1.0 if a[0] == "+" else -1.0
        cols.append(v)
    m = np.stack(cols, 1)
    assert abs(np.linalg.det(m) - 1.0) < 1e-9, (x, y, z)
    return m


_SPINE = _axes("+Y", "+Z", "+X")
_ARM_L = _axes("+X", "+Y", "+Z")
_ARM_R = _axes("+X", "-Y", "-Z")  # bones along local -X
_LEG_L = _axes("-Y", "+X", "+Z")
_LEG_R = _axes("+Y", "+X", "-Z")  # bones along local -X
def _pitch_down(deg: float) -> np.ndarray:
    """Rotation about +X turning +Z (forward) down by `deg`."""
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


BANDAI_FOOT_PITCH_DEG = 39.6  # flat foot: Foot -> Toes below the horizontal (standing frames)
BANDAI_TOES_PITCH_DEG = 22.9  # flat foot: the Toes frame's X axis below the horizontal
_FOOT_L = _pitch_down(BANDAI_FOOT_PITCH_DEG) @ _axes("+Z", "+X", "+Y")
_FOOT_R = _pitch_down(BANDAI_FOOT_PITCH_DEG) @ _axes("-Z", "+X", "-Y")
_TOES_L = _pitch_down(BANDAI_TOES_PITCH_DEG) @ _axes("+Z", "+X", "+Y")
_TOES_R = _pitch_down(BANDAI_TOES_PITCH_DEG) @ _axes("-Z", "+X", "-Y")
BANDAI_REST_AXES: dict[str, np.ndarray] = {
    "Hips": _axes("+Y", "-X", "+Z"),
    "Spine": _SPINE, "Chest": _SPINE, "Neck": _SPINE, "Head": _SPINE,
    "Shoulder_L": _ARM_L, "UpperArm_L": _ARM_L, "LowerArm_L": _ARM_L, "Hand_L": _ARM_L,
    "Shoulder_R": _ARM_R, "UpperArm_R": _ARM_R, "LowerArm_R": _ARM_R, "Hand_R": _ARM_R,
    "UpperLeg_L": _LEG_L, "LowerLeg_L": _LEG_L, "Foot_L": _FOOT_L, "Toes_L": _TOES_L,
    "UpperLeg_R": _LEG_R, "LowerLeg_R": _LEG_R, "Foot_R": _FOOT_R, "Toes_R": _TOES_R,
}

_ZXY = ["Zrotation", "Xrotation", "Yrotation"]
_ZYX = ["Zrotation", "Yrotation", "Xrotation"]
_POS = ["Xposition", "Yposition", "Zposition"]


def _canonical() -> Profile:
    chans = [_POS + _ZXY] + [list(_ZXY) for _ in JOINTS[1:]]
    ends = {JOINTS.index(n): np.zeros(3) for n in ("Head", "Hand_L", "Hand_R", "Toes_L", "Toes_R")}
    return Profile("canonical", "the model's 21-joint Bandai Namco rig (Hips down), cm",
                   list(JOINTS), list(PARENTS), OFFSETS.copy(), chans, {r: r for r in JOINTS},
                   ends, dict(BANDAI_REST_AXES))


# DeepMotionEditing style_transfer/global_info/rest.bvh (../shared/data/other-skeletons/cmu31_rest.bvh)
CMU31_NAMES = [
    "Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RHipJoint",
    "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase", "LowerBack", "Spine", "Spine1", "Neck",
    "Neck1", "Head", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftFingerBase",
    "LeftHandIndex1", "LThumb", "RightShoulder", "RightArm", "RightForeArm", "RightHand",
    "RightFingerBase", "RightHandIndex1", "RThumb",
]
CMU31_PARENTS = [-1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11, 12, 13, 14, 15, 13, 17, 18, 19, 20, 21,
                 20, 13, 24, 25, 26, 27, 28, 27]
CMU31_OFFSETS = np.array([
    [0, 0, 0], [0, 0, 0], [1.36306, -1.79463, 0.83929], [2.44811, -6.72613, 0],
    [2.5622, -7.03959, 0], [0.15764, -0.43311, 2.32255], [0, 0, 0], [-1.30552, -1.79463, 0.83929],
    [-2.54253, -6.98555, 0], [-2.56826, -7.05623, 0], [-0.16473, -0.45259, 2.36315], [0, 0, 0],
    [0.02827, 2.03559, -0.19338], [0.05672, 2.04885, -0.04275], [0, 0, 0],
    [-0.05417, 1.74624, 0.17202], [0.10407, 1.76136, -0.12397], [0, 0, 0],
    [3.36241, 1.20089, -0.31121], [4.983, 0, 0], [3.48356, 0, 0], [0, 0, 0], [0.71526, 0, 0],
    [0, 0, 0], [0, 0, 0], [-3.1366, 1.37405, -0.40465], [-5.2419, 0, 0], [-3.44417, 0, 0],
    [0, 0, 0], [-0.62253, 0, 0], [0, 0, 0],
], dtype=np.float64)
CMU31_ROLES = {
    "Hips": "Hips", "Spine": "Spine", "Chest": "Spine1", "Neck": "Neck", "Head": "Head",
    "Shoulder_L": "LeftShoulder", "UpperArm_L": "LeftArm", "LowerArm_L": "LeftForeArm",
    "Hand_L": "LeftHand", "Shoulder_R": "RightShoulder", "UpperArm_R": "RightArm",
    "LowerArm_R": "RightForeArm", "Hand_R": "RightHand", "UpperLeg_L": "LeftUpLeg",
    "LowerLeg_L": "LeftLeg", "Foot_L": "LeftFoot", "Toes_L": "LeftToeBase",
    "UpperLeg_R": "RightUpLeg", "LowerLeg_R": "RightLeg", "Foot_R": "RightFoot",
    "Toes_R": "RightToeBase",
}


def _cmu31() -> Profile:
    chans = [_POS + _ZYX] + [list(_ZYX) for _ in CMU31_NAMES[1:]]
    ends = {CMU31_NAMES.index(n): np.zeros(3) for n in
            ("LeftToeBase", "RightToeBase", "Head", "LeftHandIndex1", "LThumb", "RightHandIndex1", "RThumb")}
    return Profile("cmu31", "31-joint CMU rig (DeepMotionEditing rest.bvh), identity T-pose rest, CMU units",
                   list(CMU31_NAMES), list(CMU31_PARENTS), CMU31_OFFSETS.copy(), chans,
                   dict(CMU31_ROLES), ends, None, "cmu")


# sergioisidoro/MultimodalTranslation walk files (../shared/data/other-skeletons/mt19_walk_*.bvh)
MT19_NAMES = [
    "Hips", "Ab", "Chest", "Neck", "Head", "LeftCollar", "LeftShoulder", "LeftElbow", "LeftWrist",
    "RightCollar", "RightShoulder", "RightElbow", "RightWrist", "LeftHip", "LeftKnee", "LeftAnkle",
    "RightHip", "RightKnee", "RightAnkle",
]
MT19_PARENTS = [-1, 0, 1, 2, 3, 2, 5, 6, 7, 2, 9, 10, 11, 0, 13, 14, 0, 16, 17]
MT19_OFFSETS = np.array([
    [0, 0, 0], [0, 8.0846, 0], [0, 25.0068, 0], [0, 25.0068, 0], [0, 10.7556, 0], [0, 25.0068, 0],
    [19.5556, 0, 0], [27.1828, 0, 0], [23.3157, 0, 0], [0, 25.0068, 0], [-19.5556, 0, 0],
    [-27.1828, 0, 0], [-23.3157, 0, 0], [11.7333, 0, 0], [0, -40.8688, 0], [0, -44.4337, 0],
    [-11.7333, 0, 0], [0, -40.8688, 0], [0, -44.4337, 0],
], dtype=np.float64)
MT19_ROLES = {
    "Hips": "Hips", "Spine": "Ab", "Chest": "Chest", "Neck": "Neck", "Head": "Head",
    "Shoulder_L": "LeftCollar", "UpperArm_L": "LeftShoulder", "LowerArm_L": "LeftElbow",
    "Hand_L": "LeftWrist", "Shoulder_R": "RightCollar", "UpperArm_R": "RightShoulder",
    "LowerArm_R": "RightElbow", "Hand_R": "RightWrist", "UpperLeg_L": "LeftHip",
    "LowerLeg_L": "LeftKnee", "Foot_L": "LeftAnkle", "UpperLeg_R": "RightHip",
    "LowerLeg_R": "RightKnee", "Foot_R": "RightAnkle",
}


def _mt19() -> Profile:
    chans = [_POS + _ZXY] + [list(_ZXY) for _ in MT19_NAMES[1:]]
    ends = {4: np.array([0, 16.6222, 0]), 8: np.array([0, -14.6667, 0]), 12: np.array([0, -14.6667, 0]),
            15: np.array([0, -4.8889, 16.6222]), 18: np.array([0, -4.8889, 16.6222])}
    return Profile("mt19", "19-joint capture rig (MultimodalTranslation walks), no toes, identity T-pose rest, cm",
                   list(MT19_NAMES), list(MT19_PARENTS), MT19_OFFSETS.copy(), chans, dict(MT19_ROLES), ends)


def _vrm() -> Profile:
    """Unity HumanBodyBones in the VRM T-pose: identity rest, bones exactly along the T-pose
    directions (feet forward and down to the ball, flat on the ground, as the canonical rig
    stands), the canonical bone lengths (cm, right-handed here; model.retarget.vrm gives the
    Unity-coordinate metres VMC wants)."""
    from .align import rig_from_profile  # the offsets come from aligning the canonical rig

    can = rig_from_profile(get_profile("canonical"))
    off = np.zeros_like(can.ref_pos)
    off[1:] = can.ref_pos[1:] - can.ref_pos[np.array(PARENTS[1:])]
    off[0] = [0.0, OFFSETS[0, 1], 0.0]  # Hips' rest height, centred
    off[np.abs(off) < 1e-9] = 0.0
    chans = [_POS + _ZXY] + [list(_ZXY) for _ in UNITY_NAMES[1:]]
    ends = {JOINTS.index(n): np.zeros(3) for n in ("Head", "Hand_L", "Hand_R", "Toes_L", "Toes_R")}
    return Profile("vrm", "Unity HumanBodyBones / VRM T-pose (identity rest), canonical bone lengths, cm",
                   list(UNITY_NAMES), list(PARENTS), off, chans, dict(zip(JOINTS, UNITY_NAMES)), ends)


_BUILDERS = {"canonical": _canonical, "cmu31": _cmu31, "mt19": _mt19, "vrm": _vrm}
ALIASES = {"bandai": "canonical", "cmu": "cmu31", "unity": "vrm", "humanoid": "vrm"}


def profile_names() -> list[str]:
    return list(_BUILDERS)


@functools.lru_cache(maxsize=None)
def _build(name: str) -> Profile:
    return _BUILDERS[name]()


def get_profile(name: str) -> Profile:
    """A profile by name (canonical, cmu31, mt19, vrm; aliases bandai, cmu, unity)."""
    key = ALIASES.get(name.lower(), name.lower())
    if key not in _BUILDERS:
        raise KeyError(f"unknown profile {name!r}; known: {', '.join(profile_names())} "
                       f"(aliases {', '.join(f'{a}={b}' for a, b in ALIASES.items())})")
    return _build(key)
