"""Style clips through a ProcessPool (issue 19, defect 11): the clip cache registers a clip's
positions in every share and forgets it there again; the pool says the bank's style length."""
import numpy as np
import pytest
import torch

from umsd_live.runtime.bench import demo_frames
from umsd_live.runtime.procpool import ProcessPool
from umsd_live.runtime.stream import student_checkpoint_path

pytestmark = pytest.mark.skipif(not student_checkpoint_path().is_file(), reason="no committed student checkpoint")


def test_add_style_reaches_every_share_and_remove_style_forgets_it():
    p = ProcessPool(workers=2, local=True)
    try:
        assert p.style_length == 90  # the committed bank's examples
        pos = torch.from_numpy(np.random.default_rng(0).normal(0, 20, (p.style_length, 63)).astype(np.float32))
        p.add_style("clip:x", pos)
        assert "clip:x" in p.styles
        states = [p.init_state(seed=i) for i in range(2)]
        assert {s.worker for s in states} == {0, 1}
        states = [p.set_style(s, "clip:x", 0.0) for s in states]  # resolves in both shares
        fr = demo_frames(0.5)
        outs = [p.step_many([(fr.slice(i, i + 1), s) for s in states]) for i in range(len(fr))]
        assert all(not isinstance(r, Exception) and np.isfinite(r[0].rot).all() for o in outs for r in o)
        p.remove_style("clip:x")
        assert "clip:x" not in p.styles
        with pytest.raises(ValueError, match="clip:x"):  # forgotten in the share too
            p.set_style(states[1], "clip:x", 0.0)
    finally:
        p.close()
