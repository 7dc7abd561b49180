"""`ProcessPool`: the streaming stylizer in N worker processes, for many avatars on many cores.

Why processes: with worker threads in one process only the window graph runs in parallel
(it releases the GIL); the per-stream NumPy work around it (resampling, encoding, offsets,
smoothing: ~0.5 ms per stream per window) holds the GIL. Measured on this 2-core machine
before that variant was removed: 16 streams, RTF 2.68 on two worker threads vs 2.76 in one
thread, and torch's two intra-op threads 1.12 (`umsd bench` keeps that last row). Each worker process here has its own
interpreter, its own `Stylizer` (one torch intra-op thread) and owns its streams' states;
the caller holds `RemoteState` handles. Per call, every worker gets one message with its
streams' new frames and answers with their output frames, so the workers run side by side.

The API is the Stylizer's (init_state, step_many, step, flush, set_style, set_strength,
blend, styles, warmup), so the live server and the bench drive either. Bad input stays per
stream (a `StreamInputError` in that stream's slot, as in Stylizer.step_many); a worker that
dies puts a `RuntimeError` in its streams' slots (and raises from the calls that need only
it) and leaves the other workers' streams running.
"""
from __future__ import annotations

import itertools
import multiprocessing as mp
import threading
from dataclasses import asdict, dataclass

import numpy as np

from .frames import PoseFrames
from .stream import StreamInputError, StreamSettings, _raise_or_return

MAX_PROCESSES = 8


@dataclass
class RemoteState:
    """Handle to one stream whose StreamState lives in worker `worker` (counters mirrored)."""

    worker: int
    sid: int
    frames_in: int = 0
    frames_out: int = 0
    rejected: int = 0
    frames_done: int = 0  # model frames denoised (StreamState.frames_done)


def _worker_main(conn, checkpoint, settings: dict, style) -> None:
    import torch

    from .stream import Stylizer

    torch.set_num_threads(1)
    try:
        sty = Stylizer.from_checkpoint(checkpoint, style=style, settings=StreamSettings(**settings))
    except Exception as e:  # noqa: BLE001 - reported to the parent, which raises it
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    conn.send(("ready", sty.styles, sty.default_style, sty.checkpoint_path, sty.distilled))
    states = {}

    def counters(st):
        return (st.frames_in, st.frames_out, st.rejected, st.frames_done)

    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        op = msg[0]
        try:
            if op == "quit":
                conn.send(("ok",))
                return
            if op == "step":  # [(sid, t, rot, root), ...] -> per item ("ok", t, rot, root, counters) | ("err", msg, counters)
                out: list = [None] * len(msg[1])
                known = []
                for j, (sid, t, rot, root) in enumerate(msg[1]):
                    if sid not in states:
                        out[j] = ("err", "no such stream in its worker (closed?)", (0, 0, 0, 0))
                        continue
                    try:
                        known.append((j, PoseFrames(t, rot, root), states[sid]))
                    except ValueError as e:  # shapes that do not make frames
                        out[j] = ("err", str(e), counters(states[sid]))
                res = sty.step_many([(fr, st) for _, fr, st in known])
                for i, ((j, _, st), r) in enumerate(zip(known, res)):
                    if isinstance(r, Exception):  # the parent puts back its own stream number
                        out[j] = ("err", str(r).removeprefix(f"stream {i}: "), counters(st))
                    else:
                        fr = r[0]
                        out[j] = ("ok", fr.t, fr.rot, fr.root_pos, counters(st))
                conn.send(("ok", out))
            elif op == "flush":
                fr, st = sty.flush(states[msg[1]])
                conn.send(("ok", (fr.t, fr.rot, fr.root_pos, counters(st))))
            elif op == "init":
                _, sid, style_, seed, strength = msg
                states[sid] = sty.init_state(style_, seed=seed, strength=strength)
                conn.send(("ok",))
            elif op == "close":
                states.pop(msg[1], None)
                conn.send(("ok",))
            elif op in ("set_style", "set_strength", "blend"):
                st = states[msg[1]]
                states[msg[1]] = getattr(sty, op)(st, *msg[2:])
                conn.send(("ok",))
            elif op == "warmup":
                conn.send(("ok", sty.warmup(msg[1])))
            else:
                conn.send(("error", f"unknown request {op!r}"))
        except Exception as e:  # noqa: BLE001 - one bad request must not end the worker
            conn.send(("error", f"{type(e).__name__}: {e}"))


class ProcessPool:
    def __init__(self, checkpoint=None, settings: StreamSettings | None = None, workers: int = 2,
                 style: str | None = None, timeout_s: float = 120.0):
        if not isinstance(workers, int) or not 1 <= workers <= MAX_PROCESSES:
            raise ValueError(f"workers must be an integer in [1, {MAX_PROCESSES}], got {workers!r}")
        self.settings = settings or StreamSettings()
        self.workers = workers
        self.timeout_s = timeout_s
        ctx = mp.get_context("spawn")  # a fresh interpreter: no forked torch / OpenMP state
        self._conns, self._procs = [], []
        for _ in range(workers):
            a, b = ctx.Pipe()
            p = ctx.Process(target=_worker_main, args=(b, checkpoint, asdict(self.settings), style), daemon=True)
            p.start()
            b.close()
            self._conns.append(a)
            self._procs.append(p)
        ready = [self._reply(i) for i in range(workers)]
        _, self._styles, self.default_style, self.checkpoint_path, self.distilled = ready[0]
        self._ids = itertools.count()
        self._load = [0] * workers  # streams per worker
        # one request/answer exchange at a time per pool: a server may step in an executor thread
        # while its event loop releases a removed avatar's state
        self._lock = threading.RLock()

    # ------------------------------------------------------------------ plumbing
    def _reply(self, i: int):
        c = self._conns[i]
        if not c.poll(self.timeout_s):
            raise RuntimeError(f"stylizer worker {i} did not answer in {self.timeout_s:g} s")
        try:
            msg = c.recv()
        except EOFError:
            raise RuntimeError(f"stylizer worker {i} has exited (code {self._procs[i].exitcode})") from None
        if msg[0] == "error":
            raise ValueError(msg[1])
        return msg

    def _call(self, i: int, *msg):
        with self._lock:
            return self._exchange(i, msg)

    def _exchange(self, i: int, msg):
        self._send(i, msg)
        return self._reply(i)

    def _send(self, i: int, msg) -> None:
        try:
            self._conns[i].send(msg)
        except (BrokenPipeError, OSError):
            raise RuntimeError(f"stylizer worker {i} has exited (code {self._procs[i].exitcode})") from None

    @property
    def styles(self) -> list[str]:
        return list(self._styles)

    # ------------------------------------------------------------------ streams
    def init_state(self, style: str | None = None, seed: int = 0, strength: float = 1.0) -> RemoteState:
        w = int(np.argmin(self._load))  # the least loaded worker
        st = RemoteState(w, next(self._ids))
        self._call(w, "init", st.sid, style, seed, strength)
        self._load[w] += 1
        return st

    def close_state(self, st: RemoteState) -> None:
        self._call(st.worker, "close", st.sid)
        self._load[st.worker] -= 1

    def set_style(self, st: RemoteState, style: str, crossfade_s: float | None = None) -> RemoteState:
        self._call(st.worker, "set_style", st.sid, style, crossfade_s)
        return st

    def set_strength(self, st: RemoteState, x: float) -> RemoteState:
        self._call(st.worker, "set_strength", st.sid, x)
        return st

    def blend(self, st: RemoteState, a: str, b: str, w: float) -> RemoteState:
        self._call(st.worker, "blend", st.sid, a, b, w)
        return st

    @staticmethod
    def _mirror(st: RemoteState, c) -> None:
        st.frames_in, st.frames_out, st.rejected, st.frames_done = c

    def step_many(self, items: list[tuple[PoseFrames, RemoteState]]) -> list:
        """As Stylizer.step_many; every worker with streams in `items` runs its share at once."""
        with self._lock:
            return self._step_many(items)

    def _step_many(self, items: list) -> list:
        per: dict[int, list[int]] = {}
        for k, (fr, st) in enumerate(items):
            per.setdefault(st.worker, []).append(k)
        results: list = [None] * len(items)
        sent = []
        for w, ks in per.items():  # send all, then collect: the workers run side by side
            batch = []
            for k in ks:
                fr, st = items[k]
                if not isinstance(fr, PoseFrames):
                    results[k] = StreamInputError(f"stream {k}: expected PoseFrames, got {type(fr).__name__}")
                    continue
                batch.append((st.sid, fr.t, fr.rot, fr.root_pos))
            try:
                self._send(w, ("step", batch))
                sent.append((w, [k for k in ks if results[k] is None]))
            except RuntimeError as e:
                for k in ks:
                    results[k] = e
        for w, ks in sent:
            try:
                _, out = self._reply(w)
            except (RuntimeError, ValueError) as e:
                for k in ks:
                    results[k] = RuntimeError(str(e))
                continue
            for k, r in zip(ks, out):
                st = items[k][1]
                self._mirror(st, r[-1])
                if r[0] == "err":
                    results[k] = StreamInputError(f"stream {k}: {r[1]}")
                else:
                    results[k] = (PoseFrames(r[1], r[2], r[3]), st)
        return results

    def step(self, frames: PoseFrames, st: RemoteState):
        return _raise_or_return(self.step_many([(frames, st)])[0])

    def flush(self, st: RemoteState):
        _, (t, rot, root, c) = self._call(st.worker, "flush", st.sid)
        self._mirror(st, c)
        return PoseFrames(t, rot, root), st

    def warmup(self, n_streams: int = 1, fps: float = 60.0) -> float:
        """Every worker warms up its share of n_streams (in parallel). Returns the slowest's seconds."""
        shares = [n_streams // self.workers + (1 if i < n_streams % self.workers else 0) for i in range(self.workers)]
        live = [i for i, n in enumerate(shares) if n]
        with self._lock:
            for i in live:
                self._send(i, ("warmup", shares[i]))
            return max(self._reply(i)[1] for i in live) if live else 0.0

    def close(self) -> None:
        for i, c in enumerate(self._conns):
            try:
                c.send(("quit",))
                c.poll(5.0) and c.recv()
            except (BrokenPipeError, OSError, EOFError):
                pass
            c.close()
        for p in self._procs:
            p.join(5.0)
            if p.is_alive():
                p.kill()
        self._conns, self._procs = [], []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
