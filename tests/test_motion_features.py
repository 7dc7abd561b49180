"""Canonical skeleton and model features: exact inverses, sign continuity, root track meaning."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from umsd_live.model.motion.bvh import format_bvh, parse_bvh, read_bvh
from umsd_live.model.motion.features import (D_MOTION, D_STYLE, HEMISPHERE, decode, encode, from_vector,
                                   local_positions, style_positions)
from umsd_live.model.motion.fk import bvh_positions
from umsd_live.model.motion.quat import (quat_angle, quat_continuous, quat_continuous_ref, quat_mul,
                               quat_normalize)
from umsd_live.model.motion.skeleton import (JOINTS, NUM_JOINTS, UNITY_NAMES, Motion, SkeletonError,
                                   canonical_from_bvh, canonical_to_bvh, heading_angle, yaw_quat)

from floats import assert_same_bits

CLIPS = [("d1", "dataset-1_walk_normal_001.bvh"), ("d1", "dataset-1_walk-back_angry_001.bvh"),
         ("d2", "dataset-2_walk-turn-left_normal_001.bvh"), ("d2", "dataset-2_run_masculine_004.bvh")]


@pytest.fixture(scope="module")
def clips(bandai_d1, bandai_d2) -> dict[str, Motion]:
    root = {"d1": bandai_d1, "d2": bandai_d2}
    return {name: canonical_from_bvh(read_bvh(root[d] / name)) for d, name in CLIPS}


def _qdiff(a, b) -> float:
    """Largest |a - b| up to sign (q and -q are one rotation); finer than quat_angle's acos."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1)).max())


def _deg(a, b) -> float:
    return float(quat_angle(torch.as_tensor(a).double(), torch.as_tensor(b).double()).max()) * 180 / math.pi


def test_unity_names_one_to_one():
    assert len(JOINTS) == len(UNITY_NAMES) == NUM_JOINTS == 21
    assert len(set(UNITY_NAMES)) == 21 and UNITY_NAMES[JOINTS.index("Toes_R")] == "RightToes"


@pytest.mark.parametrize("name", [c[1] for c in CLIPS])
def test_canonical_bvh_round_trip(clips, name):
    """canonical_from_bvh(canonical_to_bvh(m)) == m, also through text (format -> parse)."""
    m = clips[name]
    b = canonical_to_bvh(m)
    assert b.skeleton.names == JOINTS
    back = canonical_from_bvh(b)
    assert _qdiff(back.rot, m.rot) < 1e-12 and np.abs(back.root_pos - m.root_pos).max() < 1e-9
    via_text = canonical_from_bvh(parse_bvh(format_bvh(b), "canon.bvh"))
    assert _deg(via_text.rot, m.rot) < 1e-4 and np.abs(via_text.root_pos - m.root_pos).max() < 1e-4
    # world joint positions of the canonical BVH are the original file's
    assert np.abs(bvh_positions(b).numpy() - m.positions()).max() < 1e-6


@pytest.mark.parametrize("name", [c[1] for c in CLIPS])
def test_encode_decode_exact_inverse(clips, name):
    m = clips[name]
    f = encode(m)
    assert f.rot.shape == (m.num_frames, NUM_JOINTS, 4) and f.root.shape == (m.num_frames, 4)
    assert f.vector().shape == (m.num_frames, D_MOTION) and f.vector().dtype == np.float32
    back = decode(f)
    assert _qdiff(back.rot, m.rot) < 1e-9
    assert np.abs(back.root_pos - m.root_pos).max() < 1e-6
    assert np.abs(back.positions() - m.positions()).max() < 1e-5
    rot, root = from_vector(f.vector())
    assert _deg(rot, f.rot) < 1e-2 and np.allclose(root.numpy(), f.root, atol=1e-3)


def test_encode_decode_through_yaw_wrap():
    """A clip spinning twice (heading crosses +-pi) still rebuilds its trajectory exactly."""
    T = 120
    yaw = torch.linspace(0, 4 * math.pi, T, dtype=torch.float64)
    base = torch.tensor([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)], dtype=torch.float64)  # Rz(90)
    rot = torch.zeros(T, NUM_JOINTS, 4, dtype=torch.float64)
    rot[..., 0] = 1.0
    rot[:, 0] = quat_mul(yaw_quat(yaw), base.expand(T, 4))
    pos = torch.stack((100 * torch.cos(yaw), 90 + 3 * torch.sin(3 * yaw), 100 * torch.sin(yaw)), -1)
    m = Motion(rot.numpy(), pos.numpy(), 30.0)
    f = encode(m)
    assert np.abs(f.root[1:, 2] - 4 * math.pi / (T - 1)).max() < 1e-9  # constant yaw rate
    back = decode(f)
    assert _qdiff(back.rot, m.rot) < 1e-9 and np.abs(back.root_pos - m.root_pos).max() < 1e-6


def test_quaternion_sign_continuity(clips):
    f = encode(clips["dataset-1_walk_normal_001.bvh"])
    dots = (f.rot[1:] * f.rot[:-1]).sum(-1)
    assert dots.min() > 0.5  # neighbouring frames of a 30 fps walk: same hemisphere, close
    # flipping random frames' signs changes nothing after quat_continuous (up to one global sign)
    q = torch.from_numpy(f.rot)
    flip = torch.from_numpy(np.random.default_rng(0).random((q.shape[0], NUM_JOINTS, 1)) < 0.5)
    fixed = quat_continuous(torch.where(flip, -q, q), dim=0)
    same = (fixed * q).sum(-1).sign()  # +-1 per joint, constant along time
    assert torch.all(same == same[:1])  # sign() is exactly -1, 0 or 1 and torch.allclose(fixed * same[..., None], q)


def test_hemisphere_is_the_axis_of_the_data(bandai_d1, bandai_d2):
    """HEMISPHERE, recomputed: each joint's principal axis over every fourth clip of both
    datasets agrees with the constant, and every frame lies far from the axis' equator, so the
    hemisphere a frame is put in is never a coin toss on real motion."""
    from umsd_live.model.motion.reader import read_canonical

    files = sorted(bandai_d1.glob("*.bvh"))[::4] + sorted(bandai_d2.glob("*.bvh"))[::4]
    R = np.concatenate([encode(read_canonical(p)).rot for p in files])  # (T, J, 4)
    for j in range(NUM_JOINTS):
        _, v = np.linalg.eigh(R[:, j].T @ R[:, j])
        axis = v[:, -1]
        assert abs(axis @ HEMISPHERE[j]) > 0.995, JOINTS[j]
        assert np.abs(R[:, j] @ HEMISPHERE[j]).min() > 0.35, JOINTS[j]


def test_encode_is_free_of_the_input_signs(clips):
    """q and -q are one rotation: a clip whose joints come with the other sign (a retargeted rig's
    change of basis gives any sign) encodes to the same features, every joint in HEMISPHERE."""
    m = clips["dataset-2_run_masculine_004.bvh"]
    rot = m.rot.copy()
    rng = np.random.default_rng(1)
    rot[:, rng.random(NUM_JOINTS) < 0.5] *= -1  # whole joints
    rot[rng.random(rot.shape[:2]) < 0.1] *= -1  # and single frames
    a, b = encode(m), encode(Motion(rot, m.root_pos, m.fps))
    assert np.abs(a.rot - b.rot).max() < 1e-12 and np.abs(a.root - b.root).max() < 1e-9
    assert ((a.rot * HEMISPHERE).sum(-1) > 0).all()


def test_quat_continuous_matches_reference_twin():
    g = torch.Generator().manual_seed(0)
    q = quat_normalize(torch.randn(200, 3, 5, 4, dtype=torch.float64, generator=g))
    # copied bits: both only flip signs (exact), so either output is q's own bits, sign by sign
    for dim in (0, 1, 2):
        assert_same_bits(quat_continuous(q, dim), quat_continuous_ref(q, dim), f"dim {dim}")
    assert_same_bits(quat_continuous(q[:1], 0), q[:1])


def test_root_track_means_what_it_says(clips):
    """Forward walks have vz > 0, backward walks vz < 0, a left turn a positive yaw sum."""
    fps = 30.0
    fwd = encode(clips["dataset-1_walk_normal_001.bvh"]).root
    back = encode(clips["dataset-1_walk-back_angry_001.bvh"]).root
    turn = encode(clips["dataset-2_walk-turn-left_normal_001.bvh"]).root
    assert fwd[:, 1].mean() * fps > 80 and abs(fwd[:, 0].mean() * fps) < 20  # cm/s
    assert back[:, 1].mean() * fps < -50
    assert turn[:, 2].sum() > 1.0  # rad, counter-clockwise seen from above = turning left
    assert 80 < fwd[:, 3].mean() < 100  # Hips height, cm


def test_heading_removed_from_hips(clips):
    f = encode(clips["dataset-2_walk-turn-left_normal_001.bvh"])
    h = heading_angle(torch.from_numpy(f.rot[:, 0]))
    assert h.abs().max() < 1e-9
    m = clips["dataset-2_walk-turn-left_normal_001.bvh"]
    yaw = heading_angle(torch.from_numpy(m.rot[:, 0]))
    assert float(yaw.max() - yaw.min()) > 1.0  # the clip really turns


def test_style_positions_are_root_relative_world_positions(clips):
    m = clips["dataset-2_run_masculine_004.bvh"]
    f = encode(m)
    sp = style_positions(f)
    assert sp.shape == (m.num_frames, NUM_JOINTS, 3) and sp.dtype == np.float32
    assert sp.reshape(m.num_frames, -1).shape[1] == D_STYLE
    world = torch.from_numpy(m.positions())
    yaw = heading_angle(torch.from_numpy(m.rot[:, 0]))
    rel = world - torch.stack((world[:, 0, 0], torch.zeros_like(yaw), world[:, 0, 2]), -1)[:, None]
    inv = yaw_quat(-yaw)[:, None].expand(-1, NUM_JOINTS, 4)
    from umsd_live.model.motion.quat import quat_rotate
    ref = quat_rotate(inv, rel).numpy()
    assert np.abs(sp - ref).max() < 1e-3
    assert np.abs(sp[:, 0, [0, 2]]).max() < 1e-4  # Hips on the vertical axis


def test_local_positions_differentiable():
    rot = quat_normalize(torch.randn(2, 3, NUM_JOINTS, 4, dtype=torch.float64)).requires_grad_(True)
    h = torch.full((2, 3), 90.0, dtype=torch.float64, requires_grad=True)
    p = local_positions(rot, h)
    assert p.shape == (2, 3, NUM_JOINTS, 3)
    p.sum().backward()
    assert torch.isfinite(rot.grad).all() and rot.grad.abs().sum() > 0 and torch.allclose(h.grad, torch.full_like(h, 21.0))


def test_non_canonical_rig_is_rejected(other_skeletons):
    with pytest.raises(SkeletonError, match="not on the canonical skeleton"):
        canonical_from_bvh(read_bvh(other_skeletons / "mt19_walk_angry.bvh"))
