"""Canonical <-> VRM / Unity HumanBodyBones poses, the form VMC carries.

A VRM avatar's rest is its T-pose with identity local rotations (profiles "vrm"). The
canonical rig's joint frames are not (see profiles.BANDAI_REST_AXES), so its rotations are
re-expressed against the T-pose reference R (align.Rig.ref_world, per joint):

    G_vrm[j] = G_can[j] R[j]^-1    =>    L_vrm[j] = R[parent] L_can[j] R[j]^-1,  L_vrm[Hips] = L_can[Hips] R[Hips]^-1

a per-joint sandwich, so no forward kinematics runs per frame (the general path in align.py
is its reference twin, compared in tests/test_retarget_vrm.py).

Coordinates. The canonical world is right-handed, Y up, facing +Z with the character's left at
+X (glTF's convention). Unity is left-handed, Y up, and a humanoid avatar there faces +Z with
its left at -X. DESIGN.md section 5 says "flip Z of positions, negate x and y of quaternions";
that is a valid change of handedness, but alone it gives an avatar facing -Z whose left is at
+X, and receivers apply our local rotations to their own +Z-facing avatar: every rotation not
about Y then comes out mirrored (a left arm raised sideways goes down). So the canonical scene
is first turned half about Y (the character now faces -Z, left at -X; Hips-relative
rotations conjugated by that turn), then the Z flip of DESIGN.md is applied. Composed, that is
a flip of X, the same conversion UnityGLTF / UniVRM 1.0 use for glTF:

    p_unity = (-x, y, z)          q_unity (w, x, y, z) = (w, x, -y, -z)

Units: canonical cm, Unity metres. Quaternions here, VrmPose's included, are in the project's
(w, x, y, z) order (model/motion/quat.py) in either frame; Unity's (x, y, z, w) is the VMC
wire's order, reached only in adapters/vmc_codec.py (`from_wire` / `to_wire`).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import torch

from umsd_live.model.motion.fk import forward_kinematics
from umsd_live.model.motion.quat import quat_conj, quat_continuous, quat_mul, quat_normalize
from umsd_live.model.motion.skeleton import JOINTS, NUM_JOINTS, PARENTS, UNITY_NAMES

from .align import Rig, build_rig
from .api import profile_rig

CM_PER_M = 100.0
_PAR = torch.tensor([max(p, 0) for p in PARENTS])
_FLIP = np.array([-1.0, 1.0, 1.0])


@dataclass
class VrmPose:
    """rot (N, 21, 4) float32 Unity local rotations (w, x, y, z), UNITY_NAMES order;
    root_pos (N, 3) float32 Hips world position (m, Unity); rest_offsets (21, 3) float32 local
    bone positions (m, Unity: what /VMC/Ext/Bone/Pos carries; Hips' is its rest height)."""

    rot: np.ndarray
    root_pos: np.ndarray
    rest_offsets: np.ndarray

    @property
    def num_frames(self) -> int:
        return self.rot.shape[0]


# ---------------------------------------------------------------- coordinate changes


def rh_to_unity_pos(p_cm: np.ndarray) -> np.ndarray:
    """Right-handed cm (..., 3) -> Unity m."""
    return np.asarray(p_cm, np.float64) * _FLIP / CM_PER_M


def unity_to_rh_pos(p_m: np.ndarray) -> np.ndarray:
    """Unity m (..., 3) -> right-handed cm."""
    return np.asarray(p_m, np.float64) * _FLIP * CM_PER_M


_QFLIP = np.array([1.0, 1.0, -1.0, -1.0])  # (w, x, y, z): the X flip negates y and z


def rh_to_unity_quat(q: np.ndarray) -> np.ndarray:
    """Right-handed (..., 4) -> Unity, both (w, x, y, z)."""
    return np.asarray(q, np.float64) * _QFLIP


def unity_to_rh_quat(q: np.ndarray) -> np.ndarray:
    """Unity (..., 4) -> right-handed, both (w, x, y, z) (the flip is its own inverse)."""
    return np.asarray(q, np.float64) * _QFLIP


# ---------------------------------------------------------------- rigs


def _vrm_rig() -> Rig:
    return profile_rig("vrm")


def _can_rig() -> Rig:
    return profile_rig("canonical")


@functools.lru_cache(maxsize=None)
def _default_offsets_m() -> np.ndarray:
    return rh_to_unity_pos(_vrm_rig().offsets).astype(np.float32)


def vrm_rest_offsets() -> np.ndarray:
    """(21, 3) float32 rest offsets in metres, Unity coordinates (the VRM T-pose of the
    canonical bone lengths; Hips' is its rest height above the ground)."""
    return _default_offsets_m().copy()


def _input_rig(rest_offsets_m: np.ndarray) -> Rig:
    """The T-pose reference of the avatar a VMC sender describes by its rest offsets.

    Built once per distinct skeleton, not per frame (a build costs ~70 ms, a frame ~0.7 ms;
    a performer sends the same float32 offsets every frame, so the exact bytes are the key)."""
    off = np.asarray(rest_offsets_m, np.float64)
    if off.shape != (NUM_JOINTS, 3):
        raise ValueError(f"rest_offsets must be ({NUM_JOINTS}, 3), got {off.shape}")
    if np.allclose(off, _default_offsets_m(), atol=1e-6):
        return _vrm_rig()
    return _input_rig_cached(off.tobytes())


@functools.lru_cache(maxsize=16)
def _input_rig_cached(key: bytes) -> Rig:
    off = np.frombuffer(key, np.float64).reshape(NUM_JOINTS, 3)
    return build_rig("vrm-input", list(UNITY_NAMES), list(PARENTS), unity_to_rh_pos(off),
                     {r: j for j, r in enumerate(JOINTS)})


def _t(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=np.float64))


def _check(rot: np.ndarray, root_pos: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    rot, root_pos = np.asarray(rot), np.asarray(root_pos)
    if rot.ndim != 3 or rot.shape[1:] != (NUM_JOINTS, 4):
        raise ValueError(f"rot must be (N, {NUM_JOINTS}, 4), got {rot.shape}")
    if root_pos.shape != (rot.shape[0], 3):
        raise ValueError(f"root_pos must be ({rot.shape[0]}, 3), got {root_pos.shape}")
    return quat_normalize(_t(rot)), _t(root_pos)


def _sandwich(rot: torch.Tensor, left: torch.Tensor, right: torch.Tensor) -> torch.Tensor:
    """left[j] rot[:, j] right[j] per joint. rot (N, J, 4), left / right (J, 4)."""
    return quat_mul(quat_mul(left.expand_as(rot), rot), right.expand_as(rot))


# ---------------------------------------------------------------- public API


def canonical_to_vrm(rot: np.ndarray, root_pos: np.ndarray) -> VrmPose:
    """Canonical local rotations (N, 21, 4) (w, x, y, z; Hips' = world) and Hips positions
    (N, 3) cm -> a VRM T-pose avatar's Unity local rotations, Hips position (m) and rest offsets."""
    q, p = _check(rot, root_pos)
    can, vrm = _can_rig(), _vrm_rig()
    R = _t(can.ref_world)  # (J, 4); the VRM rig's own reference is the identity
    left = R[_PAR].clone()
    left[0] = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=left.dtype)
    local = quat_continuous(_sandwich(q, left, quat_conj(R)), dim=0)  # (N, J, 4) right-handed
    hips = p.numpy() * (vrm.leg_length / can.leg_length)
    return VrmPose(rh_to_unity_quat(local.numpy()).astype(np.float32),
                   rh_to_unity_pos(hips).astype(np.float32), vrm_rest_offsets())


def vrm_to_canonical(pose: VrmPose) -> tuple[np.ndarray, np.ndarray]:
    """A VRM/Unity pose (e.g. VMC input from a mocap app) -> canonical local rotations
    (N, 21, 4) float32 (w, x, y, z; Hips' = world) and Hips positions (N, 3) cm float32.

    The sender's rest offsets say where its bones point in its T-pose and how long its legs
    are: bones off the T-pose directions are aligned (align.py), root motion is scaled by the
    leg-length ratio. Exact inverse of canonical_to_vrm for its own output."""
    _check(pose.rot, pose.root_pos)
    q, p = _check(unity_to_rh_quat(pose.rot), unity_to_rh_pos(pose.root_pos))
    can, src = _can_rig(), _input_rig(pose.rest_offsets)
    Rc, Rv = _t(can.ref_world), _t(src.ref_world)
    # G_can = G_vrm Rv^-1 Rc  =>  L_can[j] = (Rc[p]^-1 Rv[p]) L_vrm[j] (Rv[j]^-1 Rc[j])
    left = quat_mul(quat_conj(Rc[_PAR]), Rv[_PAR])
    left[0] = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=left.dtype)
    local = quat_continuous(_sandwich(q, left, quat_mul(quat_conj(Rv), Rc)), dim=0)
    hips = p.numpy() * (can.leg_length / src.leg_length)
    return local.numpy().astype(np.float32), hips.astype(np.float32)


def viewer_rig() -> dict:
    """What the browser viewer needs to pose a VRM avatar as canonical_to_vrm does
    (web_viewer/vrm_view.js, sent in the WebSocket's skeleton message): the canonical rig's
    T-pose reference R (J*4, w x y z) and the root scale. In glTF's right-handed frame (a VRM 1.0
    avatar faces +Z), L[j] = R[parent] L_can[j] R[j]^-1 and L[Hips] = L_can[Hips] R[Hips]^-1: the
    same rotations as canonical_to_vrm before its change to Unity axes."""
    can, vrm = _can_rig(), _vrm_rig()
    return {"ref": np.round(np.asarray(can.ref_world, np.float64), 7).reshape(-1).tolist(),
            "hips_scale": float(vrm.leg_length / can.leg_length)}


def vrm_positions(pose: VrmPose) -> np.ndarray:
    """World joint positions (N, 21, 3) in Unity metres, by forward kinematics from the rest
    offsets and the local rotations (how a receiver poses its avatar)."""
    return forward_kinematics(_t(pose.rot), _t(pose.rest_offsets), PARENTS, _t(pose.root_pos))[0].numpy()
