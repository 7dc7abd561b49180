"""`umsd retarget`: real files in, BVH (and a PNG) out, the printed map reads back as a map
file, and errors name what went wrong with exit status 2."""
from __future__ import annotations

import tomllib

import numpy as np

from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.skeleton import UNITY_NAMES
from umsd_live.runtime.cli import COMMANDS, main

WALK = "bandai/dataset-1/dataset-1_walk_normal_001.bvh"


def test_registered():
    assert COMMANDS["retarget"][0] == "umsd_live.model.retarget.cli"


def test_bandai_walk_to_cmu_with_png(data_dir, tmp_path, capsys):
    out, png = tmp_path / "walk_cmu.bvh", tmp_path / "side.png"
    rc = main(["retarget", str(data_dir / WALK), "--to", "cmu31", "--out", str(out), "--png", str(png),
               "--frame", "40"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "profile canonical (names)" in text and "folded into parents: joint_Root" in text
    assert "kept at the rest pose: LHipJoint" in text and "root scale 0.2025" in text
    m = read_bvh(out)
    src = read_bvh(data_dir / WALK)
    assert m.skeleton.num_joints == 31 and m.num_frames == src.num_frames and m.fps == src.fps
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    assert img.shape[0] > 400 and img.shape[1] > 800 and img[..., :3].std() > 0.05  # drawn, not blank


def test_mt19_to_vrm_from_profile_and_onto_another_files_rig(data_dir, tmp_path, capsys):
    src = data_dir / "other-skeletons" / "mt19_walk_sad.bvh"
    out = tmp_path / "sad_vrm.bvh"
    assert main(["retarget", str(src), "--from", "mt19", "--to", "vrm", "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    m = read_bvh(out)
    assert m.skeleton.names == UNITY_NAMES and m.fps == 100.0
    # onto the rig of another BVH file (the CMU rest file)
    out2 = tmp_path / "sad_cmu.bvh"
    assert main(["retarget", str(src), "--to", str(data_dir / "other-skeletons" / "cmu31_rest.bvh"),
                 "--out", str(out2)]) == 0
    assert "cmu31_rest.bvh (profile cmu31 (names))" in capsys.readouterr().out
    assert read_bvh(out2).skeleton.num_joints == 31


def test_print_map_reads_back_as_a_map_file(data_dir, tmp_path, capsys):
    src = data_dir / "other-skeletons" / "mt19_run_fast.bvh"
    assert main(["retarget", str(src), "--print-map"]) == 0
    text = capsys.readouterr().out
    table = tomllib.loads(text)["map"]
    assert table["UpperArm_L"] == "LeftShoulder" and table["Shoulder_L"] == "LeftCollar"
    (tmp_path / "m.toml").write_text(text)
    a, b = tmp_path / "a.bvh", tmp_path / "b.bvh"
    assert main(["retarget", str(src), "--to", "canonical", "--out", str(a), "--quiet"]) == 0
    assert main(["retarget", str(src), "--to", "canonical", "--out", str(b), "--map", str(tmp_path / "m.toml"),
                 "--quiet"]) == 0
    np.testing.assert_allclose(read_bvh(a).rotations, read_bvh(b).rotations, atol=1e-9)


def test_errors_exit_2_and_say_why(data_dir, tmp_path, capsys):
    src = str(data_dir / WALK)
    assert main(["retarget", src, "--to", "mixamo", "--out", str(tmp_path / "x.bvh")]) == 2
    assert "unknown profile 'mixamo'; known: canonical, cmu31, mt19, vrm" in capsys.readouterr().err
    assert main(["retarget", str(tmp_path / "none.bvh"), "--to", "vrm", "--out", str(tmp_path / "x.bvh")]) == 2
    assert "cannot read" in capsys.readouterr().err
    bad = tmp_path / "snake.bvh"  # a three-segment tail: nothing humanoid to place
    bad.write_text("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n"
                   " JOINT b\n {\n  OFFSET 0 0 9\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
                   "  End Site\n  {\n   OFFSET 0 0 9\n  }\n }\n}\nMOTION\nFrames: 1\n"
                   "Frame Time: 0.04\n0 0 0 0 0 0\n")
    assert main(["retarget", str(bad), "--to", "vrm", "--out", str(tmp_path / "x.bvh")]) == 2
    err = capsys.readouterr().err
    assert "no plausible humanoid map" in err and "could not place: Hips" in err
    assert main(["retarget", src, "--to", "vrm"]) == 2
    assert "--to and --out are required" in capsys.readouterr().err
    assert not (tmp_path / "x.bvh").exists()
