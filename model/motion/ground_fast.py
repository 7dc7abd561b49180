"""The grounding stage's fast path: model/motion/ground.py's `ground_frames_ref`, frame by frame
in plain Python floats.

Why scalars: a live call carries one or two frames. On arrays that small every NumPy call
costs a microsecond or more whatever its size, and the batched twin is about 300 of them per
call; the same arithmetic on Python floats, only the legs' nine joints (Hips, then hip, knee,
ankle and toe of each leg), is a few hundred float operations and no array at all until the
output is written. A whole clip (the offline paths) costs the same per frame as a live call.

Same stage, same order of operations per frame, float64 throughout: it matches the twin to
rounding (tests/test_motion_ground_fast.py, on real walks, runs and turns), body limits
(strength > 1, `_limits`) included.

Quaternions are (w, x, y, z) tuples, vectors (x, y, z) tuples. Glossary as in ground.py:
N frames, J joints, K = 4 foot joints (Foot_L, Toes_L, Foot_R, Toes_R), L = 2 legs.
"""
from __future__ import annotations

import math

import numpy as np

from .ground import (ANKLE_REST, HEAD, HINGE_CM, KNEE_HINGE, LEGS, NECK, POLE_AGREE, REST_L, SOFT, TOE_REST,
                     BodyLimits, GroundSettings, GroundState, _LEG_OFFS, _L1, _L2)
from .skeleton import LEFT_HIP, OFFSETS, RIGHT_HIP

_J9 = [0] + [j for leg in LEGS for j in leg]  # Hips, then each leg's hip, knee, ankle, toe
_J9_IDX = np.array(_J9)  # as an index array: ndarray.take with it is 1.2 us, a fancy index with the list 3.4
_OUT = [j for leg in LEGS for j in leg[:3]]  # the joints the stage writes: hip, knee, ankle per leg
_OFF = [[tuple(float(x) for x in _LEG_OFFS[L, i]) for i in range(4)] for L in range(2)]  # (L, 4) offsets
_L1S, _L2S = [float(x) for x in _L1], [float(x) for x in _L2]
_LF = [math.sqrt(sum(x * x for x in _OFF[L][3])) for L in range(2)]  # foot length, ankle -> toe
_LL = [a + b for a, b in zip(_L1S, _L2S)]  # (L,) leg length
_HINGE = [tuple(HINGE_CM * float(x) for x in KNEE_HINGE[L]) for L in range(2)]  # (L, 3) scaled, thigh frame
_REACH_SOFT = [SOFT * x + 0.2 for x in _LL]
_AGREE_LO, _AGREE_SPAN = POLE_AGREE[1], POLE_AGREE[0] - POLE_AGREE[1]
_DEFAULT = GroundSettings()
_ACROSS = tuple(float(x) for x in OFFSETS[LEFT_HIP] - OFFSETS[RIGHT_HIP])  # quat_np.heading_angle's axis


def _mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _conj_mul(a, b):
    """conj(a) * b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw + ax * bx + ay * by + az * bz, aw * bx - ax * bw - ay * bz + az * by,
            aw * by + ax * bz - ay * bw - az * bx, aw * bz - ax * by + ay * bx - az * bw)


def _rot(q, v):
    """v + 2 (w (u x v) + u x (u x v)), as quat_np.rotate."""
    w, x, y, z = q
    vx, vy, vz = v
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    return (vx + 2.0 * (w * cx + (y * cz - z * cy)), vy + 2.0 * (w * cy + (z * cx - x * cz)),
            vz + 2.0 * (w * cz + (x * cy - y * cx)))


def _unit(v, eps=1e-12):
    x, y, z = v
    n = math.sqrt(x * x + y * y + z * z)
    if n < eps:  # not max(): a builtin call costs more than the arithmetic here
        n = eps
    return (x / n, y / n, z / n)


def _rot_between(a, b):
    """ground.rot_between for one pair of directions."""
    ax, ay, az = a
    n = math.sqrt(ax * ax + ay * ay + az * az)
    n = n if n > 1e-12 else 1e-12
    ax, ay, az = ax / n, ay / n, az / n
    bx, by, bz = b
    n = math.sqrt(bx * bx + by * by + bz * bz)
    n = n if n > 1e-12 else 1e-12
    bx, by, bz = bx / n, by / n, bz / n
    w = 1.0 + (ax * bx + ay * by + az * bz)
    if w < 1e-9:  # opposite directions: half a turn about any axis normal to a
        q = (0.0, 0.0, az, -ay)  # a x (1, 0, 0)
        if math.sqrt(az * az + ay * ay) < 1e-6:
            q = (0.0, -az, 0.0, ax)  # a x (0, 1, 0)
    else:
        q = (w, ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx)
    q0, q1, q2, q3 = q
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    n = n if n > 1e-12 else 1e-12
    return (q0 / n, q1 / n, q2 / n, q3 / n)


def _slerp(a, b, t):
    """quat_np.slerp for one pair."""
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
    if d < 0:
        b, d = (-b[0], -b[1], -b[2], -b[3]), -d
    d = min(d, 1.0)
    th = math.acos(d)
    s = math.sin(th)
    if s < 1e-6:
        wa, wb = 1.0 - t, t
    else:
        wa, wb = math.sin((1.0 - t) * th) / s, math.sin(t * th) / s
    q0, q1, q2, q3 = wa * a[0] + wb * b[0], wa * a[1] + wb * b[1], wa * a[2] + wb * b[2], wa * a[3] + wb * b[3]
    n = max(math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3), 1e-12)
    return (q0 / n, q1 / n, q2 / n, q3 / n)


def _leg_fk(q9, root):
    """Local rotations of the nine joints (_J9 order) and the Hips' position -> per leg the world
    positions of hip, knee, ankle, toe and world rotations of hip, knee, ankle (ground.leg_fk).
    _rot and _mul written out: this is a third of the stage's arithmetic, and a Python call and
    its tuples cost as much as the 30 float operations inside."""
    legs = []
    for L in range(2):
        px, py, pz = root
        w, x, y, z = q9[0]
        P, R = [], []
        offs = _OFF[L]
        for i in range(4):
            vx, vy, vz = offs[i]
            cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
            px += vx + 2.0 * (w * cx + (y * cz - z * cy))
            py += vy + 2.0 * (w * cy + (z * cx - x * cz))
            pz += vz + 2.0 * (w * cz + (x * cy - y * cx))
            P.append((px, py, pz))
            if i < 3:
                bw, bx, by, bz = q9[1 + 4 * L + i]
                w, x, y, z = (w * bw - x * bx - y * by - z * bz, w * bx + x * bw + y * bz - z * by,
                              w * by - x * bz + y * bw + z * bx, w * bz + x * by - y * bx + z * bw)
                R.append((w, x, y, z))
        legs.append((P, R))
    return legs


def _state(**fields) -> GroundState:
    """GroundState(**fields) with every field given, for a third of the cost: a frozen dataclass's
    __init__ sets each field through object.__setattr__ (2 us a call, 2 % of the stage). A new
    object either way; GroundState has no __post_init__ to skip (tests/test_motion_ground_fast.py)."""
    st = object.__new__(GroundState)
    st.__dict__.update(fields)
    return st


_OUT_INDEX = {}  # (N, J) -> the flat indices of out[:, _OUT] in an (N, J, 4) array, in out9's order


def _out_index(N, J):
    if (N, J) not in _OUT_INDEX:
        if len(_OUT_INDEX) > 64:  # a few call sizes recur in a stream; never let odd ones pile up
            _OUT_INDEX.clear()
        _OUT_INDEX[N, J] = (np.arange(N)[:, None, None] * (J * 4) + np.array(_OUT)[None, :, None] * 4
                            + np.arange(4)).ravel()
    return _OUT_INDEX[N, J]


def _pole(hip, knee, ankle, thigh, L):
    """ground.knee_pole of leg L."""
    h0, h1, h2 = _rot(thigh, _HINGE[L])
    return ((knee[0] - 0.5 * (hip[0] + ankle[0])) + h0, (knee[1] - 0.5 * (hip[1] + ankle[1])) + h1,
            (knee[2] - 0.5 * (hip[2] + ankle[2])) + h2)


# ---------------------------------------------------------------------------------------
# body limits (ground.apply_limits), one frame of all J joints as nested floats

_LIM_CACHE: dict = {}  # margin (rad) -> (the BodyLimits last seen, its constants as floats)
_SPINE_OFFS = [tuple(float(x) for x in OFFSETS[j]) for j in (1, 2, 3)]
_HEAD_OFF = tuple(float(x) for x in OFFSETS[HEAD])


def _lim_consts(lim: BodyLimits, margin: float = 0.0):
    """The limits' per-joint constants as floats, for the data's box widened by `margin` (rad)
    on every side: 0 here, model/motion/condition.py's margin for the model's input."""
    hit = _LIM_CACHE.get(margin)
    if hit is None or hit[0] is not lim:  # identity, not equality: the limits are loaded once per stylizer
        lo, hi = lim.lo - margin, lim.hi + margin
        # the ball inside each joint's box (log map about its mean): a rotation of angle under
        # r_in has every log component under r_in, so it is inside the box; cos(r_in / 2) is
        # the |w| of conj(mean) * q it needs (a box that does not hold the mean: never, 2.0)
        r_in = np.minimum(-lo, hi).min(-1) - 1e-9  # (J,) rad
        ball = [math.cos(0.5 * r) if r > 0 else 2.0 for r in r_in.tolist()]
        # per joint 1..J-1: (j, mean, ball, lo, hi, inner) as tuples, zipped once, not indexed per frame
        joints = tuple((j, tuple(m), b, tuple(l), tuple(h), _inner_box(l, h)) for j, m, b, l, h in
                       zip(range(len(ball)), lim.mean.tolist(), ball, lo.tolist(), hi.tolist()))[1:]
        hit = _LIM_CACHE[margin] = (lim, (joints, math.radians(float(lim.tilt_max))))
    return hit[1]


def _inner_box(lo, hi):
    """A box on the vector part v of p = conj(mean) * q (w >= 0) that lies inside the data's box
    on log(p), and the |w| it needs: (w_min, L0, L1, L2, H0, H1, H2); w_min 2.0 where there is none.

    Why: 9-10 of the 20 joints a frame fail the inscribed ball (hinges and toes: a box a few
    degrees wide on one axis), and the log map (a sqrt, an atan2, a division) costs more than this
    test. log(p) = k v with k = theta / sin(theta / 2), which grows from 2 with the angle theta.
    The box reaches at most theta_far (its far corner's length), so |w| >= cos(theta_far / 2)
    bounds k by k_far, and each r_i = k v_i lies between 2 v_i and k_far v_i; with lo <= 0 <= hi
    both ends are inside [lo, hi] when lo / k_far <= v_i <= hi / k_far. Unit quaternions assumed,
    as the stage's FK assumes them: the 1e-6 margins cover float32 rounding of the norm (4e-8)."""
    far = math.sqrt(sum(max(-a, b) ** 2 for a, b in zip(lo, hi)))
    if not 0 < far < math.pi or not all(a <= 0.0 <= b for a, b in zip(lo, hi)):
        return (2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    k_far = far / math.sin(0.5 * far)
    m = (1.0 - 1e-6) / k_far
    return (math.cos(0.5 * far) + 1e-6, *(a * m for a in lo), *(b * m for b in hi))


def _qlog(q):
    w, x, y, z = q
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 * math.atan2(s, w) / s if s > 1e-12 else 2.0
    return (x * k, y * k, z * k)


def _qexp(r):
    x, y, z = r
    a = math.sqrt(x * x + y * y + z * z)
    k = math.sin(0.5 * a) / a if a > 1e-12 else 0.5
    return (math.cos(0.5 * a), x * k, y * k, z * k)


def _spine(q):
    """ground._spine_dir: the unit Hips -> Neck direction of one frame's local rotations.
    _rot and _mul written out (as in _leg_fk): the limits run it on every frame."""
    w, x, y, z = q[0]
    px = py = pz = 0.0
    for j in (1, 2, 3):
        vx, vy, vz = _SPINE_OFFS[j - 1]
        cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
        px += vx + 2.0 * (w * cx + (y * cz - z * cy))
        py += vy + 2.0 * (w * cy + (z * cx - x * cz))
        pz += vz + 2.0 * (w * cz + (x * cy - y * cx))
        bw, bx, by, bz = q[j]
        w, x, y, z = (w * bw - x * bx - y * by - z * bz, w * bx + x * bw + y * bz - z * by,
                      w * by - x * bz + y * bw + z * bx, w * bz + x * by - y * bx + z * bw)
    return _unit((px, py, pz), 1e-9), (w, x, y, z)  # and the Neck's world rotation


def _clip(r, lo, hi, ri):
    """np.clip(r, min(lo, ri), max(hi, ri)) as apply_limits does it (a NaN goes to the bound)."""
    a = lo if lo < ri else ri
    c = r if r >= a else a
    b = hi if hi > ri else ri
    return c if c <= b else b


def _limits(q_in, out, lim: BodyLimits):
    """ground.apply_limits for one frame: the input's local rotations (J, 4) as an array, the
    styled ones as nested floats, changed in place (a list the caller made for this call) -> the
    indices of the joints it changed (the caller writes back only those). The input's rotations
    are read only for a joint outside the data's box or a tilt above its range: rarely, so they
    are not converted to floats up front."""
    joints, tilt_max = _lim_consts(lim)
    q, moved = out, []
    for j, (aw, ax, ay, az), ball, (l0, l1, l2), (h0, h1, h2), (w_in, L0, L1, L2, H0, H1, H2) in joints:
        bw, bx, by, bz = q[j]
        w = aw * bw + ax * bx + ay * by + az * bz  # mean . q, the w of conj(mean) * q
        if w > ball or -w > ball:  # not abs(): a builtin call costs more than a compare here
            continue  # inside the inscribed ball, so inside the box: no log map needed
        # _qlog(_conj_mul(mean, q)) written out: the calls cost more than their arithmetic here
        x, y, z = aw * bx - ax * bw - ay * bz + az * by, aw * by + ax * bz - ay * bw - az * bx, \
            aw * bz - ax * by + ay * bx - az * bw
        if w < 0:
            w, x, y, z = -w, -x, -y, -z
        if w >= w_in and L0 <= x <= H0 and L1 <= y <= H1 and L2 <= z <= H2:
            continue  # inside the inner box (_inner_box), so inside the data's: still no log map
        sv = math.sqrt(x * x + y * y + z * z)
        k = 2.0 * math.atan2(sv, w) / sv if sv > 1e-12 else 2.0
        r0, r1, r2 = x * k, y * k, z * k
        if l0 <= r0 <= h0 and l1 <= r1 <= h1 and l2 <= r2 <= h2:
            continue  # inside the data's box, so inside its widening too: untouched, bit for bit
        # outside: the box widened to the performer's own pose, then clipped (only here is the
        # input's log map needed; at strength 2 most joints stay inside, and this halves the cost)
        m = (aw, ax, ay, az)
        i0, i1, i2 = _qlog(_conj_mul(m, q_in[j].tolist()))
        c0, c1, c2 = _clip(r0, l0, h0, i0), _clip(r1, l1, h1, i1), _clip(r2, l2, h2, i2)
        if c0 != r0 or c1 != r1 or c2 != r2:
            out[j] = _mul(m, _qexp((c0, c1, c2)))
            moved.append(j)
    # torso tilt: turn the Hips about the horizontal axis until Hips -> Neck is within range
    d, g = _spine(out)
    tilt = math.acos(min(max(d[1], -1.0), 1.0))
    # the input's own tilt only widens the range, so it is needed only above the data's
    allowed = tilt_max if tilt <= tilt_max + 1e-9 else \
        max(tilt_max, math.acos(min(max(_spine(q_in.tolist())[0][1], -1.0), 1.0)))
    if tilt > allowed + 1e-9:
        hx, _, hz = _unit((d[0], 0.0, d[2]), 1e-9)
        sa = math.sin(allowed)
        out[0] = _mul(_rot_between(d, (hx * sa, math.cos(allowed), hz * sa)), out[0])
        moved.append(0)
        _, g = _spine(out)
    # head above neck: the Neck -> Head bone may not point below 0.2 of its length up
    hd = _rot(g, _HEAD_OFF)
    n = math.sqrt(hd[0] * hd[0] + hd[1] * hd[1] + hd[2] * hd[2])
    if hd[1] < 0.2 * n:
        hx, _, hz = _unit((hd[0], 0.0, hd[2]), 1e-9)
        k = math.sqrt(1 - 0.2 ** 2)
        fix = _rot_between((hd[0] / n, hd[1] / n, hd[2] / n), (hx * k, 0.2, hz * k))
        gp = _mul(g, (out[NECK][0], -out[NECK][1], -out[NECK][2], -out[NECK][3]))  # the Neck's parent, world
        out[NECK] = _mul(_conj_mul(gp, _mul(fix, gp)), out[NECK])
        moved.append(NECK)
    return moved


def ground_frames_fast(t: np.ndarray, in_rot: np.ndarray, in_root: np.ndarray, rot: np.ndarray, root: np.ndarray,
                       st: GroundState, settings: GroundSettings | None = None, limits: BodyLimits | None = None,
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, GroundState]:
    """ground.ground_frames: the same arguments and results as `ground_frames_ref`."""
    s = settings or _DEFAULT
    N = len(t)
    if N == 0 or not s.enabled:
        return rot, root, np.zeros((N, 4), bool), st
    out = np.array(rot, np.float64, order="C")  # a float64 copy of the styled pose: the stage writes into it (flat view)
    in_rot = np.asarray(in_rot)
    if limits is not None:
        q = out.tolist()  # (N, 21, 4) nested floats
        for i in range(N):
            moved = _limits(in_rot[i], q[i], limits)
            for j in moved:  # only the joints the limits moved go back into the array
                out[i, j] = q[i][j]
    Q_in = in_rot.take(_J9_IDX, 1).tolist()  # (N, 9, 4) nested floats
    Q = out.take(_J9_IDX, 1).tolist()
    P_in = np.asarray(in_root).tolist()  # (N, 3)
    P = np.asarray(root).tolist()
    T = np.asarray(t).tolist()
    floor, prev_t, prev_in = st.floor, st.prev_t, st.prev_in
    # .tolist(): Python floats and bools (list() would give NumPy scalars, ~5x slower to add)
    speed, contact, lock, ramp = list(st.speed), list(st.contact), list(st.lock), list(st.ramp)
    stance = None if st.stance is None else list(st.stance)
    drop = st.drop
    fixed_floor = s.floor_y is not None
    keep, leg_style, foot_style = s.stance_style, s.leg_style, s.foot_style
    ahead = s.stance_ahead
    swing = max(s.swing_height, 1e-6)
    reach = _REACH_SOFT if s.drop_reach <= 0 else (s.drop_reach * _LL[0], s.drop_reach * _LL[1])
    a_sp, share = s.speed_smooth_s, s.pole_style
    c_h, c_v, r_h, r_v = s.contact_height, s.contact_speed, s.release_height, s.release_speed
    out9 = []  # (N * 6 * 4,) the written joints, flat
    drops, C = [], []
    for i in range(N):
        qi, qs = Q_in[i], Q[i]
        fk_in = _leg_fk(qi, P_in[i])
        fk = _leg_fk(qs, P[i])
        f = [fk_in[0][0][2], fk_in[0][0][3], fk_in[1][0][2], fk_in[1][0][3]]  # (K, 3) input feet
        sf = [fk[0][0][2], fk[0][0][3], fk[1][0][2], fk[1][0][3]]  # (K, 3) styled feet
        # 1. contacts, locks, the stance (as the twin's per-frame loop)
        dt = 1.0 / 60.0 if prev_t is None else max(T[i] - prev_t, 1e-4)
        if not fixed_floor:
            sole = min(f[0][1] - REST_L[0], f[1][1] - REST_L[1], f[2][1] - REST_L[2], f[3][1] - REST_L[3])
            if floor is None or sole < floor:
                floor = sole if floor is None else floor + 0.5 * (sole - floor)
            else:
                floor += (sole - floor) * min(1.0, dt / s.floor_rise_s)
        a = 1.0 if a_sp <= 0 else 1.0 - math.exp(-dt / a_sp)
        rate_in = 1.0 if s.blend_in_s <= 0 else dt / s.blend_in_s
        rate_out = 1.0 if s.blend_out_s <= 0 else dt / s.blend_out_s
        a_st = 1.0 if stance is None or s.stance_smooth_s <= 0 else 1.0 - math.exp(-dt / s.stance_smooth_s)
        stance = [(0.0, 0.0)] * 4 if stance is None else stance
        ac = _rot(qi[0], _ACROSS)  # the heading (quat_np.heading_angle: atan2(-z, x)) as its cos and sin
        r_ = math.sqrt(ac[0] * ac[0] + ac[2] * ac[2])
        c_, s_ = (ac[0] / r_, -ac[2] / r_) if r_ > 1e-12 else (1.0, 0.0)
        off = []
        for k in range(4):
            dx, dz = sf[k][0] - f[k][0], sf[k][2] - f[k][2]
            sx, sz = stance[k]
            sx += a_st * ((c_ * dx - s_ * dz) - sx)
            sz += a_st * ((s_ * dx + c_ * dz) - sz)
            stance[k] = (sx, sz)
            az = ahead * sz
            ox, oz = keep * (c_ * sx + s_ * az), keep * (c_ * az - s_ * sx)
            off.append((ox, oz))
            if prev_in is not None:
                v = math.hypot(f[k][0] - prev_in[k][0], f[k][2] - prev_in[k][2]) / dt
                speed[k] += a * (v - speed[k])
            height = f[k][1] - (floor + REST_L[k])
            on = height < c_h and speed[k] < c_v
            if on and not contact[k]:
                lock[k] = (f[k][0] + ox, floor + REST_L[k], f[k][2] + oz)
            contact[k] = (contact[k] or on) and not (height > r_h or speed[k] > r_v)
            ramp[k] = min(ramp[k] + rate_in, 1.0) if contact[k] else max(ramp[k] - rate_out, 0.0)
        C.append(list(contact))
        W = [r * r * (3.0 - 2.0 * r) for r in ramp]
        prev_t, prev_in = T[i], f
        # 2. the ankle targets (ground._ankle_targets) and the hips' need (ground._hips_drop)
        tgts, feet_w, need = [], [], 0.0
        for L in range(2):
            ka, kt = 2 * L, 2 * L + 1
            above = min(f[ka][1] - (floor + ANKLE_REST), f[kt][1] - (floor + TOE_REST))
            u = min(max(above / swing, 0.0), 1.0)
            air = u * u * (3.0 - 2.0 * u)
            b = leg_style * air
            fa, sa = f[ka], sf[ka]
            A0, A1, A2 = fa[0] + off[ka][0], fa[1], fa[2] + off[ka][1]
            if b:
                A0, A1, A2 = A0 + b * (sa[0] - A0), A1 + b * (sa[1] - A1), A2 + b * (sa[2] - A2)
            in_w = fk_in[L][1][2]
            feet_w.append(_slerp(in_w, fk[L][1][2], foot_style * air) if foot_style > 0 else in_w)
            wa, wt = W[ka], W[kt]
            la, lt = lock[ka], lock[kt]
            # held at a locked ankle, then a locked toe wins: the foot rolls about it with the performer's roll
            g0, g1, g2 = A0 + wa * (la[0] - A0), A1, A2 + wa * (la[2] - A2)
            ft = f[kt]
            g0 += wt * ((lt[0] + (fa[0] - ft[0])) - g0)
            g1 += wt * (fa[1] - g1)
            g2 += wt * ((lt[2] + (fa[2] - ft[2])) - g2)
            tgt = (g0, max(g1, floor + ANKLE_REST), g2)
            tgts.append(tgt)
            w = max(wa, wt)
            hip = fk[L][0][0]
            vx, vy, vz = tgt[0] - hip[0], tgt[1] - hip[1], tgt[2] - hip[2]
            r = reach[L]
            if vx * vx + vy * vy + vz * vz > r * r and w > 0:
                need = max(need, w * (-math.sqrt(max(r * r - (vx * vx + vz * vz), 0.0)) - vy))
        if i == 0 and st.prev_t is None:
            drop = need  # a stream starts where reach needs it
        tau = s.hips_attack_s if need > drop else s.hips_release_s
        drop = min(drop + (need - drop) * (1.0 if tau <= 0 else 1.0 - math.exp(-dt / tau)), s.max_hips_drop)
        drops.append(drop)
        # 3. the legs: two-bone IK (ground.two_bone_ik), then the foot
        hips_w = qs[0]
        res = []
        for L in range(2):
            (sp, sr), (ip, ir) = fk[L], fk_in[L]
            hip, knee, ankle = (sp[0][0], sp[0][1] - drop, sp[0][2]), (sp[1][0], sp[1][1] - drop, sp[1][2]), \
                (sp[2][0], sp[2][1] - drop, sp[2][2])
            tgt = tgts[L]
            # the drop moves hip, knee and ankle alike, so the styled pole is the undropped pose's
            w = share
            if share > 0:  # ground.pole_agreement: the styled side counts while its leg points at the target
                v0, v1, v2 = ankle[0] - hip[0], ankle[1] - hip[1], ankle[2] - hip[2]
                g0, g1, g2 = tgt[0] - hip[0], tgt[1] - hip[1], tgt[2] - hip[2]
                nn = math.sqrt((v0 * v0 + v1 * v1 + v2 * v2) * (g0 * g0 + g1 * g1 + g2 * g2))
                x = ((v0 * g0 + v1 * g1 + v2 * g2) / (nn if nn > 1e-9 else 1e-9) - _AGREE_LO) / _AGREE_SPAN
                x = 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)
                w = share * x * x * (3.0 - 2.0 * x)
            if w >= 1.0:  # the twin's 0 * u_in + u_s, exactly
                pole = _unit(_pole(sp[0], sp[1], sp[2], sr[0], L), 1e-9)
            elif w > 0:
                u_in = _unit(_pole(ip[0], ip[1], ip[2], ir[0], L), 1e-9)
                u_s = _unit(_pole(sp[0], sp[1], sp[2], sr[0], L), 1e-9)
                pole = ((1.0 - w) * u_in[0] + w * u_s[0], (1.0 - w) * u_in[1] + w * u_s[1],
                        (1.0 - w) * u_in[2] + w * u_s[2])
            else:
                pole = _pole(ip[0], ip[1], ip[2], ir[0], L)
            l1, l2 = _L1S[L], _L2S[L]
            D = (tgt[0] - hip[0], tgt[1] - hip[1], tgt[2] - hip[2])
            d = math.sqrt(D[0] * D[0] + D[1] * D[1] + D[2] * D[2])
            dd = max(d, 1e-9)
            u = (D[0] / dd, D[1] / dd, D[2] / dd)
            d = max(d, abs(l1 - l2) + 1e-3)
            if d > SOFT * (l1 + l2):  # _soft_reach written out: past SOFT of the leg, approach its length smoothly
                a_s = SOFT * (l1 + l2)
                w_s = (l1 + l2) - a_s
                d = a_s + w_s * (1.0 - math.exp(-(d - a_s) / w_s))
            pu = pole[0] * u[0] + pole[1] * u[1] + pole[2] * u[2]
            n = _unit((pole[0] - pu * u[0], pole[1] - pu * u[1], pole[2] - pu * u[2]), 1e-9)
            a_ = (l1 * l1 - l2 * l2 + d * d) / (2 * d)
            h = math.sqrt(max(l1 * l1 - a_ * a_, 0.0))
            kx, ky, kz = hip[0] + a_ * u[0] + h * n[0], hip[1] + a_ * u[1] + h * n[1], hip[2] + a_ * u[2] + h * n[2]
            r1 = _rot_between((knee[0] - hip[0], knee[1] - hip[1], knee[2] - hip[2]), (kx - hip[0], ky - hip[1], kz - hip[2]))
            shin_v = _rot(r1, (ankle[0] - knee[0], ankle[1] - knee[1], ankle[2] - knee[2]))
            r2 = _rot_between(shin_v, (hip[0] + d * u[0] - kx, hip[1] + d * u[1] - ky, hip[2] + d * u[2] - kz))
            thigh = _mul(r1, sr[0])
            shin = _mul(r2, _mul(r1, sr[1]))
            foot = feet_w[L]
            # where FK of the solved thigh and shin puts the ankle (the twin runs that FK): on the
            # hip-target line at the solved reach, as the law of cosines above made it, to rounding
            ankle_p = (hip[0] + d * u[0], hip[1] + d * u[1], hip[2] + d * u[2])
            toe_v = _rot(foot, _OFF[L][3])  # toe_now - ankle_p
            wt = W[2 * L + 1]
            lt, ft = lock[2 * L + 1], f[2 * L + 1]
            tx, ty, tz = ankle_p[0] + toe_v[0], ankle_p[1] + toe_v[1], ankle_p[2] + toe_v[2]  # toe_now
            dv = _unit((tx + wt * (lt[0] - tx) - ankle_p[0], ty + wt * (ft[1] - ty) - ankle_p[1],
                        tz + wt * (lt[2] - tz) - ankle_p[2]), 1e-9)
            y_min = min(max((floor + TOE_REST - ankle_p[1]) / _LF[L], -1.0), 1.0)
            under = dv[1] < y_min
            if under:  # a toe under its level pitches up (the horizontal part keeps its heading)
                hx, hz = _unit((dv[0], 0.0, dv[2]), 1e-9)[::2]
                k = math.sqrt(1.0 - y_min * y_min)
                dv = (hx * k, y_min, hz * k)
            if under or wt > 0:  # else dv is toe_v's own direction: the twin turns the foot by identity
                foot = _mul(_rot_between(toe_v, dv), foot)
            res += (*_conj_mul(hips_w, thigh), *_conj_mul(thigh, shin), *_conj_mul(shin, foot))
        out9 += res
    out.reshape(-1)[_out_index(N, out.shape[1])] = out9  # a flat list into flat indices: 1 us, against 4 for out[:, _OUT] = ...
    root = np.array(root, np.float64)
    if N == 1:
        root[0, 1] -= drop
    else:
        root[:, 1] -= drops
    new = _state(floor=floor, prev_t=prev_t, prev_in=prev_in, speed=tuple(speed), contact=tuple(contact),
                 lock=tuple(lock), ramp=tuple(ramp), drop=drop, stance=tuple(stance))
    return out, root, np.array(C, bool), new  # C is (N, 4): N > 0 here


__all__ = ["ground_frames_fast"]
