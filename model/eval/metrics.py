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

Glossary: T frames, J joints, D feature width, N samples.
"""
from __future__ import annotations

import numpy as np
import torch

from umsd_live.model.motion.features import D_MOTION, decode_tensor, from_vector
from umsd_live.model.motion.fk import forward_kinematics
from umsd_live.model.motion.skeleton import FOOT_JOINTS, JOINTS, OFFSETS, PARENTS

FOOT_CONTACT_MARGIN = 2.5  # cm above the joint's ground level still counts as planted
GROUND_PERCENTILE = 5.0  # the joint's ground level in a clip (ignores single-frame dips)
SWING_SPEED = 100.0  # cm/s: faster than this near the floor is a swing passing low, not a plant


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


__all__ = [
    "FOOT_CONTACT_MARGIN", "GROUND_PERCENTILE", "SWING_SPEED", "frechet_distance", "kernel_distance", "diversity",
    "accuracy", "balanced_accuracy", "world_positions", "foot_skate", "jerk_per_frame",
    "mean_jerk", "seam_jerk_ratio",
]
