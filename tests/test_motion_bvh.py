"""BVH reader / writer on real files: round trips, line endings, number spellings, any Euler
order, third-party parsers (bvhio for world positions, `bvh` for channel values), bad input."""
from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import bvh as bvh_pkg
import bvhio
import numpy as np
import pytest
import torch

from umsd_live.model.motion.bvh import BvhError, format_bvh, parse_bvh, read_bvh, write_bvh
from umsd_live.model.motion.fk import bvh_positions
from umsd_live.model.motion.quat import euler_to_quat, quat_angle, quat_normalize, quat_to_euler

from floats import same_bits

D1_FILE = "dataset-1_walk_normal_001.bvh"
D2_FILE = "dataset-2_walk_elderly_003.bvh"
SMALL = "dataset-1_dash_normal_001.bvh"  # 20 frames


@pytest.fixture(scope="module")
def real_files(bandai_d1, bandai_d2, other_skeletons) -> dict[str, Path]:
    return {"d1": bandai_d1 / D1_FILE, "d2": bandai_d2 / D2_FILE,
            "cmu": other_skeletons / "cmu31_rest.bvh", "mt19": other_skeletons / "mt19_walk_angry.bvh"}


def _max_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(quat_angle(torch.from_numpy(a), torch.from_numpy(b)).max()) * 180.0 / math.pi


def _assert_same_motion(a, b, rot_deg=1e-4, pos_cm=1e-4):
    sa, sb = a.skeleton, b.skeleton
    assert sa.names == sb.names and sa.parents == sb.parents and sa.channels == sb.channels
    np.testing.assert_allclose(sa.offsets, sb.offsets, atol=1e-9)
    assert sorted(sa.end_sites) == sorted(sb.end_sites)
    for j in sa.end_sites:
        np.testing.assert_allclose(sa.end_sites[j], sb.end_sites[j], atol=1e-9)
    assert a.num_frames == b.num_frames
    assert abs(a.frame_time - b.frame_time) < 1e-9
    assert _max_angle_deg(a.rotations, b.rotations) < rot_deg
    assert np.abs(a.positions - b.positions).max() < pos_cm


def _bvhio_positions(path: Path, frames) -> tuple[list[str], np.ndarray]:
    """World joint positions (len(frames), J, 3) from bvhio, a parser no one here wrote."""
    root = bvhio.readAsHierarchy(str(path))
    joints = [j for j, _, _ in root.layout()]
    out = []
    for f in frames:
        root.loadPose(f)
        out.append([list(j.PositionWorld) for j in joints])
    return [j.Name for j in joints], np.array(out, dtype=np.float64)


@pytest.mark.parametrize("key", ["d1", "d2", "cmu", "mt19"])
def test_write_read_round_trip(real_files, tmp_path, key):
    m = read_bvh(real_files[key])
    out = tmp_path / "rt.bvh"
    write_bvh(out, m)
    _assert_same_motion(m, read_bvh(out))
    # what the file declared survives: joint count, End Sites, channel counts
    text = real_files[key].read_text()
    assert len(m.skeleton.end_sites) == text.count("End Site") > 0
    assert m.skeleton.num_joints == len(re.findall(r"^\s*(ROOT|JOINT)\s", text, re.M))


def test_crlf_and_tabs_parse_identically(real_files):
    text = real_files["mt19"].read_text()
    a = parse_bvh(text, "lf.bvh")
    b = parse_bvh(text.replace("\n", "\r\n").replace(" ", "\t"), "crlf.bvh")
    # same bits: the same decimal numbers parse to the same doubles (correctly rounded, no arithmetic)
    assert same_bits(a.rotations, b.rotations) and same_bits(a.positions, b.positions)


def test_zero_spellings(real_files):
    """dataset-1 writes `0`, dataset-2 `0.0`: both parse, and respelling changes nothing."""
    t1, t2 = real_files["d1"].read_text(), real_files["d2"].read_text()
    assert re.search(r"OFFSET 0 0 0\b", t1) and re.search(r"OFFSET 0\.0 0\.0 0\.0\b", t2)
    a = parse_bvh(t1, "d1")
    respelt = re.sub(r"(?<![\w.\-])(-?)0(?![\w.])", r"\g<1>0.000", t1)
    assert respelt != t1
    b = parse_bvh(respelt, "d1-respelt")
    # same bits: `0`, `0.000` (and `-0`, `-0.000`) are one double each, read without arithmetic
    assert same_bits(a.rotations, b.rotations) and same_bits(a.positions, b.positions)


@pytest.mark.parametrize("order", ["".join(p) for p in itertools.permutations("XYZ")])
def test_any_euler_order(real_files, tmp_path, order):
    """Re-channel a 19-joint file to `order`, write it, read it back, and let bvhio check it."""
    m = read_bvh(real_files["mt19"])
    m.skeleton.channels = [[c for c in ch if c.endswith("position")] + [f"{a}rotation" for a in order]
                           for ch in m.skeleton.channels]
    out = tmp_path / f"{order}.bvh"
    write_bvh(out, m)
    assert f"CHANNELS 3 {order[0]}rotation {order[1]}rotation {order[2]}rotation" in out.read_text()
    back = read_bvh(out)
    assert [back.skeleton.rot_order(j) for j in range(back.skeleton.num_joints)] == [order] * 19
    _assert_same_motion(m, back)
    frames = list(range(0, m.num_frames, 40))
    names, ref = _bvhio_positions(out, frames)
    assert names == back.skeleton.names
    assert np.abs(bvh_positions(back).numpy()[frames] - ref).max() < 1e-3


def test_euler_quat_round_trip_near_gimbal_lock():
    """Every order, random angles and middle angles at and within 1e-7..1e-2 deg of +-90."""
    g = torch.Generator().manual_seed(0)
    for order in ("".join(p) for p in itertools.permutations("XYZ")):
        q = quat_normalize(torch.randn(500, 4, dtype=torch.float64, generator=g))
        assert float(quat_angle(q, euler_to_quat(quat_to_euler(q, order), order)).max()) < 1e-7  # acos floor ~4e-8
        for d in (0.0, 1e-7, 1e-5, 1e-3, 1e-2):
            e = torch.rand(200, 3, dtype=torch.float64, generator=g) * 360 - 180
            e[:100, 1], e[100:, 1] = 90 - d, -90 + d
            q = euler_to_quat(e, order)
            err = quat_angle(q, euler_to_quat(quat_to_euler(q, order), order)).max()
            assert float(err) * 180 / math.pi < 1e-5, (order, d)


@pytest.mark.parametrize("key", ["d1", "d2", "cmu", "mt19"])
def test_fk_matches_bvhio_on_real_and_written_files(real_files, tmp_path, key):
    m = read_bvh(real_files[key])
    frames = list(range(0, m.num_frames, max(1, m.num_frames // 12)))
    names, ref = _bvhio_positions(real_files[key], frames)
    assert names == m.skeleton.names
    ours = bvh_positions(m).numpy()[frames]
    assert np.abs(ours - ref).max() < 1e-3
    assert np.abs(ref).max() > 10.0  # real coordinates, not a degenerate all-zero pose
    out = tmp_path / "w.bvh"
    write_bvh(out, m)
    _, ref_w = _bvhio_positions(out, frames)
    assert np.abs(ours - ref_w).max() < 1e-3


def test_written_file_reads_in_bvh_package(real_files, tmp_path):
    """The `bvh` package reads our output: names, offsets, frame count and channel values."""
    m = read_bvh(real_files["d2"])
    out = tmp_path / "w.bvh"
    write_bvh(out, m)
    other = bvh_pkg.Bvh(out.read_text())
    assert other.get_joints_names() == m.skeleton.names
    assert other.nframes == m.num_frames and abs(other.frame_time - m.frame_time) < 1e-9
    for j, name in enumerate(m.skeleton.names):
        np.testing.assert_allclose(other.joint_offset(name), m.skeleton.offsets[j], atol=1e-9)
        assert other.joint_channels(name) == m.skeleton.channels[j]
    src = bvh_pkg.Bvh(real_files["d2"].read_text())
    hips = ["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"]
    a = np.array(other.frames_joint_channels("Hips", hips), dtype=np.float64)
    b = np.array(src.frames_joint_channels("Hips", hips), dtype=np.float64)
    # same positions; the same rotations (Euler triples may differ only by equivalent angles)
    np.testing.assert_allclose(a[:, :3], b[:, :3], atol=1e-6)
    qa = euler_to_quat(torch.from_numpy(a[:, 3:]), "ZXY")
    qb = euler_to_quat(torch.from_numpy(b[:, 3:]), "ZXY")
    assert float(quat_angle(qa, qb).max()) * 180 / math.pi < 1e-4


# ------------------------------------------------------------------------------ bad input

@pytest.fixture(scope="module")
def small_text(bandai_d1) -> str:
    return (bandai_d1 / SMALL).read_text()


def _motion_first_line(text: str) -> int:
    """1-based line number of the first frame line."""
    lines = text.split("\n")
    return lines.index("MOTION") + 4  # MOTION, Frames:, Frame Time:, then frames


def _bad(tmp_path, name: str, text: str) -> tuple[Path, BvhError]:
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(BvhError) as ei:
        read_bvh(p)
    return p, ei.value


def test_bad_truncated_mid_frame(tmp_path, small_text):
    lines = small_text.split("\n")
    k = _motion_first_line(small_text) - 1 + 9  # index of frame 9's line
    cut = "\n".join(lines[:k] + [lines[k][: len(lines[k]) // 2]])
    p, e = _bad(tmp_path, "cut.bvh", cut)
    assert str(e).startswith(f"{p}:{k + 1}:") and "frame 9 has" in str(e) and "expected 132" in str(e)


def test_bad_truncated_at_line_boundary(tmp_path, small_text):
    lines = small_text.rstrip("\n").split("\n")
    p, e = _bad(tmp_path, "short.bvh", "\n".join(lines[:-5]) + "\n")
    assert f"{p}:" in str(e) and "truncated" in str(e) and "20 declared, 15 frame lines" in str(e)


def test_bad_wrong_value_count(tmp_path, small_text):
    lines = small_text.split("\n")
    k = _motion_first_line(small_text) - 1 + 4
    lines[k] = " ".join(lines[k].split()[:-1])
    p, e = _bad(tmp_path, "count.bvh", "\n".join(lines))
    assert str(e).startswith(f"{p}:{k + 1}:") and "frame 4 has 131 values, expected 132" in str(e)


def test_bad_missing_motion(tmp_path, small_text):
    head = small_text.split("MOTION")[0]
    p, e = _bad(tmp_path, "nomotion.bvh", head)
    assert str(e).startswith(f"{p}:{head.count(chr(10)) + 1}:") and "missing MOTION" in str(e)


@pytest.mark.parametrize("token", ["nan", "inf", "-inf", "NaN"])
def test_bad_non_finite(tmp_path, small_text, token):
    lines = small_text.split("\n")
    k = _motion_first_line(small_text) - 1 + 7
    vals = lines[k].split()
    vals[10] = token
    lines[k] = " ".join(vals)
    p, e = _bad(tmp_path, "nan.bvh", "\n".join(lines))
    assert str(e).startswith(f"{p}:{k + 1}:") and "frame 7 value 10" in str(e) and "NaN/inf" in str(e)


def test_bad_unknown_channel(tmp_path, small_text):
    lines = small_text.split("\n")
    k = next(i for i, l in enumerate(lines) if "CHANNELS" in l and i > 10)
    lines[k] = lines[k].replace("Xrotation", "Wrotation")
    p, e = _bad(tmp_path, "chan.bvh", "\n".join(lines))
    assert str(e).startswith(f"{p}:{k + 1}:") and "unknown channel 'Wrotation'" in str(e)
    assert "Xrotation" in str(e)  # says what was expected


def test_bad_not_a_number_and_empty(tmp_path, small_text):
    lines = small_text.split("\n")
    k = _motion_first_line(small_text) - 1 + 2
    lines[k] = lines[k].replace(lines[k].split()[3], "1.2.3", 1)
    p, e = _bad(tmp_path, "num.bvh", "\n".join(lines))
    assert str(e).startswith(f"{p}:{k + 1}:") and "'1.2.3'" in str(e)
    p, e = _bad(tmp_path, "empty.bvh", "")
    assert str(p) in str(e) and "HIERARCHY" in str(e)


def test_format_is_deterministic_and_minimal(real_files):
    m = read_bvh(real_files["mt19"])
    a, b = format_bvh(m), format_bvh(read_bvh(real_files["mt19"]))
    assert a == b and "-0 " not in a and "\r" not in a
