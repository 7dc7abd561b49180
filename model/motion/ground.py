"""Grounding after the model: the performer's foot plants, the floor and body limits.

The model owns the style; this stage owns physics (DESIGN.md section 4). Per output frame,
given the performer's input pose at the same timestamp and the styled pose:

1. Body limits (only when the style is extrapolated, strength > 1): every joint's local
   rotation stays inside the box, in log-map space around the joint's mean rotation, that
   real motion in the data reaches (`BodyLimits`, fitted by `fit_limits`), widened to hold
   the performer's own pose (this stage never clips what the performer did); the torso's tilt
   from vertical stays within the data's and the input's; the head stays above the neck.
2. Contacts, causal, on the input: a foot joint (ankle or toe) is planted while it is near
   its ground level and slow horizontally, with hysteresis (on under `contact_height` cm and
   `contact_speed` cm/s, off over `release_height` or `release_speed`) so it does not flicker.
   The floor is the input's own (the lowest its soles reach, tracked fast down and slowly up)
   or `floor_y` when set. The model predicts no contacts (its foot loss shapes its output;
   it emits no labels), so the input's are the only ones: they are the performer's real plants.
3. Locks: when a joint's contact begins, its lock is where the performer's joint is
   (horizontally) plus the style's stance, at the floor's height (so a planted foot never
   hovers). The stance is the styled feet's offset from the performer's in the performer's
   heading frame, low-passed over `stance_smooth_s` (1 s), across the heading only by default
   (`stance_ahead`): where the style puts the feet (wide, narrow), not the stride or the phase
   of its gait, which are the performer's, as the root path is.
   The free foot follows the performer's path moved by the same stance, so it lands on its
   lock. The lock's weight rises over `blend_in_s` and falls over `blend_out_s` after release,
   so nothing pops.
4. Leg IK, analytic two-bone (hip-knee-ankle), knee bending to the styled knee's side, then
   the foot turned so the toe meets its lock (or keeps the performer's foot's world orientation).
   A target beyond `drop_reach` of the leg's length lowers the hips (attack `hips_attack_s`,
   so the knee never snaps straight; released over `hips_release_s`). Every ankle and toe stays
   at or above its level over the floor.
Upper body, the Hips' height (but for that drop) and the style's timing are left as the model
made them; the root path is the input's.

Why the stance, the styled knee and the 0.995 reach (docs/grounding.md): with the legs on the
performer's plants, the performer's knee side and the hips lowered whenever the IK entered its
soft zone, the style classifier read the performer's style in the legs and hips (teacher SRA
46.9 % raw -> 18.8 % grounded on 32 validation pairs); each of the three gives some back,
together 46.9 % there. On the 64 pairs of `umsd eval`, the whole stance gave SRA 39.1 % against
the raw 43.8 % and CRA 50.0 against 56.2 %; the stance across the heading only (the default)
gives SRA 35.9 %, CRA 54.7 %, and less slide (1.67 against 2.43 cm/s).

Cost: `ground_frames` is the fast path (model/motion/ground_fast.py, plain Python floats per
frame: a live call carries one or two frames, where every NumPy call costs a microsecond
whatever its size); `ground_frames_ref` is its NumPy twin, batched over a call's frames.

Glossary: N frames in a call, J = 21 canonical joints, K = 4 foot joints (FOOT_JOINTS order:
Foot_L, Toes_L, Foot_R, Toes_R), legs L = 2.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import quat_np as qn
from .skeleton import JOINTS, NUM_JOINTS, OFFSETS, PARENTS

# legs: (hip, knee, ankle, toe) joint indices
LEGS = ((13, 14, 15, 16), (17, 18, 19, 20))
FOOT_K = (15, 16, 19, 20)  # the K foot joints in FOOT_JOINTS order
NECK, HEAD = JOINTS.index("Neck"), JOINTS.index("Head")
# height of each joint over the floor when its part of the sole is on it: measured on every
# canonical clip of the data (the ankle's and the toe joint's 1st height percentiles are
# 11.73-11.75 and 4.19-4.25 cm with the floor at y = 0); the canonical skeleton's bone lengths
# are fixed, so they hold for any input once it is on that skeleton
ANKLE_REST, TOE_REST = 11.74, 4.25
REST = np.array([ANKLE_REST, TOE_REST, ANKLE_REST, TOE_REST])
REST_L = REST.tolist()
_LEG_IDX = np.array(LEGS)  # (L, 4)
_LEG_OFFS = OFFSETS[_LEG_IDX]  # (L, 4, 3)
_L1 = np.array([np.linalg.norm(OFFSETS[k]) for _, k, _, _ in LEGS])  # (2,) thigh
_L2 = np.array([np.linalg.norm(OFFSETS[a]) for _, _, a, _ in LEGS])  # (2,) shin
_XZ = np.array([1.0, 0.0, 1.0])  # locks hold the ground-plane position; heights are the performer's
LIMITS_PATH = Path(__file__).resolve().parents[1] / "checkpoints" / "limits.json"


@dataclass(frozen=True)
class GroundSettings:
    enabled: bool = True
    floor_y: float | None = None  # cm; None: found from the input
    contact_height: float = 2.0  # cm over the joint's level: a contact can begin
    release_height: float = 2.5  # cm: a contact ends
    contact_speed: float = 15.0  # cm/s horizontal: a contact can begin
    release_speed: float = 25.0  # cm/s: a contact ends
    speed_smooth_s: float = 0.02  # one-pole time constant on the input's foot speed (mocap noise)
    blend_in_s: float = 0.1
    blend_out_s: float = 0.15
    hips_release_s: float = 0.4
    max_hips_drop: float = 20.0  # cm
    floor_rise_s: float = 10.0  # the found floor follows a rise of the input's soles this slowly
    leg_style: float = 0.0  # how much of the model's own foot path the free foot keeps, in the air
    foot_style: float = 0.0  # how much of the model's foot orientation (world) the free foot keeps
    swing_height: float = 8.0  # cm over the floor where the model's share of the free foot is whole
    hips_attack_s: float = 0.15  # the hips come down toward what reach needs with this time constant
    # the style's stance: the styled feet's offset from the performer's (heading frame), low-passed
    # over stance_smooth_s, moves every lock and the free foot's path by stance_style of it
    stance_style: float = 1.0
    # of the stance, the share along the heading: 0 keeps where the style puts the feet across
    # (wide, narrow) and leaves the stride to the performer, whose root path the output keeps; a
    # forward offset then only shifts a plant against that path (slide 2.4 -> 1.7 cm/s, CRA
    # 50.0 -> 54.7 % teacher, 57.8 -> 64.1 % student; SRA 39.1 -> 35.9, 31.2 -> 28.1: docs/grounding.md)
    stance_ahead: float = 0.0
    stance_smooth_s: float = 1.0
    pole_style: float = 1.0  # the knee bends to the styled knee's side (0: the performer's)
    # the hips come down only for a target beyond this fraction of the leg's length (the soft IK
    # falls short by up to 0.7 cm between SOFT and it); 0: SOFT, where the IK is exact
    drop_reach: float = 0.995

    def __post_init__(self) -> None:
        for k in ("contact_height", "release_height", "contact_speed", "release_speed", "speed_smooth_s",
                  "blend_in_s", "blend_out_s", "hips_release_s", "max_hips_drop", "floor_rise_s", "stance_smooth_s"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 1e4):
                raise ValueError(f"ground setting {k} must be a finite number >= 0, got {v!r}")
        if self.floor_y is not None and not (isinstance(self.floor_y, (int, float)) and abs(self.floor_y) < 1e5):
            raise ValueError(f"ground setting floor_y must be a number of cm, got {self.floor_y!r}")
        for k in ("leg_style", "foot_style", "stance_style", "stance_ahead", "pole_style", "drop_reach"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and 0 <= v <= 1):
                raise ValueError(f"ground setting {k} must be a number in [0, 1], got {v!r}")
        if self.release_height < self.contact_height or self.release_speed < self.contact_speed:
            raise ValueError("ground settings: release thresholds must not be below the contact ones")


@dataclass(frozen=True)
class GroundState:
    """One stream's grounding state (replaced, never changed in place)."""

    floor: float | None = None  # cm; the found (or set) floor
    prev_t: float | None = None
    prev_in: list | None = None  # (K, 3) input foot joints on the previous frame (nested floats)
    # tuples of Python floats, not arrays: immutable like the state, and the fast path reads and
    # writes them without a NumPy conversion (ten of those cost ~13 us; a live call is ~6 % cheaper)
    speed: tuple = (0.0,) * 4  # (K,) smoothed input speed, cm/s
    contact: tuple = (False,) * 4  # (K,)
    lock: tuple = ((0.0, 0.0, 0.0),) * 4  # (K, 3)
    ramp: tuple = (0.0,) * 4  # (K,) lock ramps in [0, 1] (weight = smoothstep)
    drop: float = 0.0  # cm the hips are lowered by
    stance: tuple | None = None  # (K, 2) smoothed styled - input foot offset, heading frame (x, z)


@dataclass(frozen=True)
class BodyLimits:
    """Per-joint ranges real motion reaches: local rotation q = mean * exp(r), r in [lo, hi]."""

    mean: np.ndarray  # (J, 4)
    lo: np.ndarray  # (J, 3) log-map box (radians); joint 0 (the Hips' world rotation) unused
    hi: np.ndarray  # (J, 3)
    tilt_max: float  # degrees: Hips -> Neck from vertical

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "lo": self.lo.tolist(), "hi": self.hi.tolist(), "tilt_max": self.tilt_max}

    @staticmethod
    def from_dict(d: dict) -> "BodyLimits":
        lim = BodyLimits(np.asarray(d["mean"], np.float64), np.asarray(d["lo"], np.float64),
                         np.asarray(d["hi"], np.float64), float(d["tilt_max"]))
        if lim.mean.shape != (NUM_JOINTS, 4) or lim.lo.shape != lim.hi.shape != (NUM_JOINTS, 3):
            raise ValueError("body limits: expected mean (21, 4), lo and hi (21, 3)")
        return lim


def load_limits(path: str | Path | None = None) -> BodyLimits | None:
    """The committed limits (model/checkpoints/limits.json), or None when the file is absent."""
    p = Path(path) if path else LIMITS_PATH
    if not p.is_file():
        return None
    return BodyLimits.from_dict(json.loads(p.read_text()))


# ---------------------------------------------------------------------------------------
# small float64 helpers (batched over leading dims)

def _norm(v: np.ndarray, axis: int = -1, keepdims: bool = False) -> np.ndarray:
    """Euclidean length: np.linalg.norm costs ~4x more on a few vectors."""
    return np.sqrt((v * v).sum(axis, keepdims=keepdims))


def qlog(q: np.ndarray) -> np.ndarray:
    """Unit quaternion (..., 4) -> rotation vector (..., 3) (axis * angle, angle in [0, pi])."""
    q = np.where(q[..., :1] < 0, -q, q)
    s = _norm(q[..., 1:], axis=-1, keepdims=True)
    ang = 2.0 * np.arctan2(s, q[..., :1])
    return q[..., 1:] * np.where(s > 1e-12, ang / np.maximum(s, 1e-12), 2.0)


def qexp(r: np.ndarray) -> np.ndarray:
    """Rotation vector (..., 3) -> unit quaternion (..., 4)."""
    a = _norm(r, axis=-1, keepdims=True)
    k = np.where(a > 1e-12, np.sin(0.5 * a) / np.maximum(a, 1e-12), 0.5)
    return np.concatenate((np.cos(0.5 * a), r * k), -1)


_C1, _C2 = [1, 2, 0], [2, 0, 1]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over (..., 3): np.cross costs ~5x more on a few vectors (axis juggling)."""
    return a[..., _C1] * b[..., _C2] - a[..., _C2] * b[..., _C1]


def rot_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The shortest rotation (..., 4) taking direction a to direction b (any lengths)."""
    a = a / np.maximum(_norm(a, axis=-1, keepdims=True), 1e-12)
    b = b / np.maximum(_norm(b, axis=-1, keepdims=True), 1e-12)
    w = 1.0 + (a * b).sum(-1, keepdims=True)
    q = np.concatenate((w, _cross(a, b)), -1)
    # opposite directions: half a turn about any axis normal to a
    flip = w[..., 0] < 1e-9
    if flip.any():
        ax = np.cross(a[flip], np.array([1.0, 0.0, 0.0]))
        weak = _norm(ax, axis=-1) < 1e-6
        ax[weak] = np.cross(a[flip][weak], np.array([0.0, 1.0, 0.0]))
        q[flip] = np.concatenate((np.zeros((ax.shape[0], 1)), ax), -1)
    return qn.normalize(q)


def leg_fk(rot: np.ndarray, root: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, J, 4) local rotations, (N, 3) Hips -> world positions (N, L, 4, 3) and world
    rotations (N, L, 4, 4) of each leg's hip, knee, ankle and toe (the toe's own rotation unused)."""
    N = rot.shape[0]
    pos = np.empty((N, 2, 4, 3))
    wr = np.empty((N, 2, 4, 4))
    chain = rot[:, _LEG_IDX]  # (N, L, 4, 4)
    p, g = np.asarray(root, np.float64)[:, None], rot[:, None, 0]  # broadcast over the legs
    for i in range(4):
        p = p + qn.rotate(g, _LEG_OFFS[:, i])
        g = qn.mul(g, chain[:, :, i])
        pos[:, :, i], wr[:, :, i] = p, g
    return pos, wr


def torso_tilt(rot: np.ndarray, root: np.ndarray) -> np.ndarray:
    """Degrees of the Hips -> Neck direction from vertical, (N,)."""
    d = _spine_dir(rot)
    return np.degrees(np.arccos(np.clip(d[:, 1], -1.0, 1.0)))


def _spine_dir(rot: np.ndarray) -> np.ndarray:
    """(N, 3) unit direction Hips -> Neck (the root position does not change it)."""
    g, p = rot[:, 0], np.zeros((rot.shape[0], 3))
    for j in (1, 2, 3):
        p = p + qn.rotate(g, OFFSETS[j])
        g = qn.mul(g, rot[:, j])
    return p / np.maximum(_norm(p, axis=-1, keepdims=True), 1e-9)


# ---------------------------------------------------------------------------------------
# body limits

def fit_limits(rots: list[np.ndarray], percentile: float = 0.5) -> BodyLimits:
    """Local rotations of real clips [(T, J, 4)] -> the ranges they reach (the `percentile`
    and 100 - `percentile` of each log-map component, so single-frame capture glitches do not
    set a limit) and the largest torso tilt (its 99.9th percentile)."""
    R = np.concatenate([np.asarray(r, np.float64) for r in rots])  # (T, J, 4)
    ref = R[0]
    R = np.where((R * ref).sum(-1, keepdims=True) < 0, -R, R)
    mean = qn.normalize(R.mean(0))  # (J, 4)
    r = qlog(qn.mul(qn.conj(mean)[None], R))  # (T, J, 3)
    lo, hi = np.percentile(r, percentile, 0), np.percentile(r, 100 - percentile, 0)
    tilt = float(np.percentile(torso_tilt(R, np.zeros((len(R), 3))), 99.9))
    return BodyLimits(mean, lo, hi, tilt)


def apply_limits(rot: np.ndarray, in_rot: np.ndarray, lim: BodyLimits) -> np.ndarray:
    """Styled local rotations (N, J, 4) -> inside the limits widened to the input's own pose."""
    out = rot.copy()
    inv = qn.conj(lim.mean)[None, 1:]
    r = qlog(qn.mul(inv, rot[:, 1:]))  # (N, J-1, 3)
    r_in = qlog(qn.mul(inv, in_rot[:, 1:]))
    lo, hi = np.minimum(lim.lo[None, 1:], r_in), np.maximum(lim.hi[None, 1:], r_in)
    clipped = np.clip(r, lo, hi)
    moved = (clipped != r).any(-1)  # (N, J-1): leave untouched joints bit for bit
    if moved.any():
        q = qn.mul(lim.mean[None, 1:], qexp(clipped))
        out[:, 1:][moved] = q[moved]
    # torso tilt: turn the Hips about the horizontal axis until Hips -> Neck is within range
    allowed = np.radians(np.maximum(lim.tilt_max, torso_tilt(in_rot, None)))  # (N,)
    d = _spine_dir(out)
    tilt = np.arccos(np.clip(d[:, 1], -1.0, 1.0))
    over = tilt > allowed + 1e-9
    if over.any():
        h = d[over].copy()
        h[:, 1] = 0.0
        h /= np.maximum(_norm(h, axis=-1, keepdims=True), 1e-9)
        want = h * np.sin(allowed[over])[:, None]
        want[:, 1] = np.cos(allowed[over])
        out[over, 0] = qn.mul(rot_between(d[over], want), out[over, 0])
    # head above neck: the Neck -> Head bone may not point below the horizontal
    g = out[:, 0]
    for j in (1, 2, 3):
        g = qn.mul(g, out[:, j])
    hd = qn.rotate(g, OFFSETS[HEAD]) + np.zeros((len(out), 1))  # (N, 3) Neck -> Head, world
    low = hd[:, 1] < 0.2 * _norm(hd, axis=-1)
    if low.any():
        v = hd[low]
        n = _norm(v, axis=-1, keepdims=True)
        h = v.copy()
        h[:, 1] = 0.0
        h /= np.maximum(_norm(h, axis=-1, keepdims=True), 1e-9)
        want = h * math.sqrt(1 - 0.2 ** 2)
        want[:, 1] = 0.2
        fix = rot_between(v / n, want)  # world rotation; applied in the Neck's parent frame
        gp = qn.mul(g[low], qn.conj(out[low, NECK]))  # the Neck's parent world rotation
        out[low, NECK] = qn.mul(qn.mul(qn.conj(gp), qn.mul(fix, gp)), out[low, NECK])
    return out


# ---------------------------------------------------------------------------------------
# leg IK

# The direction a knee bends, in its thigh's frame, per leg (left, right): the mean over the
# training clips' bent knees (over 8 cm off the hip-ankle line) of that offset's direction, in
# the hip joint's world frame. 95 % of those frames bend within 16 deg of it (99 %: 33 deg);
# tests/test_motion_ground.py recomputes it from the data.
KNEE_HINGE = np.array([[0.3411, 0.0, 0.9400], [-0.3492, 0.0, -0.9370]])
HINGE_CM = 10.0  # its weight in knee_pole: a bent knee's own side wins, a straight leg's hinge decides
# The styled knee's side is the IK's only while the styled leg points where the IK sends it: its
# hip -> ankle within POLE_AGREE[0] of hip -> target fully, beyond POLE_AGREE[1] not at all (then
# the performer's, whose leg does reach there). A model that put a kicking foot back on the floor
# left a bent knee pointing anywhere round the raised leg the IK rebuilt (40 cm knee jumps a frame).
POLE_AGREE = (math.cos(math.radians(20.0)), math.cos(math.radians(50.0)))


def knee_pole(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, thigh: np.ndarray) -> np.ndarray:
    """The side a knee bends to (..., L, 3) from world hip, knee, ankle (..., L, 3) and the thigh's
    world rotation (..., L, 4): where the knee stands off the hip-ankle line, plus HINGE_CM of the
    hinge's direction (KNEE_HINGE turned by the thigh). A straight leg has no side of its own: its
    knee wanders a few cm either side of the line, and a kicking or dancing leg that crossed it
    swung the solved knee 40 cm round the leg in one frame. The hinge turns with the thigh, so
    it is continuous, and it is where a real knee bends."""
    return (knee - 0.5 * (hip + ankle)) + HINGE_CM * qn.rotate(thigh, KNEE_HINGE)


SOFT = 0.97  # soft IK starts at this fraction of the leg's length


def soft_reach(d: np.ndarray, L: np.ndarray) -> np.ndarray:
    """Soft IK: the distance the leg is solved for. Above SOFT * L it approaches L smoothly and
    never gets there, so the knee slows down as the leg straightens instead of snapping straight
    (the knee's offset from the hip-ankle line changes infinitely fast at full extension); the
    ankle falls short by at most (1 - SOFT) L / e, 0.9 cm on this rig at a straight input leg."""
    a = SOFT * L
    w = L - a
    return np.where(d > a, a + w * (1.0 - np.exp(-(d - a) / w)), d)


def two_bone_ik(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, target: np.ndarray,
                l1: np.ndarray, l2: np.ndarray, pole: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Analytic two-bone IK, batched over (...): world hip, knee, ankle of the current pose and
    the ankle's target (..., 3), the side the knee bends to (`knee_pole`) -> world rotations (..., 4) to apply to the thigh and, after it,
    to the shin. The knee stays in the plane of hip, target and the current knee; an unreachable
    target is met as nearly as the leg allows (straight, 1 mm short, never stretched)."""
    D = target - hip
    d = _norm(D, axis=-1, keepdims=True)
    u = D / np.maximum(d, 1e-9)
    d = soft_reach(np.maximum(d, np.abs(l1 - l2)[..., None] + 1e-3), (l1 + l2)[..., None])
    n = pole - (pole * u).sum(-1, keepdims=True) * u
    n = n / np.maximum(_norm(n, axis=-1, keepdims=True), 1e-9)
    a = (l1[..., None] ** 2 - l2[..., None] ** 2 + d ** 2) / (2 * d)
    h = np.sqrt(np.maximum(l1[..., None] ** 2 - a ** 2, 0.0))
    k_new = hip + a * u + h * n
    r1 = rot_between(knee - hip, k_new - hip)
    shin = qn.rotate(r1, ankle - knee)
    r2 = rot_between(shin, hip + d * u - k_new)
    return r1, r2


# ---------------------------------------------------------------------------------------
# the stage

def init_state(settings: GroundSettings | None = None) -> GroundState:
    s = settings or GroundSettings()
    return GroundState(floor=None if s.floor_y is None else float(s.floor_y))


def ground_frames(t: np.ndarray, in_rot: np.ndarray, in_root: np.ndarray, rot: np.ndarray, root: np.ndarray,
                  st: GroundState, settings: GroundSettings | None = None, limits: BodyLimits | None = None,
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, GroundState]:
    """One call's frames, in time order: t (N,), the input pose (N, J, 4) + (N, 3) and the styled
    pose at the same timestamps -> grounded (rot (N, J, 4), root (N, 3)), the input's contacts
    (N, K) bool and the new state. `limits` given = the style is extrapolated (strength > 1).

    The fast path (model/motion/ground_fast.py: scalar per frame, ~10x cheaper on the one or two
    frames a live call carries); `ground_frames_ref` is its NumPy twin, batched over the frames."""
    from .ground_fast import ground_frames_fast

    return ground_frames_fast(t, in_rot, in_root, rot, root, st, settings, limits)


def _heading_frame(in_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin (N,) of the performer's heading (the yaw of the Hips)."""
    yaw = qn.heading_angle(in_rot[:, 0])
    return np.cos(yaw), np.sin(yaw)


def ground_frames_ref(t: np.ndarray, in_rot: np.ndarray, in_root: np.ndarray, rot: np.ndarray, root: np.ndarray,
                      st: GroundState, settings: GroundSettings | None = None, limits: BodyLimits | None = None,
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, GroundState]:
    """The reference twin of `ground_frames`: the same stage, NumPy float64 batched over the
    call's frames (only the contacts, locks, stance and hips filters loop per frame)."""
    s = settings or GroundSettings()
    N = len(t)
    if N == 0 or not s.enabled:
        return rot, root, np.zeros((N, 4), bool), st
    in_rot = np.asarray(in_rot, np.float64)
    rot = np.asarray(rot, np.float64)
    root = np.array(root, np.float64)  # a copy: the Hips drop changes it
    if limits is not None:
        rot = apply_limits(rot, in_rot, limits)
    both_p, both_r = leg_fk(np.concatenate((in_rot, rot)), np.concatenate((np.asarray(in_root, np.float64), root)))
    in_pos, in_wr, pos, wr = both_p[:N], both_r[:N], both_p[N:], both_r[N:]  # (N, L, 4, 3), (N, L, 4, 4)
    in_feet = in_pos[:, :, 2:].reshape(N, 4, 3)  # (N, K, 3) FOOT_K order
    # the stance: the styled feet's offset from the performer's in the performer's heading frame
    # (x across, z ahead), low-passed (stance_smooth_s) so what is kept is where the style puts
    # the feet (wide, narrow, toes out, a foot ahead), not its gait's phase, which is its own
    cy, sy = _heading_frame(in_rot)  # (N,)
    dw = pos[:, :, 2:].reshape(N, 4, 3) - in_feet  # (N, K, 3)
    d_loc = np.stack((cy[:, None] * dw[..., 0] - sy[:, None] * dw[..., 2],
                      sy[:, None] * dw[..., 0] + cy[:, None] * dw[..., 2]), -1).tolist()  # (N, K, 2)

    # 1. per frame, in order (scalar work: each frame's contacts depend on the last's)
    floor, prev_t, prev_in = st.floor, st.prev_t, st.prev_in
    speed, contact, lock, ramp = list(st.speed), list(st.contact), np.array(st.lock, np.float64), list(st.ramp)
    stance = None if st.stance is None else [list(x) for x in st.stance]
    fixed_floor = s.floor_y is not None
    a_speed = None if s.speed_smooth_s <= 0 else s.speed_smooth_s
    keep = s.stance_style
    W = np.empty((N, 4))
    LOCK = np.empty((N, 4, 3))
    C = np.empty((N, 4), bool)
    FLOOR = np.empty(N)
    DT = np.empty(N)
    OFF = np.zeros((N, 4, 3))  # (N, K, 3) the kept stance, world (x, z)
    F = in_feet.tolist()  # Python floats: cheaper than NumPy on 4 joints at a time
    T = np.asarray(t, np.float64).tolist()
    for i in range(N):
        f = F[i]
        dt = 1.0 / 60.0 if prev_t is None else max(T[i] - prev_t, 1e-4)
        if not fixed_floor:
            sole = min(f[k][1] - REST_L[k] for k in range(4))  # the lowest the input's soles are
            if floor is None or sole < floor:
                floor = sole if floor is None else floor + 0.5 * (sole - floor)
            else:
                floor += (sole - floor) * min(1.0, dt / s.floor_rise_s)
        a = 1.0 if a_speed is None else 1.0 - math.exp(-dt / a_speed)
        rate_in = 1.0 if s.blend_in_s <= 0 else dt / s.blend_in_s
        rate_out = 1.0 if s.blend_out_s <= 0 else dt / s.blend_out_s
        # a stream starts on the first frame's stance (a standing performer keeps the style's at once)
        a_st = 1.0 if stance is None or s.stance_smooth_s <= 0 else 1.0 - math.exp(-dt / s.stance_smooth_s)
        stance = [[0.0, 0.0] for _ in range(4)] if stance is None else stance
        c_, s_ = cy[i], sy[i]
        for k in range(4):
            sx, sz = stance[k]
            sx += a_st * (d_loc[i][k][0] - sx)
            sz += a_st * (d_loc[i][k][1] - sz)
            stance[k] = [sx, sz]
            az = s.stance_ahead * sz
            ox, oz = keep * (c_ * sx + s_ * az), keep * (c_ * az - s_ * sx)  # back to world
            OFF[i, k, 0], OFF[i, k, 2] = ox, oz
            if prev_in is not None:
                v = math.hypot(f[k][0] - prev_in[k][0], f[k][2] - prev_in[k][2]) / dt
                speed[k] += a * (v - speed[k])
            height = f[k][1] - (floor + REST_L[k])
            # the stream's first frame has no speed yet: a foot at its level then counts as planted
            on = height < s.contact_height and speed[k] < s.contact_speed
            if on and not contact[k]:  # a plant begins: lock it where the performer's foot is, plus the stance
                lock[k] = (f[k][0] + ox, floor + REST_L[k], f[k][2] + oz)  # on the floor: it never hovers
            contact[k] = (contact[k] or on) and not (height > s.release_height or speed[k] > s.release_speed)
            ramp[k] = min(ramp[k] + rate_in, 1.0) if contact[k] else max(ramp[k] - rate_out, 0.0)
        W[i], C[i], LOCK[i], FLOOR[i], DT[i] = ramp, contact, lock, floor, dt
        prev_t, prev_in = T[i], f
    W = W * W * (3.0 - 2.0 * W)  # smoothstep: a lock eases in and out (no kink)
    # the free foot: the performer's path moved by the stance, plus leg_style of the model's
    # remaining difference, but only in the air: the share fades to 0 as the performer's foot
    # comes down within swing_height of the floor, so the foot arrives where its lock will be
    above = (in_feet[..., 1] - (FLOOR[:, None] + REST)).reshape(N, 2, 2).min(-1)  # (N, L) cm
    u = np.clip(above / max(s.swing_height, 1e-6), 0.0, 1.0)
    air = u * u * (3.0 - 2.0 * u)  # (N, L)
    b = (s.leg_style * air)[..., None, None]  # (N, L, 1, 1)
    base = (in_feet + OFF).reshape(N, 2, 2, 3)
    feet = (base + b * (pos[:, :, 2:] - base)).reshape(N, 4, 3)
    fb = s.foot_style * air
    foot_w = qn.slerp(in_wr[:, :, 2], wr[:, :, 2], fb[..., None]) if s.foot_style > 0 else in_wr[:, :, 2]
    # 2. the ankle targets (world, whatever the hips do), then how far the hips must come down
    # for them (attack and release filtered per frame, in order)
    tgt = _ankle_targets(feet, in_feet, LOCK, W, FLOOR)  # (N, L, 3)
    need = _hips_drop(pos[:, :, 0], tgt, np.maximum(W[:, [0, 2]], W[:, [1, 3]]), s.drop_reach).tolist()  # (N,)
    drop = st.drop if st.prev_t is not None else need[0]  # a stream starts where reach needs it
    DROP = np.empty(N)
    for i in range(N):
        tau = s.hips_attack_s if need[i] > drop else s.hips_release_s
        drop = min(drop + (need[i] - drop) * (1.0 if tau <= 0 else 1.0 - math.exp(-DT[i] / tau)), s.max_hips_drop)
        DROP[i] = drop
    # apply: hips down, then the legs
    root[:, 1] -= DROP
    pos = pos - np.concatenate((np.zeros((N, 1)), DROP[:, None], np.zeros((N, 1))), 1)[:, None, None, :]
    floors = FLOOR
    out = rot.copy()
    hipw, kw, aw = pos[:, :, 0], pos[:, :, 1], pos[:, :, 2]
    # the knee bends to the side the styled knee does, blended with the performer's by pole_style
    # (unit poles, so neither wins by its length)
    pole = _blend_pole(knee_pole(*(in_pos[:, :, i] for i in range(3)), in_wr[:, :, 0]),
                       knee_pole(*(pos[:, :, i] for i in range(3)), wr[:, :, 0]),
                       s.pole_style * pole_agreement(aw - hipw, tgt - hipw))
    r1, r2 = two_bone_ik(hipw, kw, aw, tgt, _L1, _L2, pole)
    thigh = qn.mul(r1, wr[:, :, 0])  # (N, L, 4) world
    shin = qn.mul(r2, qn.mul(r1, wr[:, :, 1]))
    foot = foot_w  # keep the free foot's world orientation ...
    knee_p = hipw + qn.rotate(thigh, _LEG_OFFS[:, 1])
    ankle_p = knee_p + qn.rotate(shin, _LEG_OFFS[:, 2])
    toe_off = _LEG_OFFS[:, 3]  # (L, 3)
    toe_now = ankle_p + qn.rotate(foot, toe_off)
    wt = W[:, [1, 3]]  # (N, L) toe lock weights
    # ... unless the toe is locked: then it aims at its lock, at the performer's toe height
    lock_t = LOCK[:, [1, 3]] * _XZ + in_feet[:, [1, 3]] * (1.0 - _XZ)
    toe_want = toe_now + wt[..., None] * (lock_t - toe_now)
    d = toe_want - ankle_p
    d /= np.maximum(_norm(d, axis=-1, keepdims=True), 1e-9)  # (N, L, 3) the toe's direction
    # the floor: a toe under its level pitches up (the horizontal part keeps its heading)
    lf = _norm(toe_off, axis=-1)  # (N, L) foot length
    y_min = np.clip((floors[:, None] + TOE_REST - ankle_p[..., 1]) / lf, -1.0, 1.0)
    under = d[..., 1] < y_min
    if under.any():
        h = d[under].copy()
        h[:, 1] = 0.0
        h /= np.maximum(_norm(h, axis=-1, keepdims=True), 1e-9)
        y = y_min[under]
        h *= np.sqrt(1.0 - y * y)[:, None]
        h[:, 1] = y
        d[under] = h
    foot = qn.mul(rot_between(toe_now - ankle_p, d), foot)
    hips_w = rot[:, 0]
    for L, (hj, kj, aj, _) in enumerate(LEGS):
        out[:, hj] = qn.mul(qn.conj(hips_w), thigh[:, L])
        out[:, kj] = qn.mul(qn.conj(thigh[:, L]), shin[:, L])
        out[:, aj] = qn.mul(qn.conj(shin[:, L]), foot[:, L])
    new = replace(st, floor=floor, prev_t=prev_t, prev_in=prev_in, speed=tuple(speed),
                  contact=tuple(contact), lock=tuple(map(tuple, lock.tolist())), ramp=tuple(ramp), drop=drop,
                  stance=tuple(map(tuple, stance)))
    return out, root, C, new


def pole_agreement(leg: np.ndarray, want: np.ndarray) -> np.ndarray:
    """(..., 3) the styled leg's hip -> ankle and the IK's hip -> target -> (...) in [0, 1]: how
    much the styled knee's side counts (POLE_AGREE, smoothstep in the cosine)."""
    c = (leg * want).sum(-1) / np.maximum(_norm(leg, axis=-1) * _norm(want, axis=-1), 1e-9)
    x = np.clip((c - POLE_AGREE[1]) / (POLE_AGREE[0] - POLE_AGREE[1]), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _blend_pole(p_in: np.ndarray, p_sty: np.ndarray, share) -> np.ndarray:
    """Knee poles (..., 3) of the performer and of the styled pose, the styled one's share (a
    number or (...)) -> the one the IK uses (unit poles, so neither wins by its length)."""
    share = np.asarray(share, np.float64)[..., None]
    u_in = p_in / np.maximum(_norm(p_in, axis=-1, keepdims=True), 1e-9)
    u_sty = p_sty / np.maximum(_norm(p_sty, axis=-1, keepdims=True), 1e-9)
    return (1.0 - share) * u_in + share * u_sty


def _ankle_targets(feet: np.ndarray, in_feet: np.ndarray, lock: np.ndarray, w: np.ndarray, floor) -> np.ndarray:
    """Styled and input foot joints (N, K, 3), locks (N, K, 3), weights (N, K), floor (N,) or
    scalar -> ankle targets (N, L, 3): held at a locked ankle (heel strike), then pinned at a
    locked toe with the performer's foot roll (the input's ankle over its toe: the heel rises
    as the performer's does), never under the ankle's level."""
    A = feet[:, [0, 2]]  # (N, L, 3)
    wa, wt = w[:, [0, 2], None], w[:, [1, 3], None]
    pivot = lock[:, [1, 3]] * _XZ + (in_feet[:, [0, 2]] - in_feet[:, [1, 3]] * _XZ)
    tgt = A + wa * (lock[:, [0, 2]] - A) * _XZ
    tgt = tgt + wt * (pivot - tgt)  # a locked toe wins: the foot rolls about it as the heel lifts
    fl = np.broadcast_to(np.asarray(floor, np.float64), (feet.shape[0],))
    tgt[..., 1] = np.maximum(tgt[..., 1], fl[:, None] + ANKLE_REST)
    return tgt


def _hips_drop(hip: np.ndarray, tgt: np.ndarray, w: np.ndarray, frac: float = 0.0) -> np.ndarray:
    """Hips (N, L, 3), ankle targets (N, L, 3), lock weights (N, L) -> how far (N,) cm the hips
    must come down for each locked ankle target to be in reach (weighted by its lock)."""
    v = tgt - hip
    # inside the soft IK's exact zone (it falls short by < 0.1 mm 2 mm into its soft zone), so a
    # planted foot does not slide as the performer's leg straightens at push-off
    reach = SOFT * (_L1 + _L2) + 0.2 if frac <= 0 else frac * (_L1 + _L2)  # (L,)
    h2 = v[..., 0] ** 2 + v[..., 2] ** 2
    dy = -np.sqrt(np.maximum(reach * reach - h2, 0.0)) - v[..., 1]  # > 0: lower the hip by dy
    far = (v * v).sum(-1) > reach * reach
    return (np.where(far & (w > 0), w * dy, 0.0)).max(-1).clip(0.0)


def ground_motion(in_rot: np.ndarray, in_root: np.ndarray, rot: np.ndarray, root: np.ndarray, fps: float,
                  settings: GroundSettings | None = None, limits: BodyLimits | None = None):
    """A whole clip at once (offline paths): the same causal stage over every frame.
    Returns (rot (T, J, 4), root (T, 3), contacts (T, K))."""
    s = settings or GroundSettings()
    t = np.arange(len(rot)) / float(fps)
    r, p, c, _ = ground_frames(t, in_rot, in_root, rot, root, init_state(s), s, limits)
    return r, p, c


__all__ = ["GroundSettings", "GroundState", "BodyLimits", "init_state", "ground_frames", "ground_frames_ref", "ground_motion",
           "fit_limits", "apply_limits", "load_limits", "two_bone_ik", "knee_pole", "pole_agreement", "KNEE_HINGE",
           "leg_fk", "torso_tilt", "LIMITS_PATH"]


def main(argv=None) -> int:
    """`python -m umsd_live.model.motion.ground --out model/checkpoints/limits.json`: fit the body
    limits on the training split of the data ($UMSD_DATA, default ../shared/data)."""
    import argparse

    from .dataset import load_dataset
    from .features import decode

    p = argparse.ArgumentParser(description="fit the grounding stage's body limits on the training clips")
    p.add_argument("--data", help="data folder (default $UMSD_DATA or ../shared/data)")
    p.add_argument("--out", default=str(LIMITS_PATH))
    p.add_argument("--percentile", type=float, default=0.5)
    a = p.parse_args(argv)
    ds = load_dataset(a.data)
    idx = ds.indices("train")
    lim = fit_limits([decode(ds.features[i]).rot for i in idx], a.percentile)
    Path(a.out).write_text(json.dumps({**lim.to_dict(), "clips": len(idx), "percentile": a.percentile,
                                       "command": "python -m umsd_live.model.motion.ground --out " + a.out}) + "\n")
    print(f"body limits from {len(idx)} training clips: torso tilt up to {lim.tilt_max:.1f} deg -> {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
