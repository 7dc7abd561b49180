"""`umsd retarget` grounds the feet when the target has foot joints the source lacks."""
from __future__ import annotations

import numpy as np
import pytest

from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.fk import bvh_positions


def _lowest_toes(path):
    m = read_bvh(path)
    P = bvh_positions(m).numpy()
    n = m.skeleton.names
    return P[:, [n.index("LeftToes"), n.index("RightToes")], 1].min(1)  # (T,) cm


@pytest.mark.parametrize("name", ["mt19_walk_angry.bvh", "mt19_walk_sad.bvh", "mt19_run_fast.bvh"])
def test_mt19_to_vrm_stands_on_the_floor(other_skeletons, tmp_path, name):
    from umsd_live.runtime.cli import main

    out, raw = tmp_path / "g.bvh", tmp_path / "raw.bvh"
    src = str(other_skeletons / name)
    assert main(["retarget", src, "--to", "vrm", "--out", str(out), "--quiet"]) == 0
    assert main(["retarget", src, "--to", "vrm", "--out", str(raw), "--quiet", "--no-ground"]) == 0
    low, before = _lowest_toes(out), _lowest_toes(raw)
    print(f"{name}: median lowest toe {np.median(before):.2f} -> {np.median(low):.2f} cm, min {low.min():.2f}")
    assert np.median(low) >= -1.0 and low.min() >= -1.0
    # one constant per clip: every frame moved by the same height, so plants and timing are kept
    d = low - before
    assert np.ptp(d) < 1e-3 and d[0] > 0
