"""`umsd bench` runs end to end on the committed student and reports consistent numbers
(the numbers themselves are measured in docs/bench, never asserted as timings here)."""
import json

import pytest

from umsd_live.runtime.cli import main as umsd
from umsd_live.runtime.stream import student_checkpoint_path

pytestmark = pytest.mark.skipif(not student_checkpoint_path().is_file(), reason="no committed student checkpoint")


def test_bench_quick_json(tmp_path):
    out = tmp_path / "bench.json"
    # traced graphs: compiling every shape would take minutes (the compiled path and the bench's
    # traced twin are tested in test_stream_compile.py)
    assert umsd(["bench", "--quick", "--no-compile", "--streams", "1,4", "--threads", "1,2", "--long-minutes", "0.05",
                 "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    runs = {(r["setting"], r["streams"]): r for r in d["runs"] if r["threads"] == 1}
    assert {("default", 1), ("lookahead1", 1), ("hop4", 4)} <= set(runs)
    # 2 threads = 2 shares of the streams: this process and one worker process (runtime/procpool.py)
    assert {("default", 4), ("lookahead1", 4)} <= {(r["setting"], r["streams"]) for r in d["runs"] if r["threads"] == 2}
    assert d["intra_op_2_threads"]["intra_op_threads"] == 2 and d["intra_op_2_threads"]["realtime_factor"] > 0
    assert d["max_streams_60fps_2_threads"] in (0, 4, 8)
    for key in ("machine_noise_before", "machine_noise_after"):
        assert 0 <= d[key]["stalled_fraction"] < 1 and d[key]["stalls_over_2ms"] >= 0
    assert "traced_twin_1_stream" not in d
    for r in d["runs"]:
        assert r["graphs"]["compile"] is False and r["graphs"].get("compiled", 0) == 0
        assert r["amortized_ms_per_output_frame"] > 0 and r["realtime_factor"] > 0
        assert r["amortized_ms_per_output_frame_median"] > 0
        assert r["window_ms_p99"] >= r["window_ms_median"] > 0
        # the formula: (hop + lookahead) model frames at 30 fps + window compute p99
        nominal = 1000 * (r["hop"] + r["lookahead"]) / 30.0 + r["window_ms_p99"]
        assert abs(r["nominal_latency_ms_p99"] - nominal) < 0.02
        # a frame's own style waits for its lookahead frames (33.3 ms each at 30 fps) and its window
        assert r["style_latency_ms_median"] >= 1000 * r["lookahead"] / 30.0 - 1.0
        # per 60 fps input frame: the one right after a grid frame waits 2 (hop + lookahead) - 1
        # input frames for the grid frame its style needs (one in 2 hop frames: above the 1 %)
        wait = 1000 * (2 * (r["hop"] + r["lookahead"]) - 1) / 60.0
        assert r["frame_latency_ms_p99"] >= wait - 0.5, (r["setting"], r["frame_latency_ms_p99"], wait)
        assert r["frame_latency_ms_p99"] >= r["frame_latency_ms_median"] > 0
    # the default is causal (hop 1, lookahead 0): it styles a frame the moment it arrives, well
    # under one model frame; one frame of lookahead waits a model frame more
    assert (runs[("default", 1)]["hop"], runs[("default", 1)]["lookahead"]) == (1, 0)
    assert runs[("default", 1)]["style_latency_ms_median"] < 1000 / 30.0
    # ...and half its input frames (those on the grid) wait for nothing but compute
    assert runs[("default", 1)]["frame_latency_ms_median"] < 1000 / 60.0 + runs[("default", 1)]["window_ms_median"]
    assert runs[("lookahead1", 1)]["lookahead"] == 1
    assert runs[("lookahead1", 1)]["style_latency_ms_median"] >= 1000 / 30.0 - 1.0
    assert d["speed_ratio"]["speedup_vs_1000"] > 1
    pc = d["paced_1_stream"]  # real time: 2 s scored after the 1 s warm-up, at 60 fps
    assert pc["seconds"] == 2.0 and pc["frames"] == 120 and pc["wall_s"] >= 2.9
    assert pc["amortized_ms_per_output_frame"] > 0 and pc["window_ms_p99"] >= pc["window_ms_median"] > 0
    assert 0 <= pc["late_frames"] <= pc["frames"]
    fl = d["flatness"]  # the drift control: the aged and a young (5 s old) stream at the same moment
    assert fl["young_s"] == 5.0 and fl["minutes"] == 0.5
    # the literal reading, [10 s, 20 s) against [30 s, 40 s) here, and the earlier first / last 10 s
    for num, den, ratio in (("window_ms_median_after_minutes", "window_ms_median_after_10s",
                             "ratio_after_minutes_over_after_10s"),
                            ("window_ms_median_last_10s", "window_ms_median_first_10s", "ratio_last_over_first")):
        assert fl[num] > 0 and fl[den] > 0 and abs(fl[ratio] - fl[num] / fl[den]) < 0.01
    assert fl["window_ms_median_aged"] > 0 and fl["window_ms_median_young"] > 0
    assert abs(fl["ratio_aged_over_young"] - fl["window_ms_median_aged"] / fl["window_ms_median_young"]) < 0.01


def test_flatness_refuses_a_run_too_short_for_its_two_marks():
    from umsd_live.runtime.bench import flatness

    with pytest.raises(ValueError, match="--long-minutes 0.2"):  # 12 s: no room for [10 s, 20 s) before it
        flatness(None, 0.2)


def test_flatness_drift_script_reads_one_stream_by_elapsed_and_by_stream_time(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_flatness_drift.py"
    spec = importlib.util.spec_from_file_location("bench_flatness_drift", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "drift.json"
    assert mod.main(["--no-compile", "--minutes", "0.5", "--young-s", "12", "--bins", "3", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["minutes"] == 0.5 and d["pool_first"] is False and d["graphs"]["compile"] is False
    # 30 s of stream: the spans that fit, in stream order and in elapsed-time order, none overlapping
    spans = d["aged_stream_spans"]
    assert [s["stream_s"] for s in spans] == [[0, 10], [10, 20], [20.0, 30.0]]
    for a, b in zip(spans, spans[1:]):
        assert a["elapsed_s"][1] <= b["elapsed_s"][0]
    assert all(s["window_ms_median"] > 0 for s in spans)
    bins = d["elapsed_bins_0.25s"]
    assert 1 <= len(bins) <= 3 and [b["elapsed_s"] for b in bins] == sorted(b["elapsed_s"] for b in bins)
    assert bins[0]["elapsed_s"] == 0.0 and bins[0]["stream_s"][0] == 0.0  # the first window opens both clocks
    assert d["elapsed_s_total"] >= spans[-1]["elapsed_s"][1] > 0
    assert d["young_stream_first_10s_ms"] > 0 and d["young_stream_all_ms"] > 0
