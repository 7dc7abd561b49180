"""Compiled window graphs (FastDenoiser(compile=True), StreamSettings.compile): the same numbers
as the traced graphs and the eager reference, compiled only inside the warm-up, and a machine
that cannot compile falls back to tracing with the reason recorded.

Compilation is slow (10-30 s per shape on a cold inductor cache), so these tests compile few shapes."""
import numpy as np
import pytest
import torch

from umsd_live.model.net.fast_step import FastDenoiser, FastStyle
from umsd_live.runtime.stream import StreamSettings, Stylizer, student_checkpoint_path

from test_net_fast_step import TINY, _net, _styles

torch.set_num_threads(1)


def _window_inputs(m, fd, B, h, W, seed=0):
    g = torch.Generator().manual_seed(seed)
    caches = _styles(m, [9] * B, torch.float32, g)
    fs = FastStyle.cat([fd.prepare_style(c) for c in caches])
    x = torch.randn(B, h, 88, generator=g)
    cw = torch.randn(B, W, 88, generator=g)
    return x, cw, fs


def _sample(fd, m, x, cw, fs, states):
    ts, coefs = [999, 500], [(0.7, 0.71), (1.0, 0.0)]
    return fd.sample_window(x, cw, fs, states, ts, coefs)


def test_compiled_window_equals_traced_and_eager():
    m = _net(TINY, torch.float32)
    comp, traced = FastDenoiser(m, compile=True), FastDenoiser(m)
    eager = FastDenoiser(m, trace=False)
    x, cw, fs = _window_inputs(m, comp, 2, 1, 2)
    st = [m.zero_state(2), m.zero_state(2)]
    with comp.compiling():
        y_c, s_c = _sample(comp, m, x, cw, fs, st)
    assert len(comp.compiled_keys) == 1 and comp.compile_error is None
    assert comp.compiled_with == "aoti" and comp.aot_error is None
    y_t, s_t = _sample(traced, m, x, cw, fs, st)
    y_e, s_e = _sample(eager, m, x, cw, fs, st)
    assert (y_c - y_t).abs().max().item() < 1e-5 and (y_c - y_e).abs().max().item() < 1e-5
    for a, b in zip(s_c, s_e):
        for sa, sb in zip(a.ssm, b.ssm):
            assert (sa.h - sb.h).abs().max().item() < 1e-5 and (sa.conv - sb.conv).abs().max().item() < 1e-5
    # a second window on the compiled graph, from the carried state (some of its tensors are
    # views, not laid out as at export): still the reference's numbers
    assert any(not sa.conv.is_contiguous() or not sa.h.is_contiguous() for a in s_c for sa in a.ssm)
    y_c2, _ = _sample(comp, m, x * 0.5, cw, fs, s_c)
    y_e2, _ = _sample(eager, m, x * 0.5, cw, fs, s_e)
    assert (y_c2 - y_e2).abs().max().item() < 1e-5
    # a shape first met outside compiling() is traced, not compiled (no compile stall mid-stream)
    x3, cw3, fs3 = _window_inputs(m, comp, 1, 1, 1, seed=3)
    _sample(comp, m, x3, cw3, fs3, [m.zero_state(1), m.zero_state(1)])
    assert len(comp.compiled_keys) == 1 and len(comp._traced) == 2


def _broken(*a, **k):
    raise RuntimeError("no C++ compiler here\nsecond line")


def test_compile_failure_falls_back_to_the_trace(monkeypatch):
    import umsd_live.model.net.fast_step as fsm

    m = _net(TINY, torch.float32)
    fd, ref = FastDenoiser(m, compile=True), FastDenoiser(m, trace=False)
    monkeypatch.setattr(fsm, "compile_window", _broken)  # AOTInductor first, then torch.compile
    monkeypatch.setattr(torch, "compile", _broken)
    x, cw, fs = _window_inputs(m, fd, 1, 1, 2)
    st = [m.zero_state(1), m.zero_state(1)]
    with pytest.warns(UserWarning, match="torch.compile failed"), fd.compiling():
        y, _ = _sample(fd, m, x, cw, fs, st)
    assert fd.aot_error == "RuntimeError: no C++ compiler here"
    assert fd.compile_error == "RuntimeError: no C++ compiler here" and not fd.compile and not fd.compiled_keys
    assert (y - _sample(ref, m, x, cw, fs, st)[0]).abs().max().item() < 1e-5


def test_a_compiler_error_without_a_message_still_falls_back(monkeypatch):
    """Some compiler errors carry no message: the reason is then the type alone, and the
    window still falls back (AOTInductor, then torch.compile, then the trace)."""
    import umsd_live.model.net.fast_step as fsm

    def silent(*a, **k):
        raise RuntimeError()

    m = _net(TINY, torch.float32)
    fd, ref = FastDenoiser(m, compile=True), FastDenoiser(m, trace=False)
    monkeypatch.setattr(fsm, "compile_window", silent)
    monkeypatch.setattr(torch, "compile", silent)
    x, cw, fs = _window_inputs(m, fd, 1, 1, 2)
    st = [m.zero_state(1), m.zero_state(1)]
    with pytest.warns(UserWarning, match="torch.compile failed"), fd.compiling():
        y, _ = _sample(fd, m, x, cw, fs, st)
    assert fd.aot_error == "RuntimeError" and fd.compile_error == "RuntimeError" and not fd.compiled_keys
    assert (y - _sample(ref, m, x, cw, fs, st)[0]).abs().max().item() < 1e-5


def test_aoti_failure_falls_back_to_torch_compile(monkeypatch):
    """Where export or AOTInductor fails, torch.compile makes the graph: the same numbers over
    two windows with the carried state."""
    import umsd_live.model.net.fast_step as fsm

    m = _net(TINY, torch.float32)
    fd, ref = FastDenoiser(m, compile=True), FastDenoiser(m, trace=False)
    monkeypatch.setattr(fsm, "compile_window", _broken)
    x, cw, fs = _window_inputs(m, fd, 1, 1, 2)
    st = [m.zero_state(1), m.zero_state(1)]
    with pytest.warns(UserWarning, match="AOTInductor failed"), fd.compiling():
        y, s1 = _sample(fd, m, x, cw, fs, st)
    assert fd.aot_error == "RuntimeError: no C++ compiler here" and fd.compile_error is None
    assert fd.compiled_with == "torch.compile" and len(fd.compiled_keys) == 1
    y_r, s_r = _sample(ref, m, x, cw, fs, st)
    assert (y - y_r).abs().max().item() < 1e-5
    assert (_sample(fd, m, x * 0.5, cw, fs, s1)[0] - _sample(ref, m, x * 0.5, cw, fs, s_r)[0]).abs().max().item() < 1e-5


def test_aoti_packages_are_cached_and_reused(tmp_path, monkeypatch):
    """A second FastDenoiser of the same weights loads the first one's package instead of
    compiling (the compiler is broken for it); other weights make another package."""
    import umsd_live.model.net.aot_window as aw

    monkeypatch.setenv("UMSD_CACHE_DIR", str(tmp_path))
    m = _net(TINY, torch.float32)
    a = FastDenoiser(m, compile=True)
    x, cw, fs = _window_inputs(m, a, 1, 1, 2)
    st = [m.zero_state(1), m.zero_state(1)]
    with a.compiling():
        y_a, _ = _sample(a, m, x, cw, fs, st)
    pkgs = sorted((tmp_path / "aoti").glob("window-*.pt2"))
    assert a.compiled_with == "aoti" and len(pkgs) == 1 and not list((tmp_path / "aoti").glob(".compiling-*"))
    assert (tmp_path / "aoti").stat().st_mode & 0o777 == 0o700
    monkeypatch.setattr(aw.torch._inductor, "aoti_compile_and_package", _broken)
    b = FastDenoiser(m, compile=True)
    fs_b = FastStyle.cat([b.prepare_style(c) for c in _styles(m, [9], torch.float32, torch.Generator().manual_seed(0))])
    with b.compiling():
        y_b, _ = _sample(b, m, x, cw, fs_b, st)
    assert b.compiled_with == "aoti" and b.aot_error is None and (y_b - y_a).abs().max().item() == 0.0
    # a package checks nothing in C++: its wrapper refuses inputs of another shape or dtype
    (pkg,) = [g for g in b._traced.values()]
    args = [x, cw]
    with pytest.raises(ValueError, match="argument 0: .* compiled for"):
        pkg(torch.zeros(2, *x.shape[1:]), *([cw] + [None] * (len(pkg.specs) - 2)))
    with pytest.raises(ValueError, match="takes"):
        pkg(*args)
    # other weights: a different digest, so that package is never loaded for them
    m2 = _net(TINY, torch.float32)
    with torch.no_grad():
        next(m2.parameters()).add_(0.01)
    c = FastDenoiser(m2, compile=True)
    fs_c = FastStyle.cat([c.prepare_style(k) for k in _styles(m2, [9], torch.float32, torch.Generator().manual_seed(0))])
    with pytest.warns(UserWarning, match="AOTInductor failed"), c.compiling():
        _sample(c, m2, x, cw, fs_c, st)  # it must compile, and compiling is broken now
    assert c.compiled_with == "torch.compile" and len(list((tmp_path / "aoti").glob("window-*.pt2"))) == 1


def test_aoti_cache_dir_must_be_private(tmp_path, monkeypatch):
    """Packages are shared libraries: a cache directory others can write to is not used."""
    from umsd_live.model.net.aot_window import cache_dir

    monkeypatch.setenv("UMSD_CACHE_DIR", str(tmp_path))
    assert cache_dir() == tmp_path / "aoti"
    (tmp_path / "aoti").chmod(0o777)
    other = cache_dir()
    assert other != tmp_path / "aoti" and other.is_dir() and other.stat().st_mode & 0o077 == 0
    assert cache_dir() == other  # one stand-in per process, not a new directory per graph


def test_aoti_cache_keeps_the_most_recently_used(tmp_path):
    import os

    from umsd_live.model.net.aot_window import prune

    for i in range(5):
        f = tmp_path / f"window-{i}.pt2"
        f.write_bytes(b"x")
        os.utime(f, (1000 + i, 1000 + i))
    (tmp_path / "other.txt").write_text("not a package")
    prune(tmp_path, keep=2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.txt", "window-3.pt2", "window-4.pt2"]


def test_live_warmup_line_names_the_compiler():
    from umsd_live.runtime.live import _graphs_note

    class G:
        def __init__(self, **g):
            self.g = {"compile": True, "compiled": 1, "compiled_with": None, "aot_error": None, "compile_error": None, **g}

        def graphs(self):
            return self.g

    assert _graphs_note(G(compiled_with="aoti")) == ", 1 window graph(s) compiled (AOTInductor)"
    assert _graphs_note(G(compiled_with="torch.compile", aot_error="RuntimeError: x")) == \
        ", 1 window graph(s) compiled (torch.compile; AOTInductor failed: RuntimeError: x)"
    assert _graphs_note(G(compiled=0, compile_error="RuntimeError: y")) == \
        ", window graphs traced (compilation failed: RuntimeError: y)"
    assert _graphs_note(G(compile=False)) == ""


needs_student = pytest.mark.skipif(not student_checkpoint_path().is_file(), reason="no committed student checkpoint")


@pytest.fixture(scope="module")
def compiled_sty():
    sty = Stylizer.from_checkpoint(settings=StreamSettings(compile=True))
    sty.warmup(1)
    return sty


@needs_student
def test_compiled_stylizer_streams_the_traced_numbers(compiled_sty):
    """The committed student, default settings, compiled in its warm-up: a real walk streamed
    frame by frame gives the traced stylizer's output."""
    from umsd_live.runtime.bench import demo_frames

    fr = demo_frames(4.0)
    traced = Stylizer.from_checkpoint()
    traced.warmup(1)
    outs = {}
    for comp, sty in ((True, compiled_sty), (False, traced)):
        fast = sty.engine.fast
        assert bool(fast.compiled_keys) == comp and fast.compile_error is None
        st = sty.init_state(seed=3)
        got = []
        for i in range(len(fr)):
            o, st = sty.step(fr.slice(i, i + 1), st)
            got.append(o)
        outs[comp] = (np.concatenate([o.rot for o in got]), np.concatenate([o.root_pos for o in got]))
    assert outs[True][0].shape == outs[False][0].shape and len(outs[True][0]) >= len(fr) - 4
    assert np.abs(outs[True][0] - outs[False][0]).max() < 1e-4
    assert np.abs(outs[True][1] - outs[False][1]).max() < 1e-3  # cm


@needs_student
def test_bench_traced_twin_reports_both_paths(compiled_sty):
    from umsd_live.runtime.bench import demo_frames, traced_twin

    r = traced_twin(compiled_sty, None, demo_frames(2.0), rounds=1)
    assert r["rounds"] == 1
    for name in ("compiled", "traced"):
        assert len(r[name]["amortized_ms_per_output_frame"]) == 1 and r[name]["window_ms_median"][0] > 0
    ratio = r["ratio_compiled_over_traced"]
    assert ratio["amortized_ms_per_output_frame"] == pytest.approx(
        r["compiled"]["amortized_ms_per_output_frame"][0] / r["traced"]["amortized_ms_per_output_frame"][0], rel=1e-2)


def test_large_batches_are_traced_not_compiled(monkeypatch):
    """Past COMPILE_MAX_ROWS rows the window is arithmetic-bound and compiling gains nothing:
    such shapes are traced even inside compiling()."""
    import umsd_live.model.net.fast_step as fsm

    monkeypatch.setattr(fsm, "COMPILE_MAX_ROWS", 1)
    m = _net(TINY, torch.float32)
    fd = FastDenoiser(m, compile=True)
    x, cw, fs = _window_inputs(m, fd, 2, 1, 2)
    with fd.compiling():
        y, _ = _sample(fd, m, x, cw, fs, [m.zero_state(2), m.zero_state(2)])
    assert not fd.compiled_keys and len(fd._traced) == 1 and fd.compile_error is None
    ref = FastDenoiser(m, trace=False)
    assert (y - _sample(ref, m, x, cw, fs, [m.zero_state(2), m.zero_state(2)])[0]).abs().max().item() < 1e-5
