"""Rest-pose alignment and the retargeting map between two rigs.

Each rig is first posed in one shared *T-pose reference* (profiles.STANDARD_DIR): starting
from its zero pose (or its profile's rest axes, or a chosen frame), every role's bone, read
off the offsets, is swung onto its T-pose direction, parents first; the Hips and Chest also
turn about the vertical so that their left-minus-right limb pair points to +X. Feet and toes
instead keep their starting world frame (flat on the ground), turned only by the Hips' change
of heading. That gives per joint a reference world rotation R (J, 4) and reference positions.

Retargeting then carries each mapped joint's world rotation *relative to the reference*:

    G_t[j] = G_s[src(j)] * R_s[src(j)]^-1 * R_t[j]                      (1)

so a source bone that sits at its reference maps to a target bone at its reference, and
every mapped bone points where the source's points, whatever the rigs' local axes, rest
frames or bone lengths. Joints the source has and the target lacks fold into their parent:
(1) reads world rotations, so their rotation is carried by the next mapped joint, and a
swing per frame (2) turns each target bone onto the source's actual bone direction when an
unmapped source joint bends the chain in between. Joints the target has in addition keep
their reference pose relative to their parent (the identity for an identity-rest rig).
Root motion is scaled by the ratio of leg lengths (Hips to ankle, T-pose), so strides and
hip height fit the target; where proportions differ (a longer pelvis, shorter shins), a bent
knee lowers the two rigs' hips by different amounts, so each frame the root is also shifted
vertically by the difference of the lowest foot/toe joint (3), a no-op for rigs of the same
proportions (and exactly undone on the way back).

    G_t[j] <- swing(G_t[j] R_t[j]^-1 d_t[j] -> x_s[child] - x_s[src(j)]) * G_t[j]     (2)
    y_root <- y_root + k min_feet y_s - min_feet y_t        (k = leg length ratio)       (3)

Shapes: T frames, J joints; quaternions (w, x, y, z) float64 torch inside, numpy outside.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from umsd_live.model.motion.fk import forward_kinematics
from umsd_live.model.motion.quat import (matrix_to_quat, quat_conj, quat_continuous, quat_mul,
                               quat_normalize, quat_rotate, quat_yaw)

from .profiles import (CHAIN_NEXT, END_SITE_ROLES, FLAT_ROLES, HAND_END_MIN, HAND_ROLES, ROLES, SECONDARY,
                       STANDARD_DIR, Profile)

_T = torch.float64
FOOT_ROLES = ("Foot_L", "Toes_L", "Foot_R", "Toes_R")


def _q(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=np.float64))


def swing(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Shortest rotation taking direction a to direction b. a, b (..., 3) -> (..., 4)."""
    a = a / a.norm(dim=-1, keepdim=True).clamp_min(1e-300)
    b = b / b.norm(dim=-1, keepdim=True).clamp_min(1e-300)
    w = 1.0 + (a * b).sum(-1, keepdim=True)
    xyz = torch.cross(a, b, dim=-1)
    # opposite directions: turn half about any axis perpendicular to a
    anti = w[..., 0] < 1e-12
    if bool(anti.any()):
        alt = torch.cross(a, torch.tensor([1.0, 0.0, 0.0], dtype=a.dtype).expand_as(a), dim=-1)
        alt2 = torch.cross(a, torch.tensor([0.0, 1.0, 0.0], dtype=a.dtype).expand_as(a), dim=-1)
        alt = torch.where(alt.norm(dim=-1, keepdim=True) < 1e-6, alt2, alt)
        xyz = torch.where(anti[..., None], alt / alt.norm(dim=-1, keepdim=True), xyz)
        w = torch.where(anti[..., None], torch.zeros_like(w), w)
    return quat_normalize(torch.cat((w, xyz), -1))


def _frame(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """Orthonormal frame (3, 3) with columns primary, secondary (made perpendicular), their cross."""
    p = primary / np.linalg.norm(primary)
    s = secondary - (secondary @ p) * p
    s = s / np.linalg.norm(s)
    return np.stack((p, s, np.cross(p, s)), 1)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


@dataclass
class Rig:
    """A skeleton with its roles and its T-pose reference.

    offsets (J, 3) rest translations; roles: role -> joint index; ref_local / ref_world (J, 4)
    the reference pose's local / world rotations; ref_pos (J, 3) its joint positions (root at
    offsets[0]); leg_length: Hips above the ankles in the reference.
    """

    name: str
    names: list[str]
    parents: list[int]
    offsets: np.ndarray
    roles: dict[str, int]
    ref_local: np.ndarray
    ref_world: np.ndarray
    ref_pos: np.ndarray
    leg_length: float
    channels: list[list[str]] | None = None
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)
    units: str = "cm"
    corrections: dict[str, float] = field(default_factory=dict)  # role -> degrees swung in alignment

    @property
    def num_joints(self) -> int:
        return len(self.names)

    def role_of(self) -> dict[int, str]:
        return {j: r for r, j in self.roles.items()}

    def bone_end(self, role: str, pos: np.ndarray, world: np.ndarray | None = None,
                 eps: float = 0.0) -> np.ndarray | None:
        """Where `role`'s bone ends in a pose with joint positions pos (J, 3): the next mapped
        joint down its chain, else the chain's next joints, else (leaf roles) its End Site."""
        j = self.roles[role]
        for nxt in CHAIN_NEXT[role]:
            k = self.roles.get(nxt)
            if k is not None and np.linalg.norm(pos[k] - pos[j]) > eps:
                return pos[k]
        if any(n in self.roles for n in CHAIN_NEXT[role]):
            return None
        c = j
        kids = _children(self.parents)
        depth = _subtree_depth(self.parents)
        while kids[c]:
            c = max(kids[c], key=lambda k: depth[k])
            if np.linalg.norm(pos[c] - pos[j]) > eps:
                return pos[c]
        end = self.end_sites.get(c)
        if end is None or world is None or np.linalg.norm(end) <= eps:
            return None
        if role in END_SITE_ROLES or (role in HAND_ROLES and c == j and np.linalg.norm(end) >= HAND_END_MIN
                                      * np.linalg.norm(self.offsets[j])):
            return pos[c] + quat_rotate(_q(world[c]), _q(end)).numpy()
        return None


def _children(parents: list[int]) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            kids[p].append(j)
    return kids


def _subtree_depth(parents: list[int]) -> list[int]:
    depth = [0] * len(parents)
    for j in range(len(parents) - 1, 0, -1):
        p = parents[j]
        depth[p] = max(depth[p], depth[j] + 1)
    return depth


def _fk_rest(local: torch.Tensor, offsets: np.ndarray, parents: list[int]) -> tuple[np.ndarray, np.ndarray]:
    pos, world = forward_kinematics(local, _q(offsets), parents)
    return pos.numpy(), world.numpy()


def build_rig(name: str, names: list[str], parents: list[int], offsets: np.ndarray,
              roles: dict[str, int], init_local: np.ndarray | None = None,
              end_sites: dict[int, np.ndarray] | None = None, channels: list[list[str]] | None = None,
              units: str = "cm") -> Rig:
    """Align a skeleton to the T-pose reference (see the module docstring).

    init_local (J, 4): the pose alignment starts from (default: the zero pose).
    """
    J = len(names)
    offsets = np.asarray(offsets, dtype=np.float64)
    local = torch.zeros(J, 4, dtype=_T)
    local[:, 0] = 1.0
    if init_local is not None:
        local = quat_normalize(_q(init_local).clone())
    scale = max(float(np.linalg.norm(offsets, axis=1).max()), 1e-9)
    eps = 1e-6 * scale
    rig = Rig(name, list(names), list(parents), offsets, dict(roles), np.zeros((J, 4)), np.zeros((J, 4)),
              np.zeros((J, 3)), 0.0, channels, dict(end_sites or {}), units)
    _, world0 = _fk_rest(local, offsets, parents)
    heading = torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=_T)  # the Hips' turn about +Y
    for role in ROLES:
        j = roles.get(role)
        if j is None:
            continue
        pos, world = _fk_rest(local, offsets, parents)
        p = parents[j]
        if role in FLAT_ROLES:
            gw = quat_mul(heading, _q(world0[j]))
            dot = abs(float((gw * _q(world[j])).sum()))
            rig.corrections[role] = float(np.degrees(2 * np.arccos(min(1.0, dot))))
            local[j] = quat_mul(quat_conj(_q(world[p])), gw) if p >= 0 else gw
            continue
        end = rig.bone_end(role, pos, world, eps)
        if end is None:
            continue  # no bone to read (zero-length leaf): keeps its parent's alignment
        v = end - pos[j]
        d = STANDARD_DIR[role]
        rot = None
        for a, b in SECONDARY.get(role, []):
            ja, jb = roles.get(a), roles.get(b)
            if ja is not None and jb is not None:
                u = pos[ja] - pos[jb]
                if np.linalg.norm(np.cross(u, v)) > eps * np.linalg.norm(v):
                    rot = _frame(d, np.array([1.0, 0.0, 0.0])) @ _frame(v, u).T
                    break
        s = matrix_to_quat(_q(rot)) if rot is not None else swing(_q(v), _q(d))
        rig.corrections[role] = float(np.degrees(2 * np.arccos(min(1.0, abs(float(s[0]))))))
        if role == "Hips":
            heading = quat_yaw(s)
        gw = quat_mul(s, _q(world[j]))
        local[j] = quat_mul(quat_conj(_q(world[p])), gw) if p >= 0 else gw
    pos, world = _fk_rest(local, offsets, parents)
    rig.ref_local, rig.ref_world, rig.ref_pos = local.numpy(), world, pos
    legs = [pos[roles["Hips"], 1] - pos[roles[f"Foot_{s}"], 1]
            for s in ("L", "R") if "Hips" in roles and f"Foot_{s}" in roles]
    rig.leg_length = float(np.mean(legs)) if legs else 0.0
    return rig


def rest_axes_local(parents: list[int], roles: dict[str, int], rest_axes: dict[str, np.ndarray]) -> np.ndarray:
    """Local rotations (J, 4) that give mapped joints the world frames `rest_axes` (role -> 3x3);
    unmapped joints keep their parent's frame."""
    J = len(parents)
    world = np.zeros((J, 4))
    world[:, 0] = 1.0
    local = world.copy()
    role_of = {j: r for r, j in roles.items()}
    for j in range(J):
        p = parents[j]
        if j in role_of and role_of[j] in rest_axes:
            world[j] = matrix_to_quat(_q(rest_axes[role_of[j]])).numpy()
        elif p >= 0:
            world[j] = world[p]
        local[j] = quat_mul(quat_conj(_q(world[p])), _q(world[j])).numpy() if p >= 0 else world[j]
    return local


def initial_misalignment(names, parents, offsets, roles, init_local=None) -> float:
    """Mean angle (degrees) between the roles' bones and their T-pose directions in a pose
    before alignment: tells a T-posed rig from one whose zero pose is not a pose at all."""
    J = len(names)
    local = torch.zeros(J, 4, dtype=_T)
    local[:, 0] = 1.0
    if init_local is not None:
        local = _q(init_local)
    pos, world = _fk_rest(local, np.asarray(offsets, np.float64), parents)
    probe = Rig("probe", list(names), list(parents), np.asarray(offsets), dict(roles), None, None, None, 0.0)
    angles = []
    for role, j in roles.items():
        if role in FLAT_ROLES:
            continue
        end = probe.bone_end(role, pos, world, 1e-9)
        if end is not None:
            angles.append(_angle_deg(end - pos[j], STANDARD_DIR[role]))
    return float(np.mean(angles)) if angles else 180.0


def rig_from_profile(p: Profile) -> Rig:
    roles = {r: p.names.index(n) for r, n in p.roles.items()}
    init = rest_axes_local(p.parents, roles, p.rest_axes) if p.rest_axes else None
    return build_rig(p.name, p.names, p.parents, p.offsets, roles, init, p.end_sites, p.channels, p.units)


@dataclass
class RetargetPlan:
    """Everything (1) and (2) need that does not depend on the frame.

    src_joint[tj]: source joint carried by target joint tj (-1: extra joint, keeps its
    reference pose under its parent); post[tj]: R_s^-1 R_t for carried joints; fix[tj]:
    (source joint, source child, target bone in tj's frame) for the swing (2), or None.
    """

    src: Rig
    tgt: Rig
    src_joint: list[int]
    post: torch.Tensor  # (Jt, 4)
    fix: list[tuple[int, int, torch.Tensor] | None]
    scale: float
    root_shift: np.ndarray  # target reference Hips minus target root (0 when the root is the Hips)
    feet: tuple[list[int], list[int]] = ([], [])  # source / target joints of the foot roles both map

    def mapped_roles(self) -> list[str]:
        return [r for r in ROLES if r in self.src.roles and r in self.tgt.roles]

    def apply(self, rot: np.ndarray | torch.Tensor, trans: np.ndarray | torch.Tensor,
              fix_directions: bool = True, ground: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Source local rotations (T, Js, 4) and local translations (T, Js, 3) (BvhMotion's
        rotations / positions) -> target local rotations (T, Jt, 4) (root's = world) and the
        target root position (T, 3)."""
        rot, trans = _q(rot), _q(trans)
        pos_s, world_s = forward_kinematics(rot, trans, self.src.parents)  # (T, Js, 3), (T, Js, 4)
        T = rot.shape[0]
        tgt = self.tgt
        ref_local, ref_world = _q(tgt.ref_local), _q(tgt.ref_world)
        world_t: list[torch.Tensor] = []
        for tj in range(tgt.num_joints):
            sj, p = self.src_joint[tj], tgt.parents[tj]
            if sj >= 0:
                g = quat_mul(world_s[:, sj], self.post[tj])  # (T, 4) eq. (1)
                f = self.fix[tj]
                if fix_directions and f is not None:
                    sj_, sc, vec = f
                    pred = quat_rotate(g, vec.expand(T, 3))
                    g = quat_mul(swing(pred, pos_s[:, sc] - pos_s[:, sj_]), g)  # eq. (2)
            elif p >= 0:
                g = quat_mul(world_t[p], ref_local[tj].expand(T, 4))
            else:
                g = ref_world[tj].expand(T, 4).clone()
            world_t.append(g)
        wt = torch.stack(world_t, 1)  # (T, Jt, 4)
        par = torch.tensor([max(p, 0) for p in tgt.parents])
        local = quat_mul(quat_conj(wt[:, par]), wt)
        local[:, 0] = wt[:, 0]
        local = quat_continuous(quat_normalize(local), dim=0)
        hips = pos_s[:, self.src.roles["Hips"]] * self.scale  # (T, 3)
        root = hips - _q(self.root_shift)
        fs, ft = self.feet
        if ground and fs:
            pos_t = forward_kinematics(local, _q(tgt.offsets), tgt.parents, root)[0]
            root[:, 1] += self.scale * pos_s[:, fs, 1].amin(-1) - pos_t[:, ft, 1].amin(-1)  # eq. (3)
        return local.numpy(), root.numpy()


def make_plan(src: Rig, tgt: Rig) -> RetargetPlan:
    for rig in (src, tgt):
        if "Hips" not in rig.roles:
            raise ValueError(f"rig {rig.name}: no Hips role, cannot retarget")
    t_role = tgt.role_of()
    Jt = tgt.num_joints
    src_joint = [-1] * Jt
    post = torch.zeros(Jt, 4, dtype=_T)
    post[:, 0] = 1.0
    fix: list = [None] * Jt
    Rs, Rt = _q(src.ref_world), _q(tgt.ref_world)
    eps_s = 1e-6 * max(float(np.linalg.norm(src.offsets, axis=1).max()), 1e-9)
    eps_t = 1e-6 * max(float(np.linalg.norm(tgt.offsets, axis=1).max()), 1e-9)
    for tj in range(Jt):
        role = t_role.get(tj)
        if role is None or role not in src.roles:
            continue
        sj = src.roles[role]
        src_joint[tj] = sj
        post[tj] = quat_mul(quat_conj(Rs[sj]), Rt[tj])
        # the swing (2) aims at the next role both rigs map; past it, that role's own
        # rotation moves the chain, so a zero-length bone on either side means no swing
        nxt = next((n for n in CHAIN_NEXT[role] if n in src.roles and n in tgt.roles), None)
        if nxt is not None:
            sc, tc = src.roles[nxt], tgt.roles[nxt]
            ds = src.ref_pos[sc] - src.ref_pos[sj]
            dt = tgt.ref_pos[tc] - tgt.ref_pos[tj]
            if np.linalg.norm(ds) > eps_s and np.linalg.norm(dt) > eps_t:
                fix[tj] = (sj, sc, quat_rotate(quat_conj(Rt[tj]), _q(dt)))
    if src.leg_length <= 0 or tgt.leg_length <= 0:
        raise ValueError(f"leg length of {src.name} ({src.leg_length:g}) or {tgt.name} "
                         f"({tgt.leg_length:g}) is not positive: are the legs mapped?")
    hips_t = tgt.roles["Hips"]
    shift = tgt.ref_pos[hips_t] - tgt.ref_pos[0]
    feet = [r for r in FOOT_ROLES if r in src.roles and r in tgt.roles]
    return RetargetPlan(src, tgt, src_joint, post, fix, tgt.leg_length / src.leg_length, shift,
                        ([src.roles[r] for r in feet], [tgt.roles[r] for r in feet]))


def rig_positions(rig: Rig, rot: np.ndarray, root: np.ndarray) -> np.ndarray:
    """World joint positions (T, J, 3) of a rig posed by local rotations (T, J, 4) and root (T, 3)."""
    return forward_kinematics(_q(rot), _q(rig.offsets), rig.parents, _q(root))[0].numpy()
