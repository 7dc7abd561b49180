"""`ProcessPool`: the streaming stylizer in N worker processes, for many avatars on many cores.

Why processes: with worker threads in one process only the window graph runs in parallel
(it releases the GIL); the per-stream NumPy work around it (resampling, encoding, offsets,
smoothing: ~0.5 ms per stream per window) holds the GIL. Measured on this 2-core machine
before that variant was removed: 16 streams, RTF 2.68 on two worker threads vs 2.76 in one
thread, and torch's two intra-op threads 1.12 (`umsd bench` keeps that last row). Each worker process here has its own
interpreter, its own `Stylizer` (one torch intra-op thread) and owns its streams' states;
the caller holds `RemoteState` handles. Per call, every worker gets one message with its
streams' new frames (`_pack`: three arrays) and answers with their output frames, so the
workers run side by side. By default share 0 is computed in the caller's own process while
the spawned workers compute theirs (`_LocalConn`): N shares, N - 1 processes. Measured, 16
streams on this 2-core machine, 18 s each: mean wall per tick 6.14 / 6.50 ms with the local
share against 7.37 / 7.23 ms with both shares spawned.

The API is the Stylizer's (init_state, step_many, step, flush, set_style, set_strength,
blend, set_ground, styles, warmup), so the live server and the bench drive either. Bad input stays per
stream (a `StreamInputError` in that stream's slot, as in Stylizer.step_many); a worker that
dies puts a `RuntimeError` in its streams' slots (and raises from the calls that need only
it) and leaves the other workers' streams running.
"""
from __future__ import annotations

import itertools
import multiprocessing as mp
import threading
from dataclasses import asdict, dataclass, replace

import numpy as np

from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion.skeleton import NUM_JOINTS

from .stream import StreamInputError, StreamSettings, _raise_or_return

MAX_PROCESSES = 8


@dataclass(frozen=True)
class RemoteState:
    """Handle to one stream whose StreamState lives in worker `worker` (counters mirrored: each
    step and flush returns a new handle with the worker's counts)."""

    worker: int
    sid: int
    frames_in: int = 0
    frames_out: int = 0
    rejected: int = 0
    frames_done: int = 0  # model frames denoised (StreamState.frames_done)
    conditioned: int = 0  # StreamState.conditioned


def _counters(st) -> tuple:
    return (st.frames_in, st.frames_out, st.rejected, st.frames_done, st.conditioned)


class _Worker:
    """One worker's Stylizer and its streams' states, answering the pool's requests: the same
    code in a spawned process (`_worker_main`) and in the caller's own (`_LocalConn`)."""

    def __init__(self, sty):
        self.sty = sty
        self.states = {}

    def handle(self, msg) -> tuple:
        """One request -> its answer; an exception becomes ("error", text), never the worker's end."""
        try:
            return self._handle(msg)
        except Exception as e:  # noqa: BLE001 - one bad request must not end the worker
            return ("error", f"{type(e).__name__}: {e}")

    def _handle(self, msg) -> tuple:
        op, sty, states = msg[0], self.sty, self.states
        if op == "step":
            return self._step(*msg[1:])
        if op == "quit":
            return ("ok",)
        if op == "flush":
            fr, st = sty.flush(states[msg[1]])
            states[msg[1]] = st
            return ("ok", (fr.t, fr.rot, fr.root_pos, _counters(st)))
        if op == "init":
            _, sid, style_, seed, strength = msg
            states[sid] = sty.init_state(style_, seed=seed, strength=strength)
            return ("ok",)
        if op == "close":
            states.pop(msg[1], None)
            return ("ok",)
        if op in ("set_style", "set_strength", "blend", "set_ground"):
            states[msg[1]] = getattr(sty, op)(states[msg[1]], *msg[2:])
            return ("ok",)
        if op == "warmup":
            return ("ok", sty.warmup(msg[1]))
        if op == "add_style":  # a style clip loaded by the caller (runtime/admission.py StyleClips)
            import torch

            sty.add_style(msg[1], torch.from_numpy(msg[2]))
            return ("ok",)
        if op == "remove_style":
            sty.remove_style(msg[1])
            return ("ok",)
        return ("error", f"unknown request {op!r}")

    def _step(self, sids: list, *packed) -> tuple:
        """Packed request (`_pack`): stream ids and their frames -> ("ok", per stream: None |
        error text, the output frames packed, counters)."""
        errs: list = [None] * len(sids)
        ctr: list = [(0, 0, 0, 0)] * len(sids)
        known = []
        for j, (sid, fr) in enumerate(zip(sids, _unpack(*packed))):
            if sid in self.states:
                known.append((j, fr, self.states[sid]))
            else:
                errs[j] = "no such stream in its worker (closed?)"
        res = self.sty.step_many([(fr, st) for _, fr, st in known])
        outs = [PoseFrames.empty()] * len(sids)
        for i, ((j, _, st), r) in enumerate(zip(known, res)):
            # the stylizer returns new states (a rejected stream's, its count, on the error)
            st = self.states[sids[j]] = getattr(r, "state", st) if isinstance(r, Exception) else r[1]
            ctr[j] = _counters(st)
            if isinstance(r, Exception):  # the parent puts back its own stream number
                errs[j] = str(r).removeprefix(f"stream {i}: ")
            else:
                outs[j] = r[0]
        return ("ok", errs, *_pack(outs), ctr)


def _pack(frames: list[PoseFrames]) -> tuple:
    """Several streams' frames -> (frames per stream, t (N,), rot (N, J, 4), root (N, 3)), all
    concatenated: three arrays per message, not three per stream (pickling small arrays one by
    one cost ~0.4 ms per exchange of 8 streams). Both directions of a step use it."""
    fr = PoseFrames.concat(frames)
    return [len(f) for f in frames], fr.t, fr.rot, fr.root_pos, fr.contacts


def _unpack(counts: list[int], t, rot, root, contacts=None) -> list[PoseFrames]:
    """`_pack`'s inverse: views into the arrays (contacts: the grounding stage's, or None)."""
    out, a = [], 0
    for n in counts:
        b, a = a, a + n
        out.append(PoseFrames(t[b:a], rot[b:a], root[b:a], None if contacts is None else contacts[b:a]))
    return out


def _worker_main(conn, checkpoint, settings: dict, style) -> None:
    import torch

    from .stream import Stylizer

    torch.set_num_threads(1)
    try:
        sty = Stylizer.from_checkpoint(checkpoint, style=style, settings=StreamSettings.from_dict(settings))
    except Exception as e:  # noqa: BLE001 - reported to the parent, which raises it
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    conn.send(("ready", sty.styles, sty.default_style, sty.checkpoint_path, sty.distilled))
    worker = _Worker(sty)
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        conn.send(worker.handle(msg))
        if msg[0] == "quit":
            return


def _packable(fr: PoseFrames) -> bool:
    n = len(fr.t) if np.ndim(fr.t) == 1 else -1
    return np.shape(fr.rot) == (n, NUM_JOINTS, 4) and np.shape(fr.root_pos) == (n, 3)


class _LocalConn:
    """Worker 0 in the caller's own process, behind the Connection calls the pool makes: `send`
    keeps the request, `recv` answers it. The pool sends to every worker before it collects,
    so this share is computed while the spawned workers compute theirs: N shares on N cores
    with N - 1 processes (a third process on two cores took CPU from both workers), and one
    pipe exchange less per call."""

    def __init__(self, worker: _Worker):
        self.worker = worker
        self._msg = None

    def send(self, msg) -> None:
        self._msg = msg

    def poll(self, timeout=None) -> bool:
        return True

    def recv(self):
        msg, self._msg = self._msg, None
        if msg is None:
            raise EOFError
        return self.worker.handle(msg)

    def close(self) -> None:
        pass


class ProcessPool:
    """Implements StylizerProtocol (runtime/stylizer.py) over worker processes."""

    name = "umsd-streaming"
    runs_inline = False  # the server steps it on its worker thread
    loads_clips = True  # add_style registers a clip in every share

    def __init__(self, checkpoint=None, settings: StreamSettings | None = None, workers: int = 2,
                 style: str | None = None, timeout_s: float = 120.0, local=True):
        """workers: shares of the streams, one per core. local=True: share 0 runs in this process
        (which then uses one torch intra-op thread) and workers - 1 processes are spawned;
        local=False spawns all of them; local=a Stylizer already built here (from the same
        checkpoint and settings) serves as share 0 instead of loading a second one."""
        if not isinstance(workers, int) or not 1 <= workers <= MAX_PROCESSES:
            raise ValueError(f"workers must be an integer in [1, {MAX_PROCESSES}], got {workers!r}")
        self.settings = settings or StreamSettings()
        self.workers = workers
        self.style_length = None  # known when share 0 runs here
        self.timeout_s = timeout_s
        ctx = mp.get_context("spawn")  # a fresh interpreter: no forked torch / OpenMP state
        self._conns, self._procs = [], []
        for _ in range(workers - 1 if local else workers):
            a, b = ctx.Pipe()
            p = ctx.Process(target=_worker_main, args=(b, checkpoint, asdict(self.settings), style), daemon=True)
            p.start()
            b.close()
            self._conns.append(a)
            self._procs.append(p)
        try:
            if local:  # loads while the spawned workers load theirs
                import torch

                from .stream import Stylizer

                torch.set_num_threads(1)
                sty = local if isinstance(local, Stylizer) else \
                    Stylizer.from_checkpoint(checkpoint, style=style, settings=self.settings)
                if sty.settings != self.settings:
                    raise ValueError(f"the local Stylizer's settings {sty.settings} differ from the pool's {self.settings}")
                self._conns.insert(0, _LocalConn(_Worker(sty)))
                self._procs.insert(0, None)
                self.style_length = sty.style_length
                ready = [("ready", sty.styles, sty.default_style, sty.checkpoint_path, sty.distilled)]
            else:
                ready = [self._reply(0)]
            ready += [self._reply(i) for i in range(1, workers)]
        except BaseException:
            self.close()
            raise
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
            raise RuntimeError(self._gone(i)) from None
        if msg[0] == "error":
            raise ValueError(msg[1])
        return msg

    def _gone(self, i: int) -> str:
        p = self._procs[i]
        return f"stylizer worker {i} has exited (code {p.exitcode})" if p is not None else \
            f"stylizer share {i} (this process) lost its request"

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
            raise RuntimeError(self._gone(i)) from None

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

    def add_style(self, name: str, positions) -> None:
        """Register a style clip's (S, 63) positions under `name` in every share."""
        pos = np.asarray(positions, np.float32)
        for i in range(self.workers):
            self._call(i, "add_style", name, pos)
        if name not in self._styles:
            self._styles.append(name)

    def remove_style(self, name: str) -> None:
        for i in range(self.workers):
            self._call(i, "remove_style", name)
        if name in self._styles:
            self._styles.remove(name)

    def blend(self, st: RemoteState, a: str, b: str, w: float) -> RemoteState:
        self._call(st.worker, "blend", st.sid, a, b, w)
        return st

    def set_ground(self, st: RemoteState, on: bool) -> RemoteState:
        self._call(st.worker, "set_ground", st.sid, on)
        return st

    @staticmethod
    def _mirror(st: RemoteState, c) -> RemoteState:
        """st with the worker's counters c (frames_in, frames_out, rejected, frames_done, conditioned)."""
        return replace(st, **dict(zip(("frames_in", "frames_out", "rejected", "frames_done", "conditioned"), c)))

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
            good = []
            for k in ks:
                fr = items[k][0]
                if not isinstance(fr, PoseFrames):
                    results[k] = StreamInputError(f"stream {k}: expected PoseFrames, got {type(fr).__name__}")
                elif not _packable(fr):  # would break the concatenation for its neighbours
                    results[k] = StreamInputError(f"stream {k}: bad shapes t {np.shape(fr.t)}, rot "
                                                  f"{np.shape(fr.rot)}, root_pos {np.shape(fr.root_pos)}")
                else:
                    good.append(k)
            msg = ("step", [items[k][1].sid for k in good], *_pack([items[k][0] for k in good]))
            try:
                self._send(w, msg)
                sent.append((w, good))
            except RuntimeError as e:
                for k in good:
                    results[k] = e
        for w, ks in sent:
            try:
                _, errs, counts, t, rot, root, contacts, ctr = self._reply(w)
            except (RuntimeError, ValueError) as e:
                for k in ks:
                    results[k] = RuntimeError(str(e))
                continue
            for k, err, fr, c in zip(ks, errs, _unpack(counts, t, rot, root, contacts), ctr):
                st = self._mirror(items[k][1], c)
                if err is None:
                    results[k] = (fr, st)
                else:  # as Stylizer.step_many: the rejection carries the state that counts it
                    results[k] = StreamInputError(f"stream {k}: {err}")
                    results[k].state = st
        return results

    def step(self, frames: PoseFrames, st: RemoteState):
        return _raise_or_return(self.step_many([(frames, st)])[0])

    def flush(self, st: RemoteState):
        _, (t, rot, root, c) = self._call(st.worker, "flush", st.sid)
        return PoseFrames(t, rot, root), self._mirror(st, c)

    def warmup(self, n_streams: int = 1, fps: float = 60.0) -> float:
        """Every worker warms up its share of n_streams (in parallel). Returns the slowest's seconds."""
        shares = [n_streams // self.workers + (1 if i < n_streams % self.workers else 0) for i in range(self.workers)]
        live = [i for i, n in enumerate(shares) if n]
        with self._lock:
            for i in live:
                self._send(i, ("warmup", shares[i]))
            return max(self._reply(i)[1] for i in live) if live else 0.0

    def graphs(self) -> dict:
        """{}: each share compiles its own window graphs; there is no one answer to report."""
        return {}

    def close(self) -> None:
        for i, c in enumerate(self._conns):
            try:
                c.send(("quit",))
                c.poll(5.0) and c.recv()
            except (BrokenPipeError, OSError, EOFError):
                pass
            c.close()
        for p in self._procs:
            if p is None:  # the caller's own share
                continue
            p.join(5.0)
            if p.is_alive():
                p.kill()
        self._conns, self._procs = [], []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
