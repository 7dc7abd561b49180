"""The stylizer interface (runtime/stylizer.py): the model's Stylizer, the ProcessPool and the
pass-through implement StylizerProtocol with one init_state signature, and each runs a step
through the interface's calls only."""
import inspect

import numpy as np
import pytest

from umsd_live.runtime.bench import demo_frames
from umsd_live.runtime.passthrough import PassThroughStylizer
from umsd_live.runtime.procpool import ProcessPool
from umsd_live.runtime.stream import Stylizer, student_checkpoint_path
from umsd_live.runtime.stylizer import StylizerProtocol

needs_student = pytest.mark.skipif(not student_checkpoint_path().is_file(), reason="no committed student checkpoint")


@pytest.fixture(scope="module")
def model_stylizer():
    return Stylizer.from_checkpoint()


def _make(kind, model_stylizer):
    if kind == "passthrough":
        return PassThroughStylizer(("neutral", "old"))
    if kind == "model":
        return model_stylizer
    # one share, in this process: the pool's whole request/answer path without a spawned worker
    return ProcessPool(model_stylizer.checkpoint_path, settings=model_stylizer.settings, workers=1,
                       local=model_stylizer)


def _signature(fn, names: bool = True) -> list[tuple]:
    """Parameters after self: (name, default, kind), or without the names (the server calls the
    setters positionally, so only their order and defaults must agree)."""
    ps = list(inspect.signature(fn).parameters.values())[1:]
    return [((p.name,) if names else ()) + (p.default, p.kind) for p in ps]


@pytest.mark.parametrize("kind", ["passthrough", pytest.param("model", marks=needs_student),
                                  pytest.param("pool", marks=needs_student)])
def test_implements_the_protocol_and_steps(kind, request):
    ms = request.getfixturevalue("model_stylizer") if kind != "passthrough" else None
    sty = _make(kind, ms)
    try:
        assert isinstance(sty, StylizerProtocol)
        assert _signature(type(sty).init_state) == _signature(StylizerProtocol.init_state)  # one signature
        for method in ("set_style", "set_strength", "blend", "set_ground", "step", "step_many", "flush",
                       "close_state", "warmup", "graphs", "close", "add_style", "remove_style"):
            assert _signature(getattr(type(sty), method), False) == \
                _signature(getattr(StylizerProtocol, method), False), method
        style = sty.styles[1]
        st = sty.init_state(style=style, seed=3, strength=0.5)
        st = sty.set_strength(st, 1.0)
        st = sty.set_ground(st, True)
        fr = demo_frames(0.5)
        n = len(fr)
        head, tail = fr.slice(0, n - 2), fr.slice(n - 2, n)
        out, st = sty.step(head, st)
        (out2, st), = sty.step_many([(tail, st)])
        # the pass-through hands its input back; the model holds back at most its window's frames
        assert n - 10 <= len(out) <= n - 2 and np.isfinite(out.rot).all() and np.isfinite(out.root_pos).all()
        if kind == "passthrough":
            assert out is head and out2 is tail and st.frames == n
            assert st.style == style and st.strength == 1.0
        else:
            assert st.frames_in == n and st.frames_out == len(out) + len(out2) and st.frames_done > 0
            assert np.abs(out.rot - fr.rot[:len(out)]).max() > 1e-3  # restyled, not passed through
        sty.close_state(st)
        assert isinstance(sty.graphs(), dict)
        # what runtime/admission.py's StyleClips reads instead of probing for add_style / style_bank
        assert (sty.loads_clips, sty.style_length) == ((False, None) if kind == "passthrough" else (True, 90))
    finally:
        if kind == "pool":
            sty.close()
