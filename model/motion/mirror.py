"""Left-right mirror of a clip on the canonical skeleton: the same motion performed by the other side.

A mirrored take is what the performer would have recorded leading with the other foot and hand.
The training pools use it to double dataset-1's one take per (content, style)
(`umsd distill --paired-mirror`, model/motion/dataset.py `with_mirrored`).

The world is reflected through the plane x = 0 (M = diag(-1, 1, 1)): joint j of the mirrored
clip is at M p_sigma(j), sigma swapping each _L joint with its _R partner. A reflection is not a
rotation, so the rotations cannot simply be reflected. M G M is a rotation (for a quaternion
(w, x, y, z): (w, x, -y, -z)), and the mirrored world rotation of joint j is
G'_j = (M G_sigma(j) M) E_j, with E_j a constant rotation such that E_j o_c = M o_sigma(c) for
every child c of j (o: the rest offsets, which this skeleton stores in per-bone frames: the spine
along +x, the left arm along +x and the right along -x, and so on). Then
p'_c = p'_j + G'_j o_c = M (p_sigma(j) + G_sigma(j) o_sigma(c)) = M p_sigma(c), and the local
rotations are q'_j = E_parent^-1 (M q_sigma(j) M) E_j.

E_j is a half turn about one axis of the bone frame: about z for the Hips (their children, the
spine and the legs, flip in x and y), about y for the spine, neck and head, about x (the bone's
own axis) for every limb joint. The limb joints and the leaves admit two or more half turns that
place every joint alike (they differ by a twist of the bone about itself); the ones kept are
those whose mirrored rotations sit nearest the data's own mean rotation of that joint (within
4-43 degrees on the training clips, the other choice 157-180 degrees away).
"""
from __future__ import annotations

import numpy as np

from . import quat_np as qn
from .skeleton import JOINTS, PARENTS, Motion

PARTNER = np.array([JOINTS.index(n[:-1] + {"L": "R", "R": "L"}[n[-1]]) if n[-2:] in ("_L", "_R") else j
                    for j, n in enumerate(JOINTS)])  # (J,) sigma
_HALF = {"x": (0.0, 1.0, 0.0, 0.0), "y": (0.0, 0.0, 1.0, 0.0), "z": (0.0, 0.0, 0.0, 1.0)}
_AXIS = {"Hips": "z", "Spine": "y", "Chest": "y", "Neck": "y", "Head": "y"}  # every other joint: x
E = np.array([_HALF[_AXIS.get(n, "x")] for n in JOINTS])  # (J, 4)
_E_PARENT = np.array([E[p] if p >= 0 else (1.0, 0.0, 0.0, 0.0) for p in PARENTS])  # (J, 4)
_REFLECT = np.array([1.0, 1.0, -1.0, -1.0])  # q -> M q M for M = diag(-1, 1, 1)


def mirror_rotations(rot: np.ndarray) -> np.ndarray:
    """Local rotations (T, J, 4) -> those of the mirrored clip (T, J, 4), unit quaternions."""
    q = rot[:, PARTNER] * _REFLECT
    return qn.normalize(qn.mul(qn.mul(qn.conj(_E_PARENT), q), E))


def mirror_motion(mo: Motion) -> Motion:
    """A clip -> its left-right mirror (Hips path reflected in x, rotations as above)."""
    rot = mirror_rotations(np.asarray(mo.rot, np.float64))
    root = np.asarray(mo.root_pos, np.float64) * np.array([-1.0, 1.0, 1.0])
    return Motion(rot, root, mo.fps, mo.name + "#mirror" if mo.name else "")


def mirrored_content(content: str, vocabulary) -> str | None:
    """walk-left -> walk-right (and back); a content without a side is its own mirror; None when
    the other side is not in the vocabulary."""
    parts = content.split("-")
    swap = ["right" if p == "left" else "left" if p == "right" else p for p in parts]
    out = "-".join(swap)
    return out if out == content or out in vocabulary else None


def with_mirrored(ds, datasets=("dataset-1",)):
    """ds plus a left-right mirrored copy of every training clip of the given datasets, in a
    dataset of its own ("dataset-1-mirror"), so time-aligned pairs (model/motion/pairs.py, which
    pair takes of one dataset) pair mirrored takes with mirrored takes only. Contents with a side
    swap it (walk-left becomes walk-right). The normalisation stats are kept: the network's
    stats come from its checkpoint. Why dataset-1: it records each (content, style) once, where
    dataset-2 has seven training takes."""
    from dataclasses import replace

    from .dataset import clip_arrays
    from .features import decode

    clips, arrays = [], []
    for i in ds.indices("train"):
        c = ds.clips[i]
        content = mirrored_content(c.content, ds.contents) if c.dataset in datasets else None
        if content is None:
            continue
        clips.append(replace(c, path=c.path + "#mirror", dataset=c.dataset + "-mirror", content=content))
        arrays.append(clip_arrays(mirror_motion(decode(ds.features[i]))))
    if not clips:
        return ds
    cat = lambda old, key: np.concatenate([old] + [getattr(a, key) for a in arrays])  # noqa: E731
    offsets = np.concatenate([ds.offsets, ds.offsets[-1] + np.cumsum([len(a.motion) for a in arrays])])
    return replace(ds, clips=ds.clips + clips, motion=cat(ds.motion, "motion"), style_pos=cat(ds.style_pos, "style_pos"),
                   contact_frames=cat(ds.contact_frames, "contacts"), offsets=offsets,
                   init_yaw=np.concatenate([ds.init_yaw, [a.init_yaw for a in arrays]]),
                   init_xz=np.concatenate([ds.init_xz, np.array([a.init_xz for a in arrays])]),
                   cache_status="off", cache_path=None)


__all__ = ["PARTNER", "E", "mirror_rotations", "mirror_motion", "mirrored_content", "with_mirrored"]
