"""The live server: sources -> per-avatar streams -> one (batched) stylizer call -> sinks.

One asyncio loop owns everything. Each source has a reader task that pushes frames into
its avatar's inbox and wakes the processing loop, which takes every avatar's waiting input,
calls the stylizer once for all of them (`step_many` when the stylizer has it, else one
`step` per avatar), and hands the published frames to every sink. Frames that arrive while
a step is running are batched into the next one, so batching grows with load by itself.
A stylizer that is not `runs_inline` steps on one worker thread so sockets stay serviced.

Control commands (WebSocket, OSC) are validated by adapters/control.py, then checked here
against the avatars and styles, and applied between steps, never while a step holds the
states. Adding or removing avatars works the same way.

Guards (docs/LIVE.md, reliability): a source's rate must lie in [MIN_SOURCE_FPS,
MAX_SOURCE_FPS]; every frame a source hands over is checked (finite, quaternion norms ~1,
and for live inputs |root| <= MAX_ROOT_CM) before it reaches a stream; the reader yields to
the loop after each batch, so a source that never suspends cannot starve it; a stylizer
output that is not finite never reaches a sink: the stream's state is replaced by a fresh
one with the same style and strength, and the server says so. Drops are reported at most
once per DROP_LOG_EVERY_S per input or control port, as counts by reason.
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import math
import os
import re
import sys
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from umsd_live.adapters.base import Counters, Sink, Source, SourceClosed, now
from umsd_live.adapters.control import ControlCommand, MAX_SPEC
from umsd_live.adapters.pose_schema import AVATAR_RE, MAX_ROOT_CM
from umsd_live.model.motion.frames import PoseFrames

from .recorder import PageRecorder
from .server_stream import AvatarStream
from .stylizer import StylizerProtocol
from .admission import (BVH_IN_PROCESS_BYTES, CLIP_PREFIX, MAX_AVATAR_BVH_BYTES, LoadMeter, StyleClips, admit,
                        read_in_process)

MAX_AVATARS = 16
MAX_HEAVY_WAITING = 4  # control commands waiting to read a file (beyond: refused, "busy")
MIN_SOURCE_FPS, MAX_SOURCE_FPS = 1.0, 1000.0  # frames per second of a source, speed included
DROP_LOG_EVERY_S = 2.0
WEB_VIEWER_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "web_viewer")


@dataclass
class LiveConfig:
    inputs: list[dict] = field(default_factory=lambda: [{"spec": "demo"}])  # {spec, name?, speed?, loop?}
    style: str | None = None
    zmq_pub: str | None = "tcp://127.0.0.1:5557"
    vmc_out: str | None = "127.0.0.1:39539"
    vmc_avatar: str | None = None
    http_port: int | None = 8765
    osc_control_port: int | None = 39570
    host: str = "127.0.0.1"
    bind_all: bool = False
    allowed_hosts: list[str] = field(default_factory=list)  # extra Host names the viewer's WebSocket accepts
    no_bundle: bool = False
    duration: float | None = None
    stale_after_s: float = 0.5
    resume_s: float = 0.2
    hold_hz: float = 10.0
    stats_every_s: float = 2.0
    record_dir: str | None = None
    replay_speed: float = 1.0
    loop_replay: bool = True
    web_dir: str = WEB_VIEWER_DIR
    workers: int = 1  # stylizer worker processes (runtime/procpool.py)
    compile: bool = True  # compile the warm-up's window graphs (StreamSettings.compile)
    ground: bool = True  # the grounding stage (model/motion/ground.py); per avatar: the "ground" control
    # newest wins: a frame that waited longer than this for the stylizer is not stylised (dropped,
    # "superseded"), so a slow or contended machine sheds frames instead of queueing latency
    max_lag_s: float = 0.08
    max_load: float = 0.8  # admission: refuse an avatar whose projected stylizer load passes this
    # step the stylizer on the event loop's own thread instead of a worker thread: no GIL handoffs
    # between the two (benchmarks/bench_hog.py measures both under a CPU hog)
    step_inline: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.workers, int) or isinstance(self.workers, bool) or not 1 <= self.workers <= 8:
            raise ValueError(f"workers must be an integer in [1, 8], got {self.workers!r}")
        if not isinstance(self.compile, bool):  # a TOML string such as "no" would read as true
            raise ValueError(f"compile must be true or false, got {self.compile!r}")
        if not isinstance(self.step_inline, bool):
            raise ValueError(f"step_inline must be true or false, got {self.step_inline!r}")
        if not isinstance(self.ground, bool):
            raise ValueError(f"ground must be true or false, got {self.ground!r}")
        if not (isinstance(self.allowed_hosts, (list, tuple)) and all(isinstance(h, str) for h in self.allowed_hosts)):
            raise ValueError(f"allowed_hosts must be a list of host names, got {self.allowed_hosts!r}")
        if not (isinstance(self.replay_speed, (int, float)) and math.isfinite(self.replay_speed)
                and 0.0 < self.replay_speed <= 100.0):
            raise ValueError(f"replay_speed must be in (0, 100], got {self.replay_speed!r}")
        for key, lo, hi in (("max_lag_s", 0.0, 10.0), ("max_load", 0.0, 10.0)):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and lo < v <= hi):
                raise ValueError(f"{key} must be in ({lo:g}, {hi:g}], got {v!r}")
        if self.bind_all and self.host == "127.0.0.1":
            self.host = "0.0.0.0"


def _torch_threads() -> int | None:
    """This thread's torch intra-op thread count (None when torch is not loaded)."""
    torch = sys.modules.get("torch")
    return torch.get_num_threads() if torch is not None else None


def _same_threads(n: int | None) -> None:
    """First call in the stylizer's thread. OpenMP's thread count is a per-thread setting: the
    main thread's torch.set_num_threads does not reach a new thread, where OpenMP regions (the
    compiled window graphs' kernels) then start a team of one thread per core. Measured, one
    stream at 30 fps on the committed student: 3.5 ms median per step in a fresh thread, 0.93
    with this call, 0.97 on the main thread."""
    if n is not None:
        sys.modules["torch"].set_num_threads(n)


class LiveServer:
    def __init__(self, cfg: LiveConfig, stylizer: StylizerProtocol, make_source: Callable[[dict, LiveConfig], Source],
                 sinks: list[Sink] | None = None, log: Callable[[str], None] = print) -> None:
        self.cfg, self.stylizer, self.make_source, self.log = cfg, stylizer, make_source, log
        self.sinks: list[Sink] = list(sinks or [])
        self.ws = None  # the WebSocketServer sink, when the viewer is on
        self.osc_control = None
        self.recorder = PageRecorder()  # the viewer's record start/stop (runtime/recorder.py)
        self.avatars: dict[str, AvatarStream] = {}
        self._wake = asyncio.Event()
        self._stop = asyncio.Event()
        self._controls: list[tuple[ControlCommand, asyncio.Future]] = []
        self._executor = None if stylizer.runs_inline or cfg.step_inline else \
            concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="stylizer", initializer=_same_threads,
                                                  initargs=(_torch_threads(),))
        self._next_id = 0
        self._setup: dict[str, dict] = {}  # avatar -> the style/strength calls to rebuild its state
        self.resets: dict[str, int] = {}  # avatar -> states replaced after a non-finite output
        self._drops_seen: dict[str, dict] = {}  # counter name -> reasons at the last drop report
        self._last_log: dict[str, float] = {}  # rate-limited log lines: key -> when last written
        self.ticks = 0
        self.step_ms: list[float] = []
        self.started = False
        self.meter = LoadMeter()  # admission control (runtime/admission.py)
        self.clips = StyleClips(stylizer)  # style clips by path: loaded off the loop, LRU-bounded
        self._stream_drops: dict[str, Counters] = {}  # avatar -> the server's own drops, by reason
        self._heavy = asyncio.Semaphore(1)  # control work that loads files: one at a time
        self._heavy_waiting = 0
        self._ready: dict[str, Source] = {}  # add_avatar: sources loaded off the loop, not installed yet

    # -- lifecycle ----------------------------------------------------------------------------
    def request_stop(self) -> None:
        self._stop.set()
        self._wake.set()

    async def start(self) -> None:
        for s in self.sinks:
            await s.start()
        if self.ws is not None:
            self.ws.downloads = self.recorder.path_of  # GET /recordings/<name>
            await self.ws.start()
        if self.osc_control is not None:
            await self.osc_control.start()
        for inp in self.cfg.inputs:
            await self.add_avatar(inp)
        self.started = True

    async def serve(self) -> None:
        """Process until request_stop() or --duration."""
        await self._loop(None if self.cfg.duration is None else now() + self.cfg.duration)

    async def run(self) -> None:
        await self.start()
        try:
            await self.serve()
        finally:
            await self.shutdown()

    async def shutdown(self) -> None:
        for name in list(self.avatars):
            await self._remove(name, quiet=True)
        for src in [x for x in self._ready.values() if x is not None]:  # prepared, never installed
            src.stop()
        self._ready.clear()
        self.recorder.close()
        for s in self.sinks:
            try:
                await s.aclose()
            except Exception as e:  # keep closing the others
                self.log(f"  closing {s.kind}: {e}")
        if self.osc_control is not None:
            self.osc_control.close()
        if self._executor is not None:
            self._executor.shutdown(wait=True)
        self.log("umsd live: stopped, every socket closed")

    @property
    def all_sinks(self) -> list[Sink]:
        return self.sinks + [self.recorder] + ([self.ws] if self.ws is not None else [])

    # -- avatars ------------------------------------------------------------------------------
    async def add_avatar(self, inp: dict) -> str:
        """A new avatar, from start-up or over the control channel (as two halves: the source is
        made and loaded in a worker thread, `prepare_avatar`, then installed between ticks)."""
        name = await self.prepare_avatar(inp, admission=self.started)
        return await self.install_avatar(name, inp)

    def _pick_name(self, inp: dict) -> str:
        if len(self.avatars) + len(self._ready) >= MAX_AVATARS:
            raise ValueError(f"at most {MAX_AVATARS} avatars")
        name = inp.get("name") or ""
        if not name:
            while f"a{self._next_id}" in self.avatars or f"a{self._next_id}" in self._ready:
                self._next_id += 1
            name = f"a{self._next_id}"
            self._next_id += 1
        if not AVATAR_RE.match(name) or name in self.avatars or name in self._ready:
            raise ValueError(f"avatar name {name!r} is taken or invalid (1-32 of A-Z a-z 0-9 _ . -)")
        return name

    def _make_source(self, inp: dict) -> Source:
        """(worker thread) the avatar's source, its file read and checked (size, rate)."""
        kind, _, rest = str(inp["spec"]).partition(":")
        if kind == "bvh" and self.started and os.path.isfile(rest):  # over the control channel: bounded
            size = os.path.getsize(rest)
            if size > MAX_AVATAR_BVH_BYTES:
                raise ValueError(f"bvh input {rest[:80]}: {size / 2**20:.0f} MiB, at most "
                                 f"{MAX_AVATAR_BVH_BYTES / 2**20:.0f} MiB over the control channel")
            if size > BVH_IN_PROCESS_BYTES and "motion" not in inp:
                inp = {**inp, "motion": read_in_process(rest)}
        src = self.make_source(inp, self.cfg)
        fps = float(src.fps_hint)
        if not (math.isfinite(fps) and MIN_SOURCE_FPS <= fps <= MAX_SOURCE_FPS):
            src.stop()
            raise ValueError(f"input {str(inp['spec'])[:80]}: {fps:g} frames/s, expected "
                             f"{MIN_SOURCE_FPS:g}-{MAX_SOURCE_FPS:g} (rate x speed)")
        return src

    async def prepare_avatar(self, inp: dict, admission: bool = True) -> str:
        """Reserve the avatar's name and make its source off the event loop (a BVH input is parsed
        there: a 49 MB file froze every avatar for 3.8 s when it was parsed on the loop), then check
        that the machine sustains it (`admit`). -> the name, its source waiting in self._ready."""
        name = self._pick_name(inp)
        self._ready[name] = None  # reserved while it loads
        try:
            src = await asyncio.to_thread(self._make_source, inp)
            if admission:
                fps_now = sum(a.fps for a in self.avatars.values() if not a.stale)
                fps_now += sum(s.fps_hint for s in self._ready.values() if s is not None)
                why = admit(self.meter, fps_now, float(src.fps_hint), self.cfg.max_load)
                if why is not None:
                    src.stop()
                    raise ValueError(f"add_avatar {name} refused: {why}")
        except BaseException:
            self._ready.pop(name, None)
            raise
        self._ready[name] = src
        return name

    async def install_avatar(self, name: str, inp: dict) -> str:
        """The prepared source started and its stream state made (between ticks: the state comes
        from the stylizer, which a running step must not share)."""
        src = self._ready.pop(name)
        try:
            await src.start()
        except BaseException:
            src.stop()
            raise
        setup = {"style": ("set_style", (self.cfg.style, 0.0)) if self.cfg.style else None, "strength": None}
        state = self._fresh_state(setup)
        style = self.cfg.style or self.stylizer.default_style or self.stylizer.styles[0]
        self._setup[name] = setup
        a = AvatarStream(name, src, inp["spec"], state, _label(style), stale_after_s=self.cfg.stale_after_s,
                         resume_s=self.cfg.resume_s)
        a.task = asyncio.get_running_loop().create_task(self._read(a), name=f"source-{name}")
        self.avatars[name] = a
        self._stream_drops[name] = Counters()
        self.log(f"  input  [{name}] {src.describe()}")
        self._announce()
        return name

    def _fresh_state(self, setup: dict):
        """A new stylizer state with the avatar's style (no crossfade), strength and grounding applied."""
        sty = self.stylizer
        setters = {"set_style": sty.set_style, "set_strength": sty.set_strength, "set_ground": sty.set_ground}
        state = sty.init_state()
        for key in ("style", "strength", "ground"):
            if setup.get(key) is not None:
                fn, args = setup[key]
                state = _apply(setters[fn], state, *args)
        return state

    def _reset_state(self, a: AvatarStream, lost: int) -> None:
        """The stream's output went non-finite: its state is bad for good; start it afresh."""
        old, n = a.state, self.resets.get(a.name, 0) + 1
        self.resets[a.name] = n
        a.stats.dropped += lost
        self._drops(a.name).drop("nonfinite_output", lost)
        a.state = self._fresh_state(self._setup.get(a.name, {}))
        try:
            self.stylizer.close_state(old)
        except Exception:  # noqa: BLE001 - the fresh state is what matters
            pass
        if self._log_allowed(f"reset {a.name}"):
            self.log(f"  [{a.name}] stylizer output not finite: {lost} frame(s) dropped, stream state reset "
                     f"(reset {n})")

    def _log_allowed(self, key: str) -> bool:
        """At most one line per key per DROP_LOG_EVERY_S (the counters keep the full count)."""
        t, last = now(), self._last_log.get(key)
        if last is not None and t - last < DROP_LOG_EVERY_S:
            return False
        self._last_log[key] = t
        return True

    def _checked(self, a: AvatarStream, fr: PoseFrames) -> PoseFrames | None:
        """The frames a source handed over that are finite and physical; the rest counted."""
        rot = np.asarray(fr.rot, np.float64)
        root = np.asarray(fr.root_pos, np.float64)
        finite = np.isfinite(fr.t) & np.isfinite(rot).all(axis=(1, 2)) & np.isfinite(root).all(axis=1)
        with np.errstate(invalid="ignore", over="ignore"):
            norm = np.linalg.norm(rot, axis=-1)
            ok = finite & ((norm >= 0.5) & (norm <= 2.0)).all(axis=1)
            if not a.source.clocked:  # a looping replay's ground travel grows by design; live input does not
                ok &= np.abs(root).max(axis=1) <= MAX_ROOT_CM
        if ok.all():
            return fr
        c = a.source.counters
        if (~finite).any():
            c.drop("nonfinite", int((~finite).sum()))
        if (finite & ~ok).any():
            c.drop("range", int((finite & ~ok).sum()))
        if not ok.any():
            return None
        return PoseFrames(fr.t[ok], fr.rot[ok], fr.root_pos[ok])

    async def _remove(self, name: str, quiet: bool = False) -> None:
        a = self.avatars.pop(name)
        self._setup.pop(name, None)
        self._stream_drops.pop(name, None)
        a.closed = True
        a.source.stop()
        if a.task is not None:
            a.task.cancel()
            try:
                await a.task
            except (asyncio.CancelledError, Exception):
                pass
        for s in self.all_sinks:
            s.avatar_removed(name)
        try:  # a ProcessPool holds the state remotely
            self.stylizer.close_state(a.state)
        except Exception as e:  # noqa: BLE001 - a dead worker must not stop the removal
            self.log(f"  [{name}] stylizer state not released: {type(e).__name__}: {e}")
        if not quiet:
            self.log(f"  removed [{name}]")
            self._announce()

    async def _read(self, a: AvatarStream) -> None:
        while True:
            try:
                fr = await a.source.recv()
            except SourceClosed as e:
                if not a.closed:  # not the server removing it: the input really ended
                    self.log(f"  input  [{a.name}] ended: {e} (holding its last pose)")
                return
            except asyncio.CancelledError:
                raise
            except Exception as e:  # a source bug: stop that stream only, keep the server up
                self.log(f"  input  [{a.name}] failed: {type(e).__name__}: {e}")
                return
            fr = self._checked(a, fr)
            if fr is not None:
                a.push(fr)
                self._wake.set()
            # a source whose recv() returns without suspending (a clock far behind, a burst)
            # must not starve the loop: the sockets, the controls and --duration
            await asyncio.sleep(0)

    # -- control ------------------------------------------------------------------------------
    async def control(self, cmd: ControlCommand) -> dict:
        """Validated command -> prepared off the event loop where it reads a file (a style clip, a
        BVH input: `_prepare`), then applied between steps; returns {"ok": bool, ...}."""
        try:
            cmd = await self._prepare(cmd)
        except Exception as e:  # noqa: BLE001 - a bad file or a refusal: the reply says why
            return {"ok": False, "op": cmd.op, "error": " ".join(str(e).split()) or type(e).__name__}
        fut = asyncio.get_running_loop().create_future()
        self._controls.append((cmd, fut))
        self._wake.set()
        return await fut

    def _targets(self, avatar: str) -> list[AvatarStream]:
        if avatar == "*":
            return list(self.avatars.values())
        if avatar not in self.avatars:
            raise ValueError(f"no avatar {avatar!r} (avatars: {', '.join(self.avatars) or 'none'})")
        return [self.avatars[avatar]]

    async def _prepare(self, cmd: ControlCommand) -> ControlCommand:
        """The file work of a command, in worker threads, one at a time (MAX_HEAVY_WAITING more
        may wait; beyond that the command is refused): a style clip given by path is read into
        the style cache's pending entries (its name becomes the cache key), an add_avatar's
        source is made and admitted (its name reserved)."""
        names = [cmd.style] if cmd.op == "style" else [cmd.a, cmd.b] if cmd.op == "blend" else []
        if cmd.op != "add_avatar" and all(n in self.stylizer.styles for n in names):
            return cmd
        if cmd.op == "add_avatar" and len(cmd.spec) > MAX_SPEC:
            raise ValueError("spec too long")
        if self._heavy_waiting >= MAX_HEAVY_WAITING:
            raise ValueError(f"busy: {self._heavy_waiting} control commands are loading files; try again")
        self._heavy_waiting += 1
        try:
            async with self._heavy:
                if cmd.op == "add_avatar":
                    name = await self.prepare_avatar({"spec": cmd.spec, "name": cmd.name,
                                                      "speed": self.cfg.replay_speed, "loop": self.cfg.loop_replay})
                    return replace(cmd, name=name)
                keys = [await self.clips.load(n) for n in names]
        finally:
            self._heavy_waiting -= 1
        return replace(cmd, style=keys[0]) if cmd.op == "style" else replace(cmd, a=keys[0], b=keys[1])

    def _styles_in_use(self) -> set[str]:
        """Every style name an avatar's state was built from (the clip cache keeps them)."""
        used = {self.cfg.style} if self.cfg.style else set()
        for setup in self._setup.values():
            fn_args = setup.get("style")
            if fn_args is not None:
                used.update(x for x in fn_args[1] if isinstance(x, str))
        return used

    def _check_style(self, s: str) -> None:
        if s in self.stylizer.styles:
            return
        if s.lower().endswith(".bvh") and os.path.isfile(s):
            return
        raise ValueError(f"unknown style {s[:60]!r}; styles: {', '.join(self.stylizer.styles)} or a .bvh clip path")

    async def _apply_controls(self) -> None:
        todo, self._controls = self._controls, []
        for cmd, fut in todo:
            try:
                res = await self._apply_one(cmd)
                res = {"ok": True, "op": cmd.op, **res}
            except Exception as e:  # validation against live state: report, never raise
                res = {"ok": False, "op": cmd.op, "error": str(e)}
            if not fut.done():
                fut.set_result(res)
        if todo and self.clips.supported:
            self.clips.evict(self._styles_in_use())

    async def _apply_one(self, cmd: ControlCommand) -> dict:
        st = self.stylizer
        if cmd.op == "style":
            self.clips.register(cmd.style)  # a clip read by _prepare (a no-op for a bank style)
            self._check_style(cmd.style)
            for a in self._targets(cmd.avatar):
                a.state = _apply(st.set_style, a.state, cmd.style, cmd.crossfade)
                a.style = _label(cmd.style)
                self._setup.setdefault(a.name, {})["style"] = ("set_style", (cmd.style, 0.0))
            return {"style": cmd.style}
        if cmd.op == "strength":
            for a in self._targets(cmd.avatar):
                a.state = _apply(st.set_strength, a.state, cmd.value)
                a.strength = cmd.value
                self._setup.setdefault(a.name, {})["strength"] = ("set_strength", (cmd.value,))
            return {"value": cmd.value}
        if cmd.op == "ground":
            for a in self._targets(cmd.avatar):
                a.state = _apply(st.set_ground, a.state, cmd.on)
                a.ground = cmd.on
                self._setup.setdefault(a.name, {})["ground"] = ("set_ground", (cmd.on,))
            return {"on": cmd.on}
        if cmd.op == "blend":
            self.clips.register(cmd.a)
            self.clips.register(cmd.b)
            self._check_style(cmd.a)
            self._check_style(cmd.b)
            for a in self._targets(cmd.avatar):
                a.state = _apply(st.blend, a.state, cmd.a, cmd.b, cmd.w)
                self._setup.setdefault(a.name, {})["style"] = ("blend", (cmd.a, cmd.b, cmd.w))
                a.style = f"{_label(cmd.a)}*{1 - cmd.w:.2f}+{_label(cmd.b)}*{cmd.w:.2f}"
            return {"a": cmd.a, "b": cmd.b, "w": cmd.w}
        if cmd.op == "add_avatar":
            if len(cmd.spec) > MAX_SPEC:
                raise ValueError("spec too long")
            inp = {"spec": cmd.spec, "name": cmd.name, "speed": self.cfg.replay_speed, "loop": self.cfg.loop_replay}
            if self._ready.get(cmd.name) is not None:  # prepared by control(): made and admitted
                return {"avatar": await self.install_avatar(cmd.name, inp)}
            return {"avatar": await self.add_avatar(inp)}
        if cmd.op == "remove_avatar":
            self._targets(cmd.avatar)
            await self._remove(cmd.avatar)
            return {"avatar": cmd.avatar}
        if cmd.op == "record":
            return self.recorder.control(cmd.avatar, cmd.on, list(self.avatars))
        raise ValueError(f"unknown op {cmd.op}")

    # -- processing -----------------------------------------------------------------------------
    async def _loop(self, t_end: float | None) -> None:
        t_stats = t_drops = now()
        check = 0.02  # staleness / hold / stats checks run at least this often
        while not self._stop.is_set():
            timeout = check if t_end is None else max(0.0, min(check, t_end - now()))
            try:
                await asyncio.wait_for(self._wake.wait(), timeout)
            except asyncio.TimeoutError:
                pass
            self._wake.clear()
            if self._controls:
                await self._apply_controls()
            await self._tick()
            t = now()
            if self.cfg.stats_every_s and t - t_stats >= self.cfg.stats_every_s:
                self._print_stats(t - t_stats)
                t_stats = t
            if t - t_drops >= DROP_LOG_EVERY_S:
                self._report_drops(t - t_drops)
                t_drops = t
            if t_end is not None and t >= t_end:
                break
        if self._controls:  # answer anything still waiting so no caller hangs
            for _, fut in self._controls:
                if not fut.done():
                    fut.set_result({"ok": False, "error": "server stopping"})
            self._controls = []

    def _supersede(self, a: AvatarStream, t: float) -> None:
        """Newest wins: the frames in a's inbox that arrived more than max_lag_s ago are not
        stylised (counted "superseded"); the newest one always is. Under CPU contention the
        ticks come late and the inbox fills: stylising every waiting frame made each tick longer
        and latency grew to a 2 s p99 (issue 19, defect 12); now it is bounded by max_lag_s plus
        one tick."""
        n = sum(len(p) for p, _ in a.inbox)
        old = min(n - 1, sum(int((p.t < t - self.cfg.max_lag_s).sum()) for p, _ in a.inbox))
        if old <= 0:
            return
        left, keep = old, []
        for p, ti in a.inbox:
            if left >= len(p):
                left -= len(p)
                continue
            keep.append((p.slice(left, len(p)) if left else p, ti))
            left = 0
        a.inbox = keep
        a.stats.dropped += old
        self._drops(a.name).drop("superseded", old)
        # the stylizer's timeline skips the superseded span (as after a dropout): it denoises model
        # frames for the time it is given, so a gap kept in it cost the same windows as the frames
        # it replaced and a starved machine never caught up (measured: 1-4 fps out, 0.6-3 s latency)
        if a.last_in_t is not None and not a.stale:
            gap = float(keep[0][0].t[0]) - a.last_in_t - 1.0 / max(a.fps, 1.0)
            if gap > 0:
                a.shift += gap

    def _drops(self, name: str) -> Counters:
        """The server's own drops of one avatar's frames, by reason (its source counts its own)."""
        return self._stream_drops.setdefault(name, Counters())

    async def _tick(self) -> None:
        t_tick = time.perf_counter()
        t = now()
        for a in self.avatars.values():
            if a.inbox:
                self._supersede(a, t)
        batch = [(a, a.take()) for a in list(self.avatars.values()) if a.inbox]
        batch = [(a, fr) for a, fr in batch if fr is not None]
        out = []
        if batch:
            t0 = time.perf_counter()
            pairs = [(fr, a.state) for a, fr in batch]
            if self._executor is None:
                results = self._step_safe(pairs, batch)
            else:
                results = await asyncio.get_running_loop().run_in_executor(self._executor, self._step_safe,
                                                                           pairs, batch)
            self.step_ms.append((time.perf_counter() - t0) * 1e3)
            if len(self.step_ms) > 10000:
                del self.step_ms[:5000]
            t_pub = now()
            for (a, _), (styled, state) in zip(batch, results):
                if a.closed:
                    continue
                if not (np.isfinite(styled.rot).all() and np.isfinite(styled.root_pos).all()):
                    self._reset_state(a, len(styled))
                    continue
                a.state = state
                out.extend(a.finish(styled, t_pub))
            self.ticks += 1
        t = now()
        for a in self.avatars.values():
            held = a.check_stale(t, self.cfg.hold_hz)
            if held is not None:
                out.append(held)
        if out:
            for s in self.all_sinks:
                try:
                    s.send(out)
                except Exception as e:  # one sink's failure must not stop the others
                    s.counters.drop("error")
                    if self._log_allowed(f"sink {s.kind}"):
                        self.log(f"  sink {s.kind} error: {type(e).__name__}: {e}")
        if batch:  # the whole tick's cost (step and sinks), for admission control
            self.meter.add(time.perf_counter() - t_tick, sum(len(fr) for _, fr in batch))

    def _step(self, pairs):
        return self.stylizer.step_many(pairs)

    def _step_safe(self, pairs, batch):
        """One batched call. A stream whose slot holds an error (step_many's per-stream
        rejection, or a dead worker's), or every stream when the batched call itself raises
        (retried one by one), loses only its own frames (counted), never the server or the others."""
        try:
            results, first = self._step(pairs), None
        except Exception as e:
            results, first = [None] * len(pairs), e
        out = []
        for (fr, st), (a, _), r in zip(pairs, batch, results):
            if r is None:  # the batched call raised: this stream alone
                try:
                    r = self.stylizer.step(fr, st)
                except Exception as e:
                    r = e
            if isinstance(r, Exception):
                a.stats.dropped += len(fr)
                err = f"{type(r).__name__}: {r}"
                if err != a.last_error:  # say it once, not 60 times a second
                    self.log(f"  [{a.name}] stylizer rejected {len(fr)} frame(s): {err}"
                             + (f" (batch: {first})" if first is not None else ""))
                a.last_error = err
                r = (fr.slice(0, 0), st)
            out.append(r)
        return out

    # -- reporting ------------------------------------------------------------------------------
    def hello(self) -> dict:
        return {"version": 1, "stylizer": self.stylizer.name,
                "styles": [x for x in self.stylizer.styles if not x.startswith(CLIP_PREFIX)],
                "avatars": self.avatar_list(),
                "outputs": [s.describe() for s in self.sinks if s.kind != "null"],
                "recording": self.recorder.name}

    def avatar_list(self) -> list[dict]:
        return [{"avatar": a.name, "source": a.source.describe(), "test_signal": a.source.test_signal,
                 "style": a.style, "strength": a.strength} for a in self.avatars.values()]

    def _announce(self) -> None:
        if self.ws is not None:
            self.ws.broadcast("avatars", {"type": "avatars", "avatars": self.avatar_list()})

    def _print_stats(self, period: float) -> None:
        for a in self.avatars.values():
            self.log(a.stats_line(period))
        drops = {s.kind: s.counters.dropped for s in self.all_sinks if s.counters.dropped}
        if drops:
            self.log("  sink drops: " + ", ".join(f"{k} {v}" for k, v in drops.items()))
        if self.ws is not None:
            self.ws.broadcast("stats", {"type": "stats", "streams": [a.stats_dict() for a in self.avatars.values()],
                                        "viewers": self.ws.client_stats()})

    def _counter_sets(self) -> list[tuple[str, object]]:
        sets = [(f"[{a.name}] input", a.source.counters) for a in self.avatars.values()]
        sets += [(f"[{a.name}] stream", self._drops(a.name)) for a in self.avatars.values()]
        if self.osc_control is not None:
            sets.append(("OSC control", self.osc_control.counters))
        if self.ws is not None:
            sets.append(("WebSocket control", self.ws.control))
        return sets  # the sinks' drops are on the stats line ("sink drops")

    def _report_drops(self, period: float) -> None:
        """One line per counter set whose drops grew since the last report (never per message)."""
        live = set()
        for name, c in self._counter_sets():
            live.add(name)
            seen = self._drops_seen.get(name, {})
            new = {k: v - seen.get(k, 0) for k, v in c.reasons.items() if v > seen.get(k, 0)}
            self._drops_seen[name] = dict(c.reasons)
            if new:
                why = ", ".join(f"{k} {v}" for k, v in sorted(new.items(), key=lambda kv: -kv[1])[:6])
                self.log(f"  {name}: dropped {sum(new.values())} in the last {period:.1f} s ({why})")
        for name in set(self._drops_seen) - live:
            del self._drops_seen[name]

    def stats(self) -> dict:
        busy, served, span = self.meter.measure()
        return {"avatars": {n: {**a.stats_dict(), "stream_drops": dict(self._drops(n).reasons)}
                            for n, a in self.avatars.items()},
                "load": {"busy": round(busy, 4), "frames_per_s": round(served, 2), "window_s": round(span, 2),
                         "budget": self.cfg.max_load},
                "style_clips": {"cached": len(self.clips), "loads": self.clips.loads,
                                "evictions": self.clips.evictions},
                "sinks": {s.kind: s.counters.as_dict() for s in self.all_sinks},
                "control": None if self.ws is None else self.ws.control.as_dict(),
                "osc_control": None if self.osc_control is None else self.osc_control.counters.as_dict(),
                "resets": dict(self.resets), "ticks": self.ticks}


def _apply(fn, state, *args):
    """Stylizer setters return the new state (explicit-state style); tolerate in-place ones."""
    new = fn(state, *args)
    return state if new is None else new


def _label(style: str) -> str:
    if style.startswith(CLIP_PREFIX):  # a style clip's cache key: clip:<real path>@<mtime>:<size>
        style = style[len(CLIP_PREFIX):].rsplit("@", 1)[0]
    base = os.path.basename(style)
    return re.sub(r"\.bvh$", "", base, flags=re.I) if style.lower().endswith(".bvh") else style
