"""`umsd stream` on real BVH files with the committed student: the output BVH has the input's
frames and ground path, --png draws the three columns, and --png without an example clip is a
clear error (exit 2)."""
import json

import numpy as np
import pytest

from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.reader import read_canonical
from umsd_live.runtime.cli import main

WALK = "dataset-2_walk_normal_008.bvh"  # validation walk, 255 frames at 30 fps
OLD = "dataset-1_bye_old_001.bvh"  # validation "old" clip of another content


def test_stream_cli_writes_the_bvh_and_the_picture(bandai_d1, bandai_d2, tmp_path, capsys):
    out, png = tmp_path / "o.bvh", tmp_path / "o.png"
    rc = main(["stream", "--input", str(bandai_d2 / WALK), "--style", str(bandai_d1 / OLD), "--out", str(out),
               "--png", str(png), "--json"])
    assert rc == 0, capsys.readouterr()
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["frames_in"] == 255 and summary["ground"] and summary["png"] == str(png)
    ours = read_bvh(out)
    assert ours.frame_time == pytest.approx(1 / 30, rel=1e-5)
    got, content = read_canonical(out), read_canonical(bandai_d2 / WALK)
    assert got.num_frames == 255
    # the performer's ground path is kept (the live product never moves the root off it)
    np.testing.assert_allclose(got.root_pos[:, [0, 2]], content.root_pos[:, [0, 2]], atol=0.5)
    assert png.stat().st_size > 20_000


def test_stream_png_needs_an_example_clip(bandai_d2, tmp_path, capsys):
    rc = main(["stream", "--input", str(bandai_d2 / WALK), "--style-name", "old", "--out", str(tmp_path / "o.bvh"),
               "--png", str(tmp_path / "o.png")])
    assert rc == 2 and "--png needs --style" in capsys.readouterr().out
    assert not (tmp_path / "o.png").exists()
