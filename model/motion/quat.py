"""Quaternion and Euler helpers in torch (batched over any leading dims).

Convention: unit quaternions stored as (w, x, y, z), last dim 4. Rotations act on column
vectors, so composing parent-then-child is ``quat_mul(q_parent, q_child)``.

Glossary for shape comments in this package: B batch, T frames, J joints, D width,
N state size, K sampling steps, ... any leading dims.

BVH Euler channels are *intrinsic* in the listed order: ``CHANNELS ... Zrotation Xrotation
Yrotation`` means R = Rz(a) @ Rx(b) @ Ry(c).
"""
from __future__ import annotations

import math

import torch

_AXIS = {"X": 0, "Y": 1, "Z": 2}


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a*b. a, b: (..., 4) -> (..., 4)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        dim=-1,
    )


def quat_conj(q: torch.Tensor) -> torch.Tensor:
    """Conjugate (= inverse for unit quaternions). (..., 4)."""
    return torch.cat((q[..., :1], -q[..., 1:]), dim=-1)


def quat_normalize(q: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    return q / q.norm(dim=-1, keepdim=True).clamp_min(eps)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    w = q[..., :1]
    u, v = torch.broadcast_tensors(q[..., 1:], v)
    # v' = v + 2w (u x v) + 2 u x (u x v): cheaper than two Hamilton products
    uv = torch.cross(u, v, dim=-1)
    uuv = torch.cross(u, uv, dim=-1)
    return v + 2.0 * (w * uv + uuv)


def quat_identity(shape: tuple[int, ...], dtype=torch.float32, device=None) -> torch.Tensor:
    q = torch.zeros(*shape, 4, dtype=dtype, device=device)
    q[..., 0] = 1.0
    return q


def quat_from_axis_angle(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """axis (..., 3) unit, angle (...) radians -> (..., 4)."""
    half = 0.5 * angle
    return torch.cat((torch.cos(half)[..., None], torch.sin(half)[..., None] * axis), dim=-1)


def _axis_quat(axis: int, angle: torch.Tensor) -> torch.Tensor:
    q = torch.zeros(*angle.shape, 4, dtype=angle.dtype, device=angle.device)
    q[..., 0] = torch.cos(0.5 * angle)
    q[..., 1 + axis] = torch.sin(0.5 * angle)
    return q


def euler_to_quat(angles_deg: torch.Tensor, order: str) -> torch.Tensor:
    """Intrinsic Euler angles in degrees, (..., 3) in the order named by `order` (e.g. "ZXY")."""
    rad = angles_deg * (math.pi / 180.0)
    q = _axis_quat(_AXIS[order[0]], rad[..., 0])
    for i in (1, 2):
        q = quat_mul(q, _axis_quat(_AXIS[order[i]], rad[..., i]))
    return q


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) -> (..., 3, 3)."""
    w, x, y, z = quat_normalize(q).unbind(-1)
    return torch.stack(
        (
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ),
        dim=-1,
    ).reshape(*q.shape[:-1], 3, 3)


def matrix_to_quat(m: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 4) with w >= 0 (Shepperd's method, branch-free)."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # four candidate magnitudes; pick the largest per element for numerical stability
    qa = torch.stack(
        (1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22), -1
    ).clamp_min(0.0)
    r = torch.sqrt(qa) * 0.5  # (..., 4) |w|,|x|,|y|,|z|
    c0 = torch.stack((r[..., 0], (m[..., 2, 1] - m[..., 1, 2]) / (4 * r[..., 0].clamp_min(1e-12)),
                      (m[..., 0, 2] - m[..., 2, 0]) / (4 * r[..., 0].clamp_min(1e-12)),
                      (m[..., 1, 0] - m[..., 0, 1]) / (4 * r[..., 0].clamp_min(1e-12))), -1)
    d1 = 4 * r[..., 1].clamp_min(1e-12)
    c1 = torch.stack(((m[..., 2, 1] - m[..., 1, 2]) / d1, r[..., 1],
                      (m[..., 0, 1] + m[..., 1, 0]) / d1, (m[..., 0, 2] + m[..., 2, 0]) / d1), -1)
    d2 = 4 * r[..., 2].clamp_min(1e-12)
    c2 = torch.stack(((m[..., 0, 2] - m[..., 2, 0]) / d2, (m[..., 0, 1] + m[..., 1, 0]) / d2,
                      r[..., 2], (m[..., 1, 2] + m[..., 2, 1]) / d2), -1)
    d3 = 4 * r[..., 3].clamp_min(1e-12)
    c3 = torch.stack(((m[..., 1, 0] - m[..., 0, 1]) / d3, (m[..., 0, 2] + m[..., 2, 0]) / d3,
                      (m[..., 1, 2] + m[..., 2, 1]) / d3, r[..., 3]), -1)
    cands = torch.stack((c0, c1, c2, c3), -2)  # (..., 4, 4)
    idx = qa.argmax(-1)
    q = torch.gather(cands, -2, idx[..., None, None].expand(*idx.shape, 1, 4)).squeeze(-2)
    q = torch.where(q[..., :1] < 0, -q, q)
    return quat_normalize(q)


def quat_to_euler(q: torch.Tensor, order: str) -> torch.Tensor:
    """Unit quaternions (..., 4) -> intrinsic Euler degrees (..., 3) in `order`.

    R = R_i(a) R_j(b) R_k(c) with (i, j, k) a permutation of the axes; s = +1 for even
    permutations. Then sin b = s R[i,k], tan a = -s R[j,k] / R[k,k], tan c = -s R[i,j] / R[i,i].
    b comes from atan2(sin b, cos b) with cos b = hypot(R[i,i], R[i,j]): asin loses half the
    digits near +-90 degrees. a and c stay accurate to about eps / cos b, so only a true
    gimbal lock (cos b < 1e-8, where the error of setting c = 0 is about 2 cos b rad) falls
    back to c = 0 with a absorbing the whole twist: both errors stay below ~1e-6 degrees.
    """
    i, j, k = (_AXIS[c] for c in order)
    s = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    m = quat_to_matrix(q)
    cb = torch.hypot(m[..., i, i], m[..., i, j])
    b = torch.atan2(s * m[..., i, k], cb)
    a = torch.atan2(-s * m[..., j, k], m[..., k, k])
    c = torch.atan2(-s * m[..., i, j], m[..., i, i])
    # gimbal lock: R[j,k], R[k,k], R[i,j], R[i,i] all vanish; use the remaining block instead
    lock = cb < 1e-8
    if bool(lock.any()):
        a_lock = torch.atan2(s * m[..., k, j], m[..., j, j])
        a = torch.where(lock, a_lock, a)
        c = torch.where(lock, torch.zeros_like(c), c)
    return torch.stack((a, b, c), -1) * (180.0 / math.pi)


def quat_continuous(q: torch.Tensor, dim: int = 0) -> torch.Tensor:
    """Flip signs so consecutive quaternions along `dim` lie in the same hemisphere.

    q and -q are the same rotation; a network sees a jump unless the sign is continuous.
    Vectorised: the sign of frame t is the running product of the signs of the raw dot
    products q[s].q[s-1], s <= t (`quat_continuous_ref` is the per-frame loop twin).
    """
    q = q.movedim(dim, 0)
    if q.shape[0] < 2:
        return q.clone().movedim(0, dim)
    d = (q[1:] * q[:-1]).sum(-1, keepdim=True)  # (T-1, ..., 1) raw neighbour dots
    step = torch.where(d < 0, -1.0, 1.0).to(q.dtype)
    sign = torch.cat((torch.ones_like(step[:1]), torch.cumprod(step, 0)), 0)
    return (q * sign).movedim(0, dim)


def quat_continuous_ref(q: torch.Tensor, dim: int = 0) -> torch.Tensor:
    """Reference twin of `quat_continuous`: the plain per-frame loop."""
    q = q.movedim(dim, 0).clone()
    for t in range(1, q.shape[0]):
        flip = (q[t] * q[t - 1]).sum(-1, keepdim=True) < 0
        q[t] = torch.where(flip, -q[t], q[t])
    return q.movedim(0, dim)


def quat_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Angle in radians between rotations a and b (..., 4) -> (...)."""
    d = (quat_normalize(a) * quat_normalize(b)).sum(-1).abs().clamp(max=1.0)
    return 2.0 * torch.acos(d)


def quat_slerp(a: torch.Tensor, b: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Spherical interpolation a->b along the shorter arc; t broadcast as (..., 1) or (...)."""
    if t.dim() < a.dim():
        t = t[..., None]
    d = (a * b).sum(-1, keepdim=True)
    b = torch.where(d < 0, -b, b)
    d = d.abs().clamp(max=1.0)
    theta = torch.acos(d)
    sin_t = torch.sin(theta)
    small = sin_t < 1e-6
    wa = torch.where(small, 1.0 - t, torch.sin((1.0 - t) * theta) / sin_t.clamp_min(1e-12))
    wb = torch.where(small, t, torch.sin(t * theta) / sin_t.clamp_min(1e-12))
    return quat_normalize(wa * a + wb * b)


def quat_yaw(q: torch.Tensor, up: int = 1) -> torch.Tensor:
    """Heading-only part of q about the `up` axis (twist decomposition). (..., 4) -> (..., 4)."""
    twist = torch.zeros_like(q)
    twist[..., 0] = q[..., 0]
    twist[..., 1 + up] = q[..., 1 + up]
    return quat_normalize(twist + torch.where(twist.norm(dim=-1, keepdim=True) < 1e-9,
                                              quat_identity(q.shape[:-1], q.dtype, q.device), 0.0))
