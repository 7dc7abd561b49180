"""Issue 19 soak (RSS +5.38 % over 30 min): the server's per-stream containers and the
stylizer's graph caches stay bounded however long a stream runs.

A guard, not the fix: in the hunt for the soak's growth these were measured flat (the stylizer
driven in-process for 15,000 ticks of 4 streams with style switches, in the caller's thread and
in an executor thread: RSS and malloc's in-use bytes flat, 7 traced graphs and 7 TorchScript
functions throughout; tracemalloc on the live soak: the Python heap grew ~0.1 MB/min, all of it
deques filling up to their bounds). Each test drives the real component for many iterations and
checks its container sizes, not RSS.
"""
import numpy as np
import pytest
import torch

import umsd_live.runtime.admission as adm
from umsd_live.adapters.base import Counters
from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion.skeleton import NUM_JOINTS
from umsd_live.runtime.server_stream import HISTORY_S, AvatarStream

J = NUM_JOINTS


class _Src:
    fps_hint = 60.0
    kind = "demo"
    counters = Counters()


def _frames(t0: float, n: int, fps: float = 60.0) -> PoseFrames:
    rot = np.zeros((n, J, 4), np.float32)
    rot[..., 0] = 1.0
    return PoseFrames(t0 + np.arange(n) / fps, rot, np.zeros((n, 3), np.float32))


def test_avatar_stream_history_inbox_and_latencies_stay_bounded(monkeypatch):
    a = AvatarStream("a0", _Src(), "demo", state=None, style="old")
    t = 0.0
    for i in range(30000):  # 500 s at 60 fps, 1 to 3 frames a tick
        n = 1 + i % 3
        a.push(_frames(t, n))
        t += n / 60.0
        fr = a.take()
        a.finish(fr, t)
        assert len(a.inbox) == 0
        if i % 5000 == 0:  # the stats line empties the period list
            a.stats_line(10.0)
    cap = int(HISTORY_S * 60) + 4
    tl = getattr(a, "timeline", None)  # the history lives in the frozen TimelineState (or, before, on the stream)
    hist, hist_t = (tl.hist, tl.hist_t) if tl is not None else (a._hist, a._hist_t)
    assert len(hist) == len(hist_t) <= cap
    assert len(a.stats.latencies_ms) <= 20000
    assert len(a.stats.period_ms) <= 15000


def test_stalled_stylizer_inbox_is_bounded():
    a = AvatarStream("a0", _Src(), "demo", state=None, style="old", max_inbox_s=1.0)
    for i in range(5000):  # nobody takes: the oldest frames go
        a.push(_frames(i / 60.0, 1))
    assert sum(len(p) for p, _ in a.inbox) <= 60


def test_load_meter_window_is_bounded(monkeypatch):
    clock = [0.0]
    monkeypatch.setattr(adm, "now", lambda: clock[0])
    m = adm.LoadMeter(window_s=5.0)
    for i in range(20000):  # 20000 ticks at 60 Hz: 333 s
        clock[0] = i / 60.0
        m.add(0.004, 4)
    assert len(m._ticks) <= 5 * 60 + 2


@pytest.mark.slow
def test_stylizer_graphs_and_jit_functions_stop_growing_after_warm_up():
    from umsd_live.runtime.stream import StreamSettings, Stylizer, student_checkpoint_path

    if not student_checkpoint_path().is_file():
        pytest.skip("no committed student checkpoint")
    torch.set_num_threads(1)
    sty = Stylizer.from_checkpoint(settings=StreamSettings(compile=False))
    g = np.random.default_rng(0)
    sts = [sty.init_state(seed=i) for i in range(4)]
    T = [0.0] * 4
    cu = torch.jit._state._python_cu

    def run(ticks: int, it0: int) -> None:
        for it in range(it0, it0 + ticks):
            idx = [i for i in range(4) if g.random() < 0.8] or [0]
            items = []
            for i in idx:
                n = 1 if g.random() < 0.85 else 2
                items.append((_frames(T[i] + 1 / 60.0, n), sts[i]))
                T[i] += n / 60.0
            for (_, _), i, r in zip(items, idx, sty.step_many(items)):
                sts[i] = r[1]
            if it % 300 == 299:  # a style switch: crossfade rows take the multi-slot path
                sts[1] = sty.set_style(sts[1], ["old", "proud", "angry"][(it // 300) % 3])

    run(1500, 0)  # every batch composition and the crossfade shapes met once
    traced, funcs = len(sty.engine.fast._traced), len(cu.get_functions())
    assert traced >= 1  # the windows run as traced graphs (compile off here)
    run(3000, 1500)
    # a new traced graph per call would leak: torch.jit.trace registers every traced function
    # in the global compilation unit, which never frees it (measured ~50 KB per tiny function)
    assert len(sty.engine.fast._traced) == traced
    assert len(cu.get_functions()) == funcs
