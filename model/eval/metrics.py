"""Quality metrics for stylised motion (paper 4.2, plus what streaming needs).

Distribution metrics work on per-clip feature vectors from the motion feature extractor
(model/eval/classifiers.py), the way FID/KID work on Inception features:

  - FMD, Frechet Motion Distance (FID, Heusel et al. 2017): ||mu_a - mu_b||^2 +
    Tr(S_a + S_b - 2 (S_a S_b)^1/2) of Gaussians fitted to the two feature sets.
  - KMD, Kernel Motion Distance (KID, Binkowski et al. 2018): the unbiased MMD^2 with the
    cubic polynomial kernel k(x, y) = (x.y / D + 1)^3. Reported x 1 (raw MMD^2).
  - Diversity (Aberman et al. 2020 / MCM-LDM): mean Euclidean feature distance between
    pairs of generated samples; all distinct pairs when there are few samples (the
    expectation of "random pairs", without sampling noise).

Physical metrics work on world joint positions (T, J, 3) in centimetres:

  - foot skating: mean horizontal speed (cm/s) of the ankle and toe joints over steps
    where the joint is on the ground at both ends: height within FOOT_CONTACT_MARGIN of the
    joint's own ground level in the clip (its 5th height percentile, as model/motion/contacts.py
    does, so a clip that floats a little still has contacts) and its horizontal speed below
    SWING_SPEED. That bound only drops the swing: on this data the toes pass within 2.5 cm
    of the floor at 350-420 cm/s mid-swing, while planted feet move 0-15 cm/s; the training
    labels' 30 cm/s bound would hide exactly the sliding this measures. Blind spot: a foot
    dragged along the floor faster than SWING_SPEED counts as swinging;
  - jerk: mean magnitude of the third time derivative of joint positions (m/s^3);
  - seam jerk ratio: mean jerk of the samples whose stencil straddles a window boundary /
    mean jerk of all other samples (1.0 = seams invisible).

Grounding metrics compare an output with its input (the content clip the performer gave),
frame by frame where both have the input's timeline, on the toe joints (Toes_L, Toes_R):

  - planted: a toe is planted on a frame when it moves under PLANT_SPEED (20 cm/s)
    horizontally (central differences) while within PLANT_HEIGHT (3 cm) of the floor. The
    floor is the input clip's toe level: the TOE_FLOOR_PERCENTILE (5th) percentile of its
    per-frame lowest toe. On the Bandai data the floor plane is y = 0 and a resting toe joint
    sits 4.25 cm above it (4.8-5.0 in the youthful and feminine takes, which walk on the ball
    of the foot), so the level is measured, not assumed, and the output is held to the
    input's floor: a floating foot is not planted. The planted fraction is over toe-frames
    (the mean of the two toes' fractions): a real walk plants 0.43-0.56 of them (a frame with
    either toe planted is 0.83-1.0 of a walk, which saturates and hides one sliding foot; it
    is kept beside as `either`). A real run plants 0.25-0.9 (an elderly "run" walks);
  - foot slide while planted: mean horizontal toe speed (cm/s) over the toe-frames where the
    INPUT's toe is planted: does the styled foot slide where the performer's is planted.
    Real takes slide 2-10 cm/s there (the toe rolls over at lift-off);
  - lowest toe: the output's lowest toe height over all frames minus the input's toe level
    (cm; below 0 sinks deeper than the performer's resting toe, -4.25 is the toe joint at
    y = 0 on Bandai clips);
  - liveliness spreads: the toes' height std over time and the hands' RMS spread about their
    mean in the body frame (root-relative, heading-free); a still pose has 0;
  - posture (for extrapolated strength): the fraction of frames with the Head above the
    Neck, and the tilt of Hips -> Neck from vertical (degrees).

Glossary: T frames, J joints, D feature width, N samples.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from umsd_live.model.motion.features import D_MOTION, decode_tensor, from_vector
from umsd_live.model.motion.fk import forward_kinematics
from umsd_live.model.motion.skeleton import FOOT_JOINTS, JOINTS, LEFT_HIP, OFFSETS, PARENTS, RIGHT_HIP

FOOT_CONTACT_MARGIN = 2.5  # cm above the joint's ground level still counts as planted
GROUND_PERCENTILE = 5.0  # the joint's ground level in a clip (ignores single-frame dips)
SWING_SPEED = 100.0  # cm/s: faster than this near the floor is a swing passing low, not a plant
PLANT_SPEED = 20.0  # cm/s horizontal: under this near the floor a toe is planted
PLANT_HEIGHT = 3.0  # cm above the input's toe level
TOE_FLOOR_PERCENTILE = 5.0
TOE_JOINTS = [JOINTS.index("Toes_L"), JOINTS.index("Toes_R")]
HAND_JOINTS = [JOINTS.index("Hand_L"), JOINTS.index("Hand_R")]
LEG_IK_JOINTS = [JOINTS.index(f"{n}_{s}") for s in "LR" for n in ("LowerLeg", "Foot", "Toes")]  # what the IK moves
HIPS, NECK, HEAD = JOINTS.index("Hips"), JOINTS.index("Neck"), JOINTS.index("Head")


# ---------------------------------------------------------------------------------------
# distribution metrics on features (N, D)

def _check_feats(a: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] < 2:
        raise ValueError(f"{name}: need features (N >= 2, D), got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name}: features contain NaN/inf")
    return a


def _sqrtm_psd(s: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh(s)
    return (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """FMD between feature sets a (N, D) and b (M, D).

    Tr((S_a S_b)^1/2) is computed as sum sqrt(eig(S_a^1/2 S_b S_a^1/2)): that matrix is
    symmetric PSD with the same eigenvalues as S_a S_b, so eigh is exact and stable and no
    scipy.linalg.sqrtm (complex round-off) is needed.
    """
    a, b = _check_feats(a, "frechet_distance a"), _check_feats(b, "frechet_distance b")
    mu_a, mu_b = a.mean(0), b.mean(0)
    s_a, s_b = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    s_a, s_b = np.atleast_2d(s_a), np.atleast_2d(s_b)
    r = _sqrtm_psd(s_a)
    m = r @ s_b @ r
    tr_sqrt = np.sqrt(np.clip(np.linalg.eigvalsh((m + m.T) / 2), 0.0, None)).sum()
    d = float(((mu_a - mu_b) ** 2).sum() + np.trace(s_a) + np.trace(s_b) - 2.0 * tr_sqrt)
    return max(d, 0.0)


def kernel_distance(a: np.ndarray, b: np.ndarray, degree: int = 3, coef: float = 1.0) -> float:
    """KMD: unbiased MMD^2 between a (N, D) and b (M, D), polynomial kernel (x.y/D + coef)^degree.

    Unbiased means the diagonal k(x, x) terms are left out, so the value can dip slightly
    below 0 for two samples of one distribution (KID behaves the same way).
    """
    a, b = _check_feats(a, "kernel_distance a"), _check_feats(b, "kernel_distance b")
    d = a.shape[1]
    k_aa = (a @ a.T / d + coef) ** degree
    k_bb = (b @ b.T / d + coef) ** degree
    k_ab = (a @ b.T / d + coef) ** degree
    n, m = a.shape[0], b.shape[0]
    s_aa = (k_aa.sum() - np.trace(k_aa)) / (n * (n - 1))
    s_bb = (k_bb.sum() - np.trace(k_bb)) / (m * (m - 1))
    return float(s_aa + s_bb - 2.0 * k_ab.mean())


def diversity(feats: np.ndarray, max_pairs: int = 20000, seed: int = 0) -> float:
    """Mean Euclidean distance between distinct pairs of feature vectors (N, D).

    All N(N-1)/2 pairs when that is at most max_pairs, else max_pairs pairs drawn with a
    fixed seed (deterministic either way).
    """
    f = _check_feats(feats, "diversity")
    n = f.shape[0]
    if n * (n - 1) // 2 <= max_pairs:
        i, j = np.triu_indices(n, 1)
    else:
        rng = np.random.default_rng(seed)
        i = rng.integers(0, n, max_pairs)
        j = (i + rng.integers(1, n, max_pairs)) % n  # never i == j
    return float(np.linalg.norm(f[i] - f[j], axis=-1).mean())


def accuracy(pred: np.ndarray, target: np.ndarray) -> float:
    pred, target = np.asarray(pred), np.asarray(target)
    if pred.shape != target.shape or pred.size == 0:
        raise ValueError(f"accuracy: pred {pred.shape} and target {target.shape} must match and be non-empty")
    return float((pred == target).mean())


def balanced_accuracy(pred: np.ndarray, target: np.ndarray) -> float:
    """Mean per-class recall over the classes present in target (chance = 1 / classes)."""
    pred, target = np.asarray(pred), np.asarray(target)
    return float(np.mean([(pred[target == c] == c).mean() for c in np.unique(target)]))


# ---------------------------------------------------------------------------------------
# physical metrics on positions (T, J, 3), cm

def world_positions(x: np.ndarray | torch.Tensor) -> np.ndarray:
    """Raw motion vector (T, D_MOTION) -> world joint positions (T, J, 3) float64, cm.

    The root track is integrated from the origin facing +Z: speeds and jerk do not depend
    on where the clip starts.
    """
    x = torch.as_tensor(np.asarray(x, dtype=np.float64))
    if x.ndim != 2 or x.shape[1] != D_MOTION:
        raise ValueError(f"world_positions: expected (T, {D_MOTION}) motion, got {tuple(x.shape)}")
    rot, root = from_vector(x)  # (T, J, 4), (T, 4)
    wrot, hips = decode_tensor(rot, root)  # (T, J, 4), (T, 3)
    pos, _ = forward_kinematics(wrot, torch.from_numpy(OFFSETS), PARENTS, hips)
    return pos.numpy()


def foot_skate(pos: np.ndarray, fps: float) -> float:
    """Mean horizontal speed (cm/s) of planted foot joints; 0.0 when no foot is ever planted."""
    pos = np.asarray(pos, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1] != len(JOINTS):
        raise ValueError(f"foot_skate: expected positions (T, {len(JOINTS)}, 3), got {pos.shape}")
    if pos.shape[0] < 2:
        return 0.0
    feet = pos[:, FOOT_JOINTS]  # (T, 4, 3)
    ground = np.percentile(feet[:, :, 1], GROUND_PERCENTILE, axis=0)  # (4,)
    low = feet[:, :, 1] < ground + FOOT_CONTACT_MARGIN  # (T, 4)
    speed = np.linalg.norm(np.diff(feet[:, :, [0, 2]], axis=0), axis=-1) * fps  # (T-1, 4)
    contact = low[1:] & low[:-1] & (speed < SWING_SPEED)  # planted at both ends of the step
    if not contact.any():
        return 0.0
    return float(speed[contact].mean())


def jerk_per_frame(pos: np.ndarray, fps: float) -> np.ndarray:
    """(T, J, 3) cm -> (T-3,) mean joint jerk magnitude (m/s^3); sample i spans frames i..i+3."""
    pos = np.asarray(pos, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[-1] != 3:
        raise ValueError(f"jerk: expected positions (T, J, 3), got {pos.shape}")
    if pos.shape[0] < 4:
        return np.zeros(0)
    d3 = np.diff(pos, n=3, axis=0) * fps ** 3 / 100.0  # (T-3, J, 3) m/s^3
    return np.linalg.norm(d3, axis=-1).mean(-1)


def mean_jerk(pos: np.ndarray, fps: float) -> float:
    """Mean jerk magnitude (m/s^3); 0.0 for clips under 4 frames (no third difference)."""
    j = jerk_per_frame(pos, fps)
    return float(j.mean()) if j.size else 0.0


def seam_jerk_ratio(positions: np.ndarray, boundaries: list[int], fps: float) -> float:
    """Mean jerk at window boundaries / mean jerk elsewhere.

    A boundary b is the first frame of a new window, so the jump (if any) lies between
    frames b-1 and b; the jerk samples whose 4-frame stencil i..i+3 contains both are
    i = b-3 .. b-1, and those are the "seam" samples. Boundaries too close to either end
    of the clip keep only the samples that exist. Returns nan when either set is empty.
    """
    j = jerk_per_frame(positions, fps)  # (T-3,)
    seam = np.zeros(j.shape[0], dtype=bool)
    for b in boundaries:
        b = int(b)
        lo, hi = max(b - 3, 0), min(b - 1, j.shape[0] - 1)
        if lo <= hi:
            seam[lo:hi + 1] = True
    if not seam.any() or seam.all():
        return float("nan")
    inside = j[~seam].mean()
    return float(j[seam].mean() / max(inside, 1e-12))


# ---------------------------------------------------------------------------------------
# grounding metrics on positions (T, J, 3), cm: output against its input

def _check_pos(pos: np.ndarray, name: str) -> np.ndarray:
    pos = np.asarray(pos, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (len(JOINTS), 3) or pos.shape[0] < 1:
        raise ValueError(f"{name}: expected positions (T >= 1, {len(JOINTS)}, 3), got {pos.shape}")
    return pos


def toe_floor(pos: np.ndarray) -> float:
    """The clip's toe level (cm): the 5th percentile of the per-frame lowest toe height."""
    pos = _check_pos(pos, "toe_floor")
    return float(np.percentile(pos[:, TOE_JOINTS, 1].min(1), TOE_FLOOR_PERCENTILE))


def toe_speed(pos: np.ndarray, fps: float) -> np.ndarray:
    """(T, J, 3) -> (T, 2) horizontal toe speed (cm/s), central differences (one-sided at the ends)."""
    pos = _check_pos(pos, "toe_speed")
    if pos.shape[0] < 2:
        return np.zeros((pos.shape[0], 2))
    v = np.gradient(pos[:, TOE_JOINTS][..., [0, 2]], axis=0) * fps  # (T, 2, 2) cm/s
    return np.linalg.norm(v, axis=-1)


def planted_toes(pos: np.ndarray, fps: float, floor: float | None = None) -> np.ndarray:
    """(T, J, 3) -> (T, 2) bool: toe slower than PLANT_SPEED and within PLANT_HEIGHT of floor
    (default: the clip's own toe level; pass the input's to hold an output to it)."""
    pos = _check_pos(pos, "planted_toes")
    floor = toe_floor(pos) if floor is None else float(floor)
    return (toe_speed(pos, fps) < PLANT_SPEED) & (pos[:, TOE_JOINTS, 1] < floor + PLANT_HEIGHT)


def planted_fraction(pos: np.ndarray, fps: float, floor: float | None = None) -> float:
    """Fraction of toe-frames planted (mean over both toes)."""
    return float(planted_toes(pos, fps, floor).mean())


def foot_slide(pos: np.ndarray, fps: float, mask: np.ndarray) -> float:
    """Mean horizontal toe speed (cm/s) over the toe-frames of mask (T, 2); nan when none."""
    sp = toe_speed(pos, fps)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != sp.shape:
        raise ValueError(f"foot_slide: mask {mask.shape} must match the toes' frames {sp.shape}")
    return float(sp[mask].mean()) if mask.any() else float("nan")


def body_frame(pos: np.ndarray) -> np.ndarray:
    """World (T, J, 3) -> root-relative, heading-free positions (T, J, 3): the Hips' ground
    projection at the origin, facing +Z, heights kept.

    The heading is the ground projection of left hip -> right hip turned by 90 degrees, as in
    skeleton.heading_angle (the two hip joints' world difference is the Hips rotation applied to
    their rest offsets), so this equals features.style_positions of the same clip.
    """
    pos = _check_pos(pos, "body_frame")
    a = pos[:, LEFT_HIP] - pos[:, RIGHT_HIP]  # (T, 3) left-pointing
    yaw = np.arctan2(-a[:, 2], a[:, 0])  # (T,) heading, 0 = facing +Z
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    d = pos - pos[:, :1] * np.array([1.0, 0.0, 1.0])  # (T, J, 3)
    out = d.copy()
    out[..., 0] = c * d[..., 0] - s * d[..., 2]  # rotate by -yaw about +Y
    out[..., 2] = s * d[..., 0] + c * d[..., 2]
    return out


def toe_height_spread(pos: np.ndarray) -> float:
    """Std over time of the toe heights (cm), mean of the two toes."""
    pos = _check_pos(pos, "toe_height_spread")
    return float(pos[:, TOE_JOINTS, 1].std(0).mean())


def hand_swing_spread(pos: np.ndarray) -> float:
    """RMS distance (cm) of the hands from their mean position in the body frame, mean of both."""
    hands = body_frame(pos)[:, HAND_JOINTS]  # (T, 2, 3)
    return float(np.sqrt(((hands - hands.mean(0)) ** 2).sum(-1).mean(0)).mean())


def hand_hold(out: np.ndarray, inp: np.ndarray) -> float:
    """Mean distance (cm) of the output's hands from the input's in the body frame (path and
    heading do not count), over the frames both have: how far a restyle moved a gesture."""
    out, inp = _check_pos(out, "hand_hold"), _check_pos(inp, "hand_hold")
    T = min(len(out), len(inp))
    d = body_frame(out[:T])[:, HAND_JOINTS] - body_frame(inp[:T])[:, HAND_JOINTS]  # (T, 2, 3)
    return float(np.linalg.norm(d, axis=-1).mean())


def leg_jump_excess(out: np.ndarray, inp: np.ndarray, raw: np.ndarray) -> np.ndarray:
    """(T - 1,) per frame, cm: how much further a knee, ankle or toe of the grounded output moves
    than both the input and the ungrounded output do at that frame (the largest over the six
    joints). What the grounding stage adds, such as a knee swung round a raised leg."""
    out, inp, raw = (_check_pos(p, "leg_jump_excess") for p in (out, inp, raw))
    T = min(len(out), len(inp), len(raw))
    step = lambda p: np.linalg.norm(np.diff(p[:T, LEG_IK_JOINTS], axis=0), axis=-1)  # noqa: E731 (T - 1, 6)
    return (step(out) - np.maximum(step(inp), step(raw))).max(1)


def head_above_neck_fraction(pos: np.ndarray) -> float:
    """Fraction of frames with the Head joint higher than the Neck joint."""
    pos = _check_pos(pos, "head_above_neck_fraction")
    return float((pos[:, HEAD, 1] > pos[:, NECK, 1]).mean())


def torso_tilt(pos: np.ndarray) -> np.ndarray:
    """(T, J, 3) -> (T,) angle (degrees) of Hips -> Neck from the vertical."""
    pos = _check_pos(pos, "torso_tilt")
    v = pos[:, NECK] - pos[:, HIPS]  # (T, 3)
    cos = v[:, 1] / np.maximum(np.linalg.norm(v, axis=-1), 1e-9)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def posture(pos: np.ndarray) -> dict:
    """Head-above-neck fraction and torso tilt max / 99th percentile (degrees) of one clip."""
    tilt = torso_tilt(pos)
    return {"head_above_neck": head_above_neck_fraction(pos), "tilt_max": float(tilt.max()),
            "tilt_p99": float(np.percentile(tilt, 99))}


@dataclass
class FootStats:
    """One output against its input: counts and sums, so that clips pool by frames."""

    frames_out: int
    frames_in: int
    planted_out: int  # toe-frames planted, the output held to the input's floor
    planted_in: int
    either_out: int  # frames with either toe planted
    either_in: int
    slide_out: float  # summed toe speed over the input's planted toe-frames (cm/s)
    slide_in: float
    slide_n: int  # those toe-frames; 0 when the output is not on the input's timeline
    lowest_toe: float  # output's lowest toe minus the input's toe level (cm)
    jerk_out: float
    jerk_in: float
    toe_spread_out: float
    toe_spread_in: float
    hand_swing_out: float
    hand_swing_in: float
    head_above_neck: float
    tilt_max: float
    tilt_p99: float


def foot_stats(out: np.ndarray, inp: np.ndarray, fps: float) -> FootStats:
    """Grounding statistics of output positions out (T', J, 3) against input positions inp (T, J, 3).

    The slide sums need the output on the input's timeline (T' == T); otherwise slide_n is 0.
    """
    out, inp = _check_pos(out, "foot_stats out"), _check_pos(inp, "foot_stats in")
    floor = toe_floor(inp)
    p_out, p_in = planted_toes(out, fps, floor), planted_toes(inp, fps, floor)
    slide_out = slide_in = 0.0
    n = 0
    if out.shape[0] == inp.shape[0]:
        slide_out = float(toe_speed(out, fps)[p_in].sum())
        slide_in = float(toe_speed(inp, fps)[p_in].sum())
        n = int(p_in.sum())
    pose = posture(out)
    return FootStats(out.shape[0], inp.shape[0], int(p_out.sum()), int(p_in.sum()), int(p_out.any(1).sum()),
                     int(p_in.any(1).sum()), slide_out, slide_in, n,
                     float(out[:, TOE_JOINTS, 1].min()) - floor, mean_jerk(out, fps), mean_jerk(inp, fps),
                     toe_height_spread(out), toe_height_spread(inp), hand_swing_spread(out), hand_swing_spread(inp),
                     pose["head_above_neck"], pose["tilt_max"], pose["tilt_p99"])


def _ratio(a: float, b: float) -> float | None:
    return float(a / b) if b > 0 else None


def pool_foot_stats(stats: list[FootStats], locomotion: list[bool] | None = None) -> dict:
    """Pool per-clip FootStats into one row's numbers (frame-weighted ratios).

    planted_ratio: the outputs' planted toe-fraction / the inputs' (1.0 = as planted as the
    input); `_loco` versions over the clips flagged in locomotion; liveliness ratios (toe
    height and hand swing spread, output / input) over locomotion clips only; slide in cm/s;
    lowest toe min and median over clips; jerk_ratio = mean output jerk / mean input jerk.
    """
    if not stats:
        return {}
    loco = [False] * len(stats) if locomotion is None else list(locomotion)

    def planted(ss):
        if not ss:
            return None, None, None
        f_out = sum(s.planted_out for s in ss) / (2.0 * sum(s.frames_out for s in ss))
        f_in = sum(s.planted_in for s in ss) / (2.0 * sum(s.frames_in for s in ss))
        e_out = sum(s.either_out for s in ss) / sum(s.frames_out for s in ss)
        e_in = sum(s.either_in for s in ss) / sum(s.frames_in for s in ss)
        return _ratio(f_out, f_in), f_out, _ratio(e_out, e_in)

    ls = [s for s, f in zip(stats, loco) if f]
    r_all, f_all, e_all = planted(stats)
    r_loco, f_loco, e_loco = planted(ls)
    n = sum(s.slide_n for s in stats)
    lowest = np.array([s.lowest_toe for s in stats])
    row = {"planted_ratio": r_all, "planted_ratio_loco": r_loco, "planted_frac": f_all, "planted_frac_loco": f_loco,
           "planted_either_ratio": e_all, "planted_either_ratio_loco": e_loco,
           "slide": sum(s.slide_out for s in stats) / n if n else None,
           "slide_in": sum(s.slide_in for s in stats) / n if n else None,
           "toe_min": float(lowest.min()), "toe_median": float(np.median(lowest)),
           "jerk_ratio": _ratio(np.mean([s.jerk_out for s in stats]), np.mean([s.jerk_in for s in stats])),
           "head_above_neck": float(np.mean([s.head_above_neck for s in stats])),
           "tilt_max": float(max(s.tilt_max for s in stats)),
           "tilt_p99": float(np.percentile([s.tilt_p99 for s in stats], 99)),
           "n_loco": len(ls)}
    row["live_toe"] = _ratio(sum(s.toe_spread_out for s in ls), sum(s.toe_spread_in for s in ls)) if ls else None
    row["live_hand"] = _ratio(sum(s.hand_swing_out for s in ls), sum(s.hand_swing_in for s in ls)) if ls else None
    return row


__all__ = [
    "FOOT_CONTACT_MARGIN", "GROUND_PERCENTILE", "SWING_SPEED", "frechet_distance", "kernel_distance", "diversity",
    "accuracy", "balanced_accuracy", "world_positions", "foot_skate", "jerk_per_frame",
    "mean_jerk", "seam_jerk_ratio", "PLANT_SPEED", "PLANT_HEIGHT", "TOE_FLOOR_PERCENTILE", "TOE_JOINTS",
    "HAND_JOINTS", "toe_floor", "toe_speed", "planted_toes", "planted_fraction", "foot_slide", "body_frame",
    "toe_height_spread", "hand_swing_spread", "head_above_neck_fraction", "torso_tilt", "posture", "FootStats",
    "foot_stats", "pool_foot_stats",
]
