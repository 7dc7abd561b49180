"""`umsd bench --json OUT`: what the streaming stylizer costs on this machine.

Everything is measured on the real student checkpoint and the real streaming path
(`Stylizer.step_many`), fed a 60 fps pose stream one frame per stream per tick:
  - per window compute (median, p99) and amortized ms per output frame, per stream count;
  - added latency per frame at 60 fps: a real-time server is simulated with the measured
    compute times (a tick starts when its frame has arrived and the previous tick is done;
    a frame's latency = end of the tick that released it - its arrival), so it includes the
    hop and lookahead waits, the resampler and queueing when compute falls behind. Three
    numbers, because the runtime releases the performer's pose before its own style exists:
      latency_ms: input frame -> the output frame carrying that pose (with hold, at hop 1,
        styled by the latest offset available);
      style_latency_ms: a model frame's input -> its own styled result (hop and lookahead
        waits + compute, as simulated);
      frame_latency_ms: an input frame -> the end of the tick that styles the 30 fps grid frame
        its own style needs (the first grid frame at or after its moment, plus the lookahead):
        the issue's hop + lookahead + compute, counted per 60 fps input frame. At hop 1 a grid
        frame spans two input frames: the one on the grid waits for nothing but compute, the
        one between waits one input frame (16.7 ms) for the next grid frame;
      nominal_latency_ms_p99: (hop + lookahead) whole model frames at 30 fps + window compute
        p99, a bound that charges every frame the full hop;
  - real-time factor and the largest number of 60 fps streams sustained (RTF >= 1 and p99
    latency within 100 ms);
  - the teacher's 1000-step ancestral sampling and DDIM-50 on the same window (speed ratio);
  - per-window cost after 10 s versus after 10 minutes of streaming;
  - one stream paced in real time (sleeping between frames, as a live server does): the
    per-frame compute of a machine that idles between frames, beside the back-to-back one.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass

import numpy as np

FPS_IN = 60.0
from umsd_live.model.motion.resample import MODEL_FPS  # noqa: E402
from umsd_live.model.settings import add_flags, setting  # noqa: E402


@dataclass(frozen=True)
class BenchSettings:
    """`umsd bench`'s flags, one per field (model/settings.py)."""

    json: str | None = setting(None, help="write the results here (also printed)")
    checkpoint: str | None = setting(None, help="student checkpoint (default: the committed student)")
    streams: str = setting("1,4,16,32")
    threads: str = setting("1,2")
    seconds: float = setting(6.0, help="stream seconds per measurement")
    long_minutes: float = setting(10.0, help="the flatness run's later mark, in stream minutes (the stream runs "
                                             "10 s past it)")
    quick: bool = setting(False, action="store_true", help="small sizes, for a smoke test")
    compile: bool = setting(True, flag="--no-compile", action="store_false",
                            help="trace the window graphs instead of compiling them (StreamSettings.compile); by "
                                 "default the runtime's compiled graphs are measured, and the traced twin beside them")


SETTINGS = BenchSettings


def add_arguments(p) -> None:
    add_flags(p, BenchSettings, toml=False)


def demo_frames(seconds: float):
    """A 60 fps input: a real walk from the data when present, else the built-in test walk."""
    from umsd_live.model.motion.resample import resample_motion

    from umsd_live.model.motion.frames import PoseFrames

    mo = None
    try:
        from umsd_live.model.motion.dataset import data_root
        from umsd_live.model.motion.reader import read_canonical

        p = data_root() / "bandai/dataset-2/dataset-2_walk_normal_001.bvh"
        if p.is_file():
            mo = read_canonical(p)
            mo.fps = 30.0
    except Exception:  # noqa: BLE001 - any failure falls back to the synthetic walk
        mo = None
    n = int(seconds * FPS_IN)
    if mo is None:  # no data here: the built-in procedural walk (a test signal), sampled at 60 fps
        from umsd_live.adapters.demo import DemoWalk

        walk = DemoWalk()
        poses = [walk.pose(i / FPS_IN) for i in range(n)]
        return PoseFrames.from_lists([i / FPS_IN for i in range(n)], [p[0] for p in poses], [p[1] for p in poses])
    mo = resample_motion(mo, FPS_IN)
    idx = np.arange(n) % mo.num_frames  # loop; the resampler/encoder treat the jump as motion
    # keep the loop continuous in root position by offsetting each repetition
    reps = np.arange(n) // mo.num_frames
    shift = (mo.root_pos[-1] - mo.root_pos[0]) * np.array([1, 0, 1])
    root = mo.root_pos[idx] + reps[:, None] * shift
    return PoseFrames(np.arange(n) / FPS_IN, mo.rot[idx].astype(np.float32), root.astype(np.float32))


WARMUP_S = 1.0  # the first second is not scored: FastDenoiser traces each new window shape once


def measure(sty, frames, n_streams: int) -> dict:
    """Feed n streams one frame per tick; return compute and simulated real-time latency
    (scored after WARMUP_S of stream time)."""
    states = [sty.init_state(seed=i) for i in range(n_streams)]
    T = len(frames)
    dt = 1.0 / FPS_IN
    tick_cost = np.zeros(T)
    win_cost = []
    lat = []
    server_free = 0.0
    arrivals = {}
    style_lat = []  # model frame j's own styled result: available at server_free, its input arrived at t_j
    frame_lat = []  # input frame i: its own grid frame's style is available at server_free
    waiting = []  # (t_i, arrival_i) of input frames whose grid frame is not styled yet, in order
    done_before = states[0].frames_done  # StreamState and ProcessPool's RemoteState alike
    window_ticks = []
    for i in range(T):
        f = frames.slice(i, i + 1)
        t0 = time.perf_counter()
        res = sty.step_many([(f, s) for s in states])
        states = [r[1] for r in res]  # each call returns the streams' new states
        c = time.perf_counter() - t0
        tick_cost[i] = c
        arrival = i * dt
        start = max(arrival, server_free)
        server_free = start + c
        arrivals[float(frames.t[i])] = arrival
        waiting.append((float(frames.t[i]), arrival))
        out = res[0][0]
        scored = arrival >= WARMUP_S
        for tt in out.t:
            a = arrivals.pop(float(tt))
            if a >= WARMUP_S:
                lat.append(server_free - a)
        if states[0].frames_done != done_before:
            window_ticks.append(i)
            if scored:
                win_cost.append(c)
                for j in range(done_before, states[0].frames_done):
                    style_lat.append(server_free - j / MODEL_FPS)
            # grid frames up to frames_done - 1 are styled: every input frame at or before the
            # last one's moment has its own style now (1e-9: float grid times)
            t_last = (states[0].frames_done - 1) / MODEL_FPS + 1e-9
            k = 0
            while k < len(waiting) and waiting[k][0] <= t_last:
                if waiting[k][1] >= WARMUP_S:
                    frame_lat.append(server_free - waiting[k][1])
                k += 1
            del waiting[:k]
            done_before = states[0].frames_done
    for st in states:  # a ProcessPool keeps its streams until told
        sty.close_state(st)
    w0 = int(WARMUP_S * FPS_IN)
    total = tick_cost[w0:].sum()
    # robust twin of the mean: per window cycle (a window tick up to the next one) the cost per
    # output frame, median over cycles; the mean also carries the VM's stalls (machine_noise)
    wt = [i for i in window_ticks if i >= w0]
    cyc = [tick_cost[a:b].sum() / (b - a) for a, b in zip(wt[:-1], wt[1:])]
    stream_s = (T - w0) * dt
    T = T - w0
    lat = np.array(lat) * 1000
    slat = np.array(style_lat) * 1000
    flm = np.array(frame_lat) * 1000
    wc = np.array(win_cost) * 1000
    h, la = sty.settings.hop, sty.settings.lookahead
    return {
        "streams": n_streams,
        "window_ms_median": round(float(np.median(wc)), 3) if len(wc) else None,
        "window_ms_p99": round(float(np.percentile(wc, 99)), 3) if len(wc) else None,
        "amortized_ms_per_output_frame": round(1000 * total / (T * n_streams), 4),
        "amortized_ms_per_output_frame_median": round(1000 * float(np.median(cyc)) / n_streams, 4) if cyc else None,
        "latency_ms_median": round(float(np.median(lat)), 2),
        "latency_ms_p99": round(float(np.percentile(lat, 99)), 2),
        "style_latency_ms_median": round(float(np.median(slat)), 2) if len(slat) else None,
        "style_latency_ms_p99": round(float(np.percentile(slat, 99)), 2) if len(slat) else None,
        "frame_latency_ms_median": round(float(np.median(flm)), 2) if len(flm) else None,
        "frame_latency_ms_p99": round(float(np.percentile(flm, 99)), 2) if len(flm) else None,
        "nominal_latency_ms_p99": round(1000 * (h + la) / MODEL_FPS + float(np.percentile(wc, 99)), 2)
        if len(wc) else None,
        "realtime_factor": round(stream_s / total, 2),
        "sustained": bool(stream_s / total >= 1.0 and np.percentile(lat, 99) <= 100.0),
    }


def teacher_ratio(sty, hop: int, lookahead: int) -> dict:
    """The same window denoised by 1000 ancestral steps, DDIM-50 and the K-step student."""
    import torch

    m = sty.model
    cache = sty.style_cache(sty.default_style)
    x = torch.randn(1, hop, 88)
    cw = torch.randn(1, hop + lookahead, 88)
    st = m.zero_state(1)

    def run(n):
        t0 = time.perf_counter()
        with torch.no_grad():
            for k in range(n):
                m.step_window(x, torch.tensor([999 - k * (1000 // n)]), cw, cache, st)
        return time.perf_counter() - t0

    run(5)
    t1000 = run(1000)
    t50 = min(run(50) for _ in range(3))
    tk = min(run(sty.engine.K) for _ in range(20))
    out = {"window_hop": hop, "lookahead": lookahead, "teacher_1000_ms": round(1000 * t1000, 1),
           "ddim50_ms": round(1000 * t50, 2), "student_ms": round(1000 * tk, 3),
           "speedup_vs_1000": round(t1000 / tk, 1), "speedup_vs_ddim50": round(t50 / tk, 1),
           "note": "all three on the same eager reference path (UMSDNet.step_window): the ratio is the sampling's"}
    fast = sty.engine.fast
    if fast is not None:  # what the runtime really runs: the K steps as one traced graph
        fs = fast.prepare_style(cache)
        ts = sty.engine.ts
        states = [m.zero_state(1) for _ in ts]
        for _ in range(5):
            fast.sample_window(x, cw, fs, states, ts, sty.engine.coefs)
        best = float("inf")
        for _ in range(50):
            t0 = time.perf_counter()
            fast.sample_window(x, cw, fs, states, ts, sty.engine.coefs)
            best = min(best, time.perf_counter() - t0)
        out.update(student_fast_ms=round(1000 * best, 3), speedup_fast_vs_1000=round(t1000 / best, 1))
    return out


def _window_costs(sty, st, frames, idx, out: list, ticks: list | None = None, pace_from: float | None = None):
    """Feed frames[i] for i in idx one at a time; append (i, seconds) of every tick that completed
    a window to out, and of every tick to `ticks` when given. pace_from: a perf_counter time;
    frame i is then handed over no earlier than pace_from + i / FPS_IN, the thread sleeping
    until then (real time, as a live server), instead of back to back. -> the state."""
    done = st.frames_done
    for i in idx:
        if pace_from is not None:
            delay = pace_from + i / FPS_IN - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        t0 = time.perf_counter()
        _, st = sty.step(frames.slice(i, i + 1), st)
        c = time.perf_counter() - t0
        if ticks is not None:
            ticks.append((i, c))
        if st.frames_done != done:
            out.append((i, c))
            done = st.frames_done
    return st


AFTER_S = 10.0  # "after 10 s": the window cost over the 10 s of stream time that follow


def flatness(sty, minutes: float, control_s: float = 20.0, young_s: float = 10.0) -> dict:
    """The issue's "per-window cost after 10 minutes vs after 10 s", read literally: one stream's
    median window cost over stream time [10 s, 20 s) against [minutes, minutes + 10 s) (so the
    stream runs `minutes` + 10 s). Beside it the reading used before: its first 10 s against
    the 10 s before `minutes` (the first 10 s also carry the stream's start and the machine
    state the bench's preceding section left: in 4 of 7 earlier runs they alone were slower). Then,
    as a control for the VM's own drift over those minutes, the aged stream and a young one
    (streamed young_s seconds first, unscored) alternating 1 s chunks for control_s seconds:
    the same moment, a stream after 10 minutes and one after 10 s (the first chunk of each
    is not scored). Back to back, 10 minutes of stream take about 20 s of wall time, and each
    10 s window about 0.35 s: the sequential readings sample the VM's drift (measured within
    one stream: window medians 1.0-1.47 ms, up and down, on a scale of seconds), the
    same-moment ratio does not."""
    mark_s = minutes * 60.0
    if mark_s < 2 * AFTER_S:  # [10 s, 20 s) must come before the later mark
        raise ValueError(f"flatness: --long-minutes {minutes} is under {2 * AFTER_S / 60:.3g} (20 s of stream time)")
    long_s = mark_s + AFTER_S
    frames = demo_frames(long_s + control_s)
    n_long, chunk = int(long_s * FPS_IN), int(FPS_IN)
    costs: list = []
    st = _window_costs(sty, sty.init_state(), frames, range(n_long), costs)

    def median_ms(lo: float, hi: float) -> float:  # window ticks whose frame is in [lo, hi) s
        return float(np.median([c for i, c in costs if lo <= i / FPS_IN < hi])) * 1000

    a, b = median_ms(0.0, AFTER_S), median_ms(mark_s - AFTER_S, mark_s)  # the earlier reading
    a10, b10 = median_ms(AFTER_S, 2 * AFTER_S), median_ms(mark_s, mark_s + AFTER_S)
    n_young = int(young_s * FPS_IN)
    young_frames = demo_frames(young_s + control_s)
    young = _window_costs(sty, sty.init_state(seed=1), young_frames, range(n_young), [])
    aged_c: list = []
    young_c: list = []
    for k in range(int(control_s)):
        lo = (k // 2) * chunk
        if k % 2 == 0:  # the aged stream goes on where it was
            st = _window_costs(sty, st, frames, range(n_long + lo, n_long + lo + chunk), aged_c if k >= 2 else [])
        else:
            young = _window_costs(sty, young, young_frames, range(n_young + lo, n_young + lo + chunk),
                                  young_c if k >= 2 else [])
    ma = float(np.median([c for _, c in aged_c])) * 1000
    my = float(np.median([c for _, c in young_c])) * 1000
    return {"minutes": minutes, "window_ms_median_after_10s": round(a10, 3),
            "window_ms_median_after_minutes": round(b10, 3), "ratio_after_minutes_over_after_10s": round(b10 / a10, 3),
            "window_ms_median_first_10s": round(a, 3), "window_ms_median_last_10s": round(b, 3),
            "ratio_last_over_first": round(b / a, 3),
            "control_s": control_s, "young_s": young_s, "window_ms_median_aged": round(ma, 3),
            "window_ms_median_young": round(my, 3), "ratio_aged_over_young": round(ma / my, 3)}


def paced(sty, seconds: float) -> dict:
    """One stream fed in real time: each 60 fps frame is handed over at its own moment and the
    thread sleeps in between, as a live server's stylizer thread does. The same per-frame work
    as `measure`, which feeds frames back to back; measured on this VM, code that last ran
    16.7 ms ago runs slower than code that runs back to back (one window graph call: 0.86
    against 0.51 ms), so both are reported. The first WARMUP_S seconds are not scored."""
    frames = demo_frames(seconds + WARMUP_S)
    win, ticks = [], []
    t_start = time.perf_counter()
    _window_costs(sty, sty.init_state(seed=7), frames, range(len(frames)), win, ticks, pace_from=t_start)
    w0 = int(WARMUP_S * FPS_IN)
    c = np.array([c for i, c in ticks if i >= w0]) * 1000
    w = np.array([c for i, c in win if i >= w0]) * 1000
    return {"seconds": seconds, "frames": int(c.size), "wall_s": round(time.perf_counter() - t_start, 2),
            "amortized_ms_per_output_frame": round(float(c.mean()), 4),
            "amortized_ms_per_output_frame_median": round(float(np.median(c)), 4),
            "window_ms_median": round(float(np.median(w)), 3), "window_ms_p99": round(float(np.percentile(w, 99)), 3),
            "late_frames": int((c > 1000 / FPS_IN).sum())}


def grounding_cost(frames, seconds: float = 10.0) -> dict:
    """The grounding stage alone (model/motion/ground.py), one stream at the input's 60 fps, one
    frame per call as `umsd live` calls it, on this thread (1 torch thread: the stage is NumPy).
    The styled pose is the input's with its legs half a step out of phase (the case the stage
    corrects); the body limits are on (strength > 1), its costliest setting."""
    from umsd_live.model.motion import ground as gnd
    from umsd_live.model.motion import quat_np as qn

    n = min(len(frames), int(seconds * FPS_IN))
    rot = frames.rot[:n].astype(np.float64)
    styled = rot.copy()
    styled[:, 13:] = qn.slerp(rot[:, 13:], np.roll(rot[:, 13:], 20, axis=0), 0.5)
    lim = gnd.load_limits()
    out = {}
    for name, limits in (("strength_1", None), ("strength_above_1", lim)):
        st = gnd.init_state()
        costs = []
        for i in range(n):
            t0 = time.perf_counter()
            _, _, _, st = gnd.ground_frames(frames.t[i:i + 1], rot[i:i + 1], frames.root_pos[i:i + 1],
                                            styled[i:i + 1], frames.root_pos[i:i + 1], st, None, limits)
            costs.append(time.perf_counter() - t0)
        c = np.array(costs[int(FPS_IN):]) * 1e3  # the first second not scored, as elsewhere
        out[name] = {"ms_per_frame_median": round(float(np.median(c)), 4),
                     "ms_per_frame_p99": round(float(np.percentile(c, 99)), 4), "frames": int(c.size)}
    out["target_ms"] = 0.1
    return out


def machine_noise(seconds: float = 5.0) -> dict:
    """The machine's own stalls, measured in the same run as a baseline: a pure-Python busy loop
    that should never pause; every gap over 2 ms is time the VM took away (it hits any code)."""
    gaps, t_end = [], time.perf_counter() + seconds
    last = time.perf_counter()
    while last < t_end:
        now = time.perf_counter()
        if now - last > 0.002:
            gaps.append(now - last)
        last = now
    g = np.array(gaps) * 1000
    return {"seconds": seconds, "stalls_over_2ms": len(g), "stalled_fraction": round(float(g.sum()) / (1000 * seconds), 4),
            "longest_ms": round(float(g.max()), 1) if len(g) else 0.0,
            "stalls_over_20ms_per_s": round(float((g > 20).sum()) / seconds, 2)}


def _graphs(sty) -> dict:
    """Stylizer.graphs(); a ProcessPool's shares compile for themselves (its graphs() is {}), so
    for a pool only the setting is known here."""
    return sty.graphs() or {"compile": bool(sty.settings.compile)}


def traced_twin(sty, checkpoint, frames, rounds: int = 2) -> dict:
    """The same 1-stream measurement on the traced graphs (StreamSettings(compile=False)), in
    alternation with the compiled stylizer `sty`: the baseline of the compiled path's gain."""
    import dataclasses

    from .stream import Stylizer

    twin = Stylizer.from_checkpoint(checkpoint, settings=dataclasses.replace(sty.settings, compile=False))
    twin.warmup(1)
    keys = ("amortized_ms_per_output_frame", "amortized_ms_per_output_frame_median", "window_ms_median",
            "window_ms_p99")
    got: dict = {"compiled": {k: [] for k in keys}, "traced": {k: [] for k in keys}}
    for _ in range(rounds):
        for name, s in (("traced", twin), ("compiled", sty)):
            r = measure(s, frames, 1)
            for k in keys:
                got[name][k].append(r[k])
    med = {name: {k: float(np.median(v)) for k, v in d.items()} for name, d in got.items()}
    return {"rounds": rounds, **got,
            "ratio_compiled_over_traced": {k: round(med["compiled"][k] / med["traced"][k], 3) for k in keys}}


def _runner(checkpoint, settings, threads: int):
    """threads = shares of the streams (runtime/procpool.py: this process and threads - 1 workers),
    each with one torch intra-op thread."""
    from .procpool import ProcessPool
    from .stream import Stylizer

    if threads == 1:
        return Stylizer.from_checkpoint(checkpoint, settings=settings)
    return ProcessPool(checkpoint, settings=settings, workers=threads)


def run(args) -> int:
    import torch

    from .stream import StreamSettings, Stylizer

    streams = [int(s) for s in args.streams.split(",")]
    threads = [int(s) for s in args.threads.split(",")]
    seconds = (2.0 if args.quick else args.seconds) + WARMUP_S
    c = args.compile
    # "default" is StreamSettings' own (causal, hop 1); "lookahead1" adds one frame of lookahead
    settings = {"default": StreamSettings(compile=c), "lookahead1": StreamSettings(lookahead=1, compile=c),
                "hop4": StreamSettings(hop=4, lookahead=2, compile=c)}

    frames = demo_frames(seconds)
    out = {"machine": {"cpus": os.cpu_count(), "torch": torch.__version__}, "input_fps": FPS_IN,
           "threads_mean": "1 = one process; N > 1 = N shares of the streams (runtime/procpool.py: this process "
                           "computes one, N - 1 worker processes the others, each batching its share), "
                           "each with 1 torch intra-op thread",
           "machine_noise_before": machine_noise(1.0 if args.quick else 5.0), "runs": []}
    print(json.dumps({"machine_noise_before": out["machine_noise_before"]}), flush=True)
    torch.set_num_threads(1)
    out["grounding"] = grounding_cost(frames, 2.0 if args.quick else args.seconds)
    print(json.dumps({"grounding": out["grounding"]}), flush=True)
    for th in threads:
        for name, s in settings.items():
            sty = _runner(args.checkpoint, s, th)
            out.setdefault("checkpoint", sty.checkpoint_path)
            out.setdefault("distilled", sty.distilled)
            for n in streams:
                warm = sty.warmup(n)  # tracing / compiling of this batch shape, before the clock runs
                r = measure(sty, frames, n)
                r["warmup_s"] = round(warm, 2)
                r.update(threads=th, setting=name, hop=s.hop, lookahead=s.lookahead, steps=s.steps,
                         graphs=_graphs(sty))
                print(json.dumps(r), flush=True)
                out["runs"].append(r)
                if th == 1 and name == "default" and n == 1 and c:
                    out["traced_twin_1_stream"] = traced_twin(sty, args.checkpoint, frames)
                    print(json.dumps({"traced_twin_1_stream": out["traced_twin_1_stream"]}), flush=True)
                if not r["sustained"] and n > 4:
                    break
            if th > 1:
                sty.close()
    # the other use of 2 threads, for comparison (16 streams, default setting): one batch on
    # torch's 2 intra-op threads
    if 2 in threads:
        torch.set_num_threads(2)
        sty = Stylizer.from_checkpoint(args.checkpoint, settings=StreamSettings(compile=c))
        n = 4 if args.quick else 16
        sty.warmup(n)
        r = measure(sty, frames, n)
        r.update(threads=2, workers=1, intra_op_threads=2, setting="default")
        out["intra_op_2_threads"] = r
        print(json.dumps({"intra_op_2_threads": r}), flush=True)
        torch.set_num_threads(1)
    sty = Stylizer.from_checkpoint(args.checkpoint, settings=StreamSettings(compile=c))
    sty.warmup(1)  # the runtime's graph for the ratio's fused row (and the flatness run below)
    out["speed_ratio"] = teacher_ratio(sty, sty.settings.hop, sty.settings.lookahead)
    print(json.dumps(out["speed_ratio"]), flush=True)
    # largest sustained 60 fps stream count on 2 threads (2 workers), default setting
    if 2 in threads:
        sty2 = _runner(args.checkpoint, StreamSettings(compile=c), 2)
        best, n = 0, 4
        while n <= (8 if args.quick else 64):
            sty2.warmup(n)
            r = measure(sty2, frames, n)
            print(json.dumps({"search_streams": n, **r}), flush=True)
            if not r["sustained"]:
                break
            best, n = n, n * 2 if n < 16 else n + 8
        out["max_streams_60fps_2_threads"] = best
        sty2.close()
    out["flatness"] = flatness(sty, 0.5 if args.quick else args.long_minutes, young_s=5.0 if args.quick else 10.0)
    print(json.dumps(out["flatness"]), flush=True)
    # after the flatness run, not before it: in bench O a stream that started right after the
    # paced run (the machine mostly idle for 10 s) ran its first 10 s 23 % slower than its last
    out["paced_1_stream"] = paced(sty, 2.0 if args.quick else args.seconds)
    print(json.dumps({"paced_1_stream": out["paced_1_stream"]}), flush=True)
    out["machine_noise_after"] = machine_noise(1.0 if args.quick else 5.0)
    text = json.dumps(out, indent=1)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    print(text)
    return 0
