"""`umsd transfer` picks its model from the checkpoint (runtime/transfer_cli.py): by default the
committed streaming student, run over the whole clip exactly as `umsd stream` runs it, whose
output keeps the performer's arm swing; a teacher checkpoint takes the offline sampler
(tests/test_eval_transfer.py); the teacher's flags with a student are one-line errors."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from umsd_live.model.motion.fk import forward_kinematics
from umsd_live.model.motion.reader import read_canonical
from umsd_live.model.motion.skeleton import JOINTS, OFFSETS, PARENTS
from umsd_live.runtime.cli import main

WALK = "dataset-2_walk_normal_008.bvh"  # validation walk, 255 frames at 30 fps
OLD = "dataset-1_walk_old_001.bvh"  # an "old" walk of dataset-1


def _hand_spread(path) -> np.ndarray:
    """(2,) 5th-95th percentile spread (cm) of each hand's height: how much the arms swing."""
    m = read_canonical(path)
    p = forward_kinematics(torch.from_numpy(m.rot).double(), torch.from_numpy(np.asarray(OFFSETS)).double(), PARENTS,
                           torch.from_numpy(m.root_pos).double())[0].numpy()
    y = p[:, [JOINTS.index("Hand_L"), JOINTS.index("Hand_R")], 1]
    return np.percentile(y, 95, axis=0) - np.percentile(y, 5, axis=0)


def test_default_is_the_student_as_umsd_stream_runs_it(bandai_d1, bandai_d2, tmp_path, capsys):
    walk, old = str(bandai_d2 / WALK), str(bandai_d1 / OLD)
    a, b = tmp_path / "transfer.bvh", tmp_path / "stream.bvh"
    assert main(["transfer", "--content", walk, "--style", old, "--out", str(a)]) == 0, capsys.readouterr().err
    said = capsys.readouterr().out
    assert "255 frames at 30 fps" in said and "the streaming student, K=2" in said and "grounding on" in said
    assert main(["stream", "--input", walk, "--style", old, "--out", str(b)]) == 0
    x, y = read_canonical(a), read_canonical(b)
    assert x.num_frames == y.num_frames == 255
    np.testing.assert_allclose(x.rot, y.rot, atol=1e-6)
    np.testing.assert_allclose(x.root_pos, y.root_pos, atol=1e-4)
    # the arms keep swinging: the offline teacher's hands move 1.5-2 cm on this walk (input 14-15)
    ratio = _hand_spread(a) / _hand_spread(walk)
    assert (ratio > 0.7).all(), ratio


@pytest.mark.parametrize("flags,says", [
    (["--guidance", "1"], "--guidance is the offline teacher's"),
    (["--sampling-steps", "50"], "--sampling-steps 50"),
    (["--root", "model"], "--root model is the offline teacher's"),
])
def test_teacher_flags_with_the_student_are_one_line_errors(flags, says, bandai_d1, bandai_d2, tmp_path, capsys):
    out = tmp_path / "o.bvh"
    assert main(["transfer", "--content", str(bandai_d2 / WALK), "--style", str(bandai_d1 / OLD), "--out", str(out),
                 *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0] and "student.pt" in err[0], err
    assert not out.exists()


def test_student_rate_and_bad_style_file(bandai_d2, tmp_path, capsys):
    walk, out = str(bandai_d2 / WALK), tmp_path / "o.bvh"
    assert main(["transfer", "--content", walk, "--style", str(tmp_path / "nope.bvh"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "nope.bvh" in err and "not found" in err and "Traceback" not in err and not out.exists()
    assert main(["transfer", "--content", walk, "--style", walk, "--out", str(out), "--fps", "60",
                 "--sampling-steps", "1"]) == 0, capsys.readouterr().err
    m = read_canonical(out)
    assert m.fps == pytest.approx(60.0) and 505 <= m.num_frames <= 510  # 8.5 s at 60 fps
