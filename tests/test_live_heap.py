"""runtime/heap.py: the live server caps glibc's malloc arenas and calls malloc_trim from its loop
(issue 19 soak: the RSS growth was fragmentation in a thread arena, not memory in use; the
module's docstring has the measurements). Fake clocks throughout: nothing here depends on
timing."""
import asyncio

from umsd_live.runtime import heap
from umsd_live.runtime.live import make_source
from umsd_live.runtime.passthrough import PassThroughStylizer
from umsd_live.runtime.server import LiveConfig, LiveServer


class Clock:
    def __init__(self, step: float = 0.0) -> None:
        self.t, self.step = 0.0, step

    def __call__(self) -> float:
        self.t += self.step
        return self.t


def test_trimmer_trims_once_per_period_and_counts():
    clock, calls = Clock(), []
    tr = heap.Trimmer(every_s=60.0, trim_fn=lambda: calls.append(clock.t), clock=clock)
    for t in (0.0, 30.0, 59.9):
        clock.t = t
        assert tr.tick() is False
    clock.t = 60.0
    assert tr.tick() is True and calls == [60.0]
    for t in (61.0, 119.0):  # the next period starts at the last trim
        clock.t = t
        assert tr.tick() is False
    clock.t = 120.5
    assert tr.tick() is True and calls == [60.0, 120.5]
    s = tr.stats()
    assert s["malloc_trim_calls"] == 2 and s["every_s"] == 60.0
    assert s["max_ms"] >= 0.0 and s["mean_ms"] is not None and s["mean_ms"] <= s["max_ms"] + 1e-6


def test_trimmer_off_with_a_zero_period():
    clock, calls = Clock(step=1000.0), []
    tr = heap.Trimmer(every_s=0.0, trim_fn=lambda: calls.append(1), clock=clock)
    assert not any(tr.tick() for _ in range(10)) and calls == []
    assert tr.stats()["malloc_trim_calls"] == 0 and tr.stats()["mean_ms"] is None


def test_glibc_calls_answer_without_raising():
    # glibc (Linux): mallopt and malloc_trim are there and take the calls; elsewhere both are
    # no-ops that say False
    assert heap.cap_arenas() is heap.available()
    assert isinstance(heap.trim(), bool)
    if not heap.available():
        assert heap.trim() is False


def test_the_server_loop_trims_and_reports_it():
    async def main():
        cfg = LiveConfig(inputs=[{"spec": "demo", "name": "d"}], zmq_pub=None, vmc_out=None, http_port=None,
                         osc_control_port=None, stats_every_s=0, duration=0.05)
        logs = []
        server = LiveServer(cfg, PassThroughStylizer(styles=("neutral",)),
                            make_source=make_source, log=logs.append)
        calls = []
        # a clock that passes a whole period at every look: every loop iteration is due
        server._heap = heap.Trimmer(every_s=60.0, trim_fn=lambda: calls.append(1), clock=Clock(step=61.0))
        await server.start()
        await server.serve()  # runs at least one loop iteration
        await server.shutdown()
        return server, calls, logs

    server, calls, logs = asyncio.run(main())
    assert len(calls) >= 1
    assert server.stats()["heap"]["malloc_trim_calls"] == len(calls)
    assert any(line.startswith("  heap: malloc_trim every 60 s") for line in logs), logs
