"""The streaming stylizer: live canonical pose frames in, restyled frames out.

    frames (any rate) -> GridResampler -> FeatureEncoder -> normalise -> WindowEngine
      (hop + lookahead windows, recurrent forward-SSM state per sampling step, K-step DDIM)
    -> decode -> per-joint style offsets -> OffsetUpsampler -> frames at the input's timestamps

Decisions:
- Root trajectory and heading pass through from the input (a live avatar must stay where
  the performer is; integrating the model's root velocities would drift). The model supplies
  the heading-free body pose (Hips tilt and every joint) and the Hips height.
- Style strength scales the per-joint offset `styled * input^-1` along its geodesic
  (slerp from identity): 0 returns the input exactly, 1 the model output, >1 exaggerates.
- Style changes crossfade in x0 space (see engine.py); a blend of two styles is two slots
  with fixed weights.
- All per-stream data lives in `StreamState`; a `Stylizer` holds only the model and
  settings, so one Stylizer serves any number of avatars (`step_many` batches them).
"""
from __future__ import annotations

import contextlib
import gc
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from umsd_live.model.motion import ground as gnd
from umsd_live.model.motion.condition import condition
from umsd_live.model.motion.features import D_STYLE, encode, style_positions
from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion import quat_np as qn
from umsd_live.model.motion.skeleton import NUM_JOINTS
from umsd_live.model.net.attention import StyleCache
from umsd_live.model.net.checkpoint import default_checkpoint_path, load_checkpoint_obj, student_config_of
from umsd_live.model.net.denoiser import UMSDNet

from umsd_live.model.motion.resample import MODEL_FPS

from .engine import EngineState, WindowEngine, default_timesteps
from .stream_io import (EncoderState, GridResampler, OffsetUpsampler, ResampleState, UpsampleState,
                        encode_frames, styled_offsets)

MAX_STRENGTH = 3.0
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


class StreamInputError(ValueError):
    """Bad frames for one stream; the message names the stream and what was wrong."""


def _raise_or_return(result):
    """A step_many slot -> its (frames, state), or raise the slot's error."""
    if isinstance(result, Exception):
        raise result
    return result


def student_checkpoint_path() -> Path:
    """The distilled streaming student, committed beside the default checkpoint."""
    env = os.environ.get("UMSD_STUDENT")
    return Path(env) if env else default_checkpoint_path().with_name("student.pt")


def default_stream_checkpoint() -> Path:
    """The student when there is one (a checkout may lack it), else the default checkpoint."""
    p = student_checkpoint_path()
    return p if p.is_file() else default_checkpoint_path()


@dataclass
class StreamSettings:
    hop: int = 1  # model frames per window (30 fps)
    # look-ahead model frames (0 = fully causal). Causal by default: one frame of lookahead
    # delays every frame's style by 33.3 ms (the model's 30 fps) and bought no quality. Measured
    # on the committed student against the offline teacher (umsd eval-stream, K = 2, hop 1):
    # on 256 pairs lookahead 0 is within every band (FMD -4.3 %, CRA +8.2, SRA -2.0) where
    # lookahead 1 is not (CRA +17.2); on the 64 pairs both are (docs/eval/README.md)
    lookahead: int = 0
    steps: int = 2  # K sampling steps
    # release input frames between grid points with the latest style offset instead of
    # waiting for the next styled grid frame: at 60 fps input that saves 16.7 ms of latency
    # and the offset (a slowly varying quantity) lags by at most one grid step (hop 1 only)
    hold: bool = True
    fast: bool = True  # FastDenoiser (tested twin of UMSDNet.step_window)
    # compile the warm-up's window shapes with inductor (C++ wrapper) instead of tracing them:
    # 22-42 % less per output frame at one stream (umsd bench's traced twin), for 15-30 s of
    # compilation per shape at start-up (seconds once inductor's on-disk cache holds them).
    # Off here (tests and library users build many Stylizers); the live server and the
    # benchmark turn it on (--no-compile turns it off).
    compile: bool = False
    # causal low-pass on the style offsets: `smooth_stages` one-pole stages in cascade, each with
    # time constant smooth_s (0 = off). The few-step student's windows are denoised from
    # independent noise, so its raw output carries frame-to-frame jitter (measured: 3.5x the
    # input's jerk at hop 1) and steps at window seams. Filtering the *offsets* lags only the
    # style, never the performer's own motion, which passes through the offset untouched: pose
    # latency is unchanged. Two stages of 0.05 s against the single 0.1 s stage used before, at
    # the 30 fps grid: less delay at low frequencies (70 against 84 ms), more of the style's
    # own 1-3 Hz motion kept (gain 0.73 against 0.63 at 2 Hz), the same at 5 Hz (0.32) and
    # less of the jitter near 15 Hz (0.10 against 0.17). 0.055 s since the stage-6 student
    # (docs/eval/paired_student.md): its jerk ratio on the evaluation's pairs was 1.211 at
    # 0.05, over the grounding issue's 1.2, and 1.178 at 0.055, for 80 ms of style delay at low
    # frequencies instead of 70 (gain 0.69 at 2 Hz, 0.28 at 5 Hz, 0.09 at 15 Hz).
    smooth_s: float = 0.055
    smooth_stages: int = 2
    crossfade_s: float = 0.5
    # grounding after the model (model/motion/ground.py): the performer's foot plants locked,
    # legs by two-bone IK, toes above the floor, body limits when strength > 1. On by default;
    # per stream it can be turned off (Stylizer.set_ground)
    ground: gnd.GroundSettings = field(default_factory=gnd.GroundSettings)
    # the model sees each joint inside the data's range (model/motion/condition.py); the style
    # offset it makes is applied to the performer's own joint. Off: the model sees the input as is
    condition: bool = True

    @staticmethod
    def from_dict(d: dict) -> "StreamSettings":
        """`dataclasses.asdict`'s inverse (the process pool sends settings as a dict)."""
        d = dict(d)
        if isinstance(d.get("ground"), dict):
            d["ground"] = gnd.GroundSettings(**d["ground"])
        return StreamSettings(**d)

    def __post_init__(self) -> None:
        # here, not in Stylizer: the CLIs and the pool's workers build settings too
        if not (isinstance(self.smooth_stages, int) and 1 <= self.smooth_stages <= 4):
            raise ValueError(f"smooth_stages must be an integer in [1, 4], got {self.smooth_stages!r}")
        if not (isinstance(self.smooth_s, (int, float)) and np.isfinite(self.smooth_s) and 0.0 <= self.smooth_s <= 5.0):
            raise ValueError(f"smooth_s must be a number of seconds in [0, 5], got {self.smooth_s!r}")


@dataclass(frozen=True)
class StreamState:
    """Everything one avatar's stream carries from call to call. Frozen, as are its parts
    (EngineState, ResampleState, EncoderState, UpsampleState, GroundState): every stage takes a
    state and returns a new one (dataclasses.replace); nothing changes a state it was given."""

    engine: EngineState
    resample: ResampleState = field(default_factory=ResampleState)
    encoder: EncoderState = field(default_factory=EncoderState)
    upsample: UpsampleState = field(default_factory=UpsampleState)
    grid_in: tuple = ()  # grid frames awaiting output: (t, rot (J,4), root (3,), yaw)
    strength: float = 1.0
    smooth_off: np.ndarray | None = None  # (stages, J, 4) low-pass stages of the style offset (unnormalised)
    smooth_dh: np.ndarray | None = None  # (stages,) low-pass stages of the Hips height offset
    last_t: float | None = None  # last accepted input timestamp
    ground: gnd.GroundState = field(default_factory=gnd.GroundState)
    ground_on: bool = True
    contacts: np.ndarray | None = None  # (N, 4) the last call's input contacts (Foot_L, Toes_L, Foot_R, Toes_R)
    frames_in: int = 0
    frames_out: int = 0
    rejected: int = 0
    conditioned: int = 0  # joint rotations the model saw moved into the data's range (condition.py)

    @property
    def frames_done(self) -> int:
        """Model frames denoised so far (the window engine's count)."""
        return self.engine.frames_done


class Stylizer:
    """The UMSD streaming model; implements StylizerProtocol (runtime/stylizer.py)."""

    name = "umsd-streaming"
    runs_inline = False  # a window costs milliseconds: the server steps it on a worker thread
    loads_clips = True  # add_style: StyleClips registers example clips
    checkpoint_path: str | None = None  # set by from_checkpoint
    distilled = False  # set by from_checkpoint: the checkpoint carries this K's student timesteps

    def __init__(self, model: UMSDNet, stats, style_bank: dict[str, torch.Tensor] | None = None,
                 timesteps: list[int] | None = None, settings: StreamSettings | None = None):
        self.model = model.eval()
        self.stats = stats
        # the motion stats as float64 NumPy for the per-frame path (normalise in, de-normalise out)
        self._mean = np.asarray(stats.motion_mean, np.float64).reshape(-1)
        self._std = np.asarray(stats.motion_std, np.float64).reshape(-1)
        self.settings = settings or StreamSettings()
        self.timesteps = timesteps or default_timesteps(self.settings.steps, model.config.diffusion_steps)
        self.engine = WindowEngine(model, self.timesteps, self.settings.hop, self.settings.lookahead,
                                   fast=self.settings.fast, compile=self.settings.compile)
        self.resampler = GridResampler(MODEL_FPS)
        # hold only at hop 1: with longer hops the held offset would stay put for a whole hop and
        # then jump to the next window's (a staircase; measured: output jerk 11-16x the input's at
        # hop 2-8 with hold, 1.0-1.2x without), so those frames wait for their window instead
        self.upsampler = OffsetUpsampler(hold=self.settings.hold and self.settings.hop == 1)
        self.style_bank = dict(style_bank or {})
        self._caches: dict[str, StyleCache] = {}
        self.default_style = next(iter(self.style_bank), None)
        self.limits = gnd.load_limits()  # None without model/checkpoints/limits.json: no body limits

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_checkpoint(cls, path: str | Path | None = None, style: str | None = None,
                        settings: StreamSettings | None = None) -> "Stylizer":
        """The distilled student when it exists (student.pt), else the default checkpoint."""
        settings = settings or StreamSettings()
        if path is None:
            path = default_stream_checkpoint()
        model, cfg, stats, obj = load_checkpoint_obj(path)
        bank = {k: v.float() for k, v in (obj.get("style_bank") or {}).items()}
        plan = student_config_of(obj, path)  # None for a teacher; an older student's extras converted
        ts = plan.timesteps_for(settings.steps) if plan is not None else None
        st = cls(model, stats, bank, ts, settings)
        st.checkpoint_path = str(path)
        st.distilled = bool(ts)
        if style is not None:
            st.default_style = style
            st.style_cache(style)  # fail early on a bad style
        return st

    def warmup(self, n_streams: int = 1, fps: float = 60.0) -> float:
        """Run throw-away streams of a standing pose through every steady-state window shape, so
        the first real frames do not pay tracing and TorchScript's re-optimisation. Returns the
        seconds it took."""
        import time

        t0 = time.perf_counter()
        # 80 windows: measured, one call about 65 windows after a graph is traced takes 55-65 ms
        # (the same window in every run; most likely TorchScript re-optimising the graph), so
        # the warm-up runs past that point
        n = int(fps * (80 * self.settings.hop + self.settings.lookahead) / MODEL_FPS) + 2
        rot = np.zeros((n, NUM_JOINTS, 4), np.float32)
        rot[..., 0] = 1.0
        root = np.tile(np.array([0.0, 90.0, 0.0], np.float32), (n, 1))
        frames = PoseFrames(np.arange(n) / fps, rot, root)
        states = [self.init_state(seed=i) for i in range(n_streams)]
        fast = self.engine.fast
        with fast.compiling() if fast is not None else contextlib.nullcontext():
            for i in range(n):
                states = [r[1] for r in self.step_many([(frames.slice(i, i + 1), st) for st in states])]
        settle_heap()
        return time.perf_counter() - t0

    def graphs(self) -> dict:
        """How the windows run: compile on/off, the window graphs so far by kind (FastDenoiser
        compiles warm-up batches of up to COMPILE_MAX_ROWS rows, traces the rest) and why
        compilation was given up, if it was."""
        fast = self.engine.fast
        if fast is None:
            return {"compile": False, "compiled": 0, "traced": 0, "compiled_with": None, "aot_error": None,
                    "compile_error": None}
        n = len(fast.compiled_keys)
        return {"compile": bool(self.settings.compile), "compiled": n, "traced": len(fast._traced) - n,
                "compiled_with": fast.compiled_with, "aot_error": fast.aot_error, "compile_error": fast.compile_error}

    @property
    def styles(self) -> list[str]:
        return sorted(self.style_bank)

    @property
    def style_length(self) -> int | None:
        """Frames of the style bank's examples (StyleClips crops clips to it: the compiled graphs' shape)."""
        return min((int(v.shape[0]) for v in self.style_bank.values()), default=None)

    # ------------------------------------------------------------------ styles
    def style_cache(self, style: str) -> StyleCache:
        """A style name from the bank, or a BVH path of an example clip -> cached style tokens."""
        if style in self._caches:
            return self._caches[style]
        if style in self.style_bank:
            pos = self.style_bank[style]  # (S, 63) raw root-relative positions
        elif style.lower().endswith(".bvh") or os.path.sep in style:
            pos = torch.from_numpy(style_clip_positions(style))
        else:
            raise ValueError(f"unknown style {style!r}: not in the style bank ({', '.join(self.styles) or 'empty'}) "
                             f"and not a .bvh path")
        if pos.dim() != 2 or pos.shape[1] != D_STYLE or pos.shape[0] < 1:
            raise ValueError(f"style {style!r}: expected (S, {D_STYLE}) positions, got {tuple(pos.shape)}")
        with torch.no_grad():
            cache = self.model.encode_style(self.stats.normalize_style(pos.float())[None])
        self._caches[style] = cache
        return cache

    def add_style(self, name: str, positions: torch.Tensor) -> None:
        """Register an example clip's raw root-relative positions (S, 63) under `name`."""
        self.style_bank[name] = positions.float()
        self._caches.pop(name, None)

    def remove_style(self, name: str) -> None:
        self.style_bank.pop(name, None)
        self._caches.pop(name, None)

    def init_state(self, style: str | None = None, seed: int = 0, strength: float = 1.0) -> StreamState:
        name = style or self.default_style
        if name is None:
            raise ValueError("no style given and the checkpoint carries no style bank")
        slot = self.engine.new_slot(name, self.style_cache(name))
        return StreamState(EngineState(seed, (slot,)), strength=self._check_strength(strength),
                           ground=gnd.init_state(self.settings.ground), ground_on=self.settings.ground.enabled)

    def close_state(self, st: StreamState) -> None:
        """Nothing held per stream: the caller holds the whole state."""

    def close(self) -> None:
        """Nothing runs beside the caller."""

    def set_ground(self, st: StreamState, on: bool) -> StreamState:
        """Grounding on or off for this stream (turned on again, it starts afresh)."""
        if not isinstance(on, bool):
            raise ValueError(f"ground must be true or false, got {on!r}")
        return replace(st, ground_on=on, ground=gnd.init_state(self.settings.ground))

    def set_style(self, st: StreamState, style: str, crossfade_s: float | None = None) -> StreamState:
        """Crossfade to `style` over crossfade_s seconds (0 = switch at the next window)."""
        cache = self.style_cache(style)
        cf = self.settings.crossfade_s if crossfade_s is None else float(crossfade_s)
        if not np.isfinite(cf) or cf < 0 or cf > 30:
            raise ValueError(f"crossfade_s must be in [0, 30], got {crossfade_s}")
        rate = 1.0 / max(cf * MODEL_FPS, 1.0)
        base = max(st.engine.slots, key=lambda s: s.weight)
        # warm start from the current state (the per-step states are shared, never changed in place)
        new = replace(base, name=style, cache=cache, weight=0.0, target=1.0, rate=rate)
        fading = tuple(replace(s, target=0.0, rate=rate) for s in st.engine.slots if s.weight > 0)
        return replace(st, engine=replace(st.engine, slots=fading + (new,)))

    def blend(self, st: StreamState, a: str, b: str, w: float) -> StreamState:
        """A fixed blend (1 - w) * a + w * b of two styles."""
        if not (isinstance(w, (int, float)) and 0.0 <= w <= 1.0):
            raise ValueError(f"blend weight must be in [0, 1], got {w!r}")
        base = max(st.engine.slots, key=lambda s: s.weight)
        slots = tuple(replace(base, name=name, cache=self.style_cache(name), weight=float(wt), target=float(wt),
                              rate=0.0) for name, wt in ((a, 1.0 - w), (b, w)))
        return replace(st, engine=replace(st.engine, slots=slots))

    def set_strength(self, st: StreamState, x: float) -> StreamState:
        return replace(st, strength=self._check_strength(x))

    @staticmethod
    def _check_strength(x) -> float:
        if not isinstance(x, (int, float)) or not np.isfinite(x) or not 0.0 <= x <= MAX_STRENGTH:
            raise ValueError(f"strength must be a number in [0, {MAX_STRENGTH}], got {x!r}")
        return float(x)

    # ------------------------------------------------------------------ streaming
    def step(self, frames: PoseFrames, st: StreamState) -> tuple[PoseFrames, StreamState]:
        """One stream; bad input raises its StreamInputError (step_many returns it in the slot)."""
        return _raise_or_return(self.step_many([(frames, st)])[0])

    def flush(self, st: StreamState) -> tuple[PoseFrames, StreamState]:
        """End of stream: denoise the remaining frames with whatever lookahead exists."""
        x0s, engs = self.engine.run([st.engine], final=True)
        return self._finish([st], x0s, engines=engs, final=True)[0]

    def step_many(self, items: list[tuple[PoseFrames, StreamState]]) -> list:
        """Several streams in one batched pass. A stream with bad input gets a StreamInputError
        in its slot of the result, carrying its state with `rejected` counted as `.state` (the
        stream's frames untouched); the others are processed normally. No given state is changed."""
        results: list = [None] * len(items)
        live: list[tuple[int, PoseFrames, StreamState]] = []
        for i, (frames, st) in enumerate(items):
            try:
                frames = self._validate(frames, st, i)
            except StreamInputError as e:
                e.state = replace(st, rejected=st.rejected + 1)
                results[i] = e
                continue
            live.append((i, frames, self._ingest(frames, st)))
        x0s, engs = self.engine.run([st.engine for _, _, st in live])
        done = self._finish([st for _, _, st in live], x0s, [f for _, f, _ in live], engs)
        for (i, _, _), out in zip(live, done):
            results[i] = out
        return results

    def _validate(self, frames: PoseFrames, st: StreamState, i: int) -> PoseFrames:
        if not isinstance(frames, PoseFrames):
            raise StreamInputError(f"stream {i}: expected PoseFrames, got {type(frames).__name__}")
        n = len(frames)
        if frames.rot.shape != (n, NUM_JOINTS, 4) or frames.root_pos.shape != (n, 3):
            raise StreamInputError(f"stream {i}: bad shapes rot {frames.rot.shape}, root_pos {frames.root_pos.shape}")
        if not n:
            return frames
        for name, a in (("t", frames.t), ("rot", frames.rot), ("root_pos", frames.root_pos)):
            if not np.isfinite(a).all():
                bad = int(np.argwhere(~np.isfinite(a.reshape(n, -1)))[0][0])
                raise StreamInputError(f"stream {i}: frame {bad} has NaN/inf in {name}")
        n2 = (frames.rot * frames.rot).sum(-1)  # (N, J) |q|^2
        short = n2 < 0.25  # |q| < 0.5
        if short.any():
            bad = int(np.argwhere(short)[0][0])
            raise StreamInputError(f"stream {i}: frame {bad} has a zero-length rotation quaternion")
        if np.abs(n2 - 1.0).max() > 1e-4:
            # a sender's scaled or rounded quaternions: the network reads the four numbers and the
            # output is offset * input, so both want unit ones (float32 rounding is 1e-7)
            frames = replace(frames, rot=(frames.rot / np.sqrt(n2)[..., None]).astype(frames.rot.dtype))
        t = frames.t
        if (st.last_t is None or t[0] > st.last_t) and (n == 1 or (t[1:] > t[:-1]).all()):
            return frames  # the common case: time moves forward
        # drop frames that do not move time forward (late or duplicated packets)
        prior = np.maximum.accumulate(np.concatenate(([-np.inf if st.last_t is None else st.last_t], frames.t)))
        keep = frames.t > prior[:-1]
        if not keep.all():
            frames = PoseFrames(frames.t[keep], frames.rot[keep], frames.root_pos[keep])
        return frames

    def _ingest(self, frames: PoseFrames, st: StreamState) -> StreamState:
        """Accepted frames -> grid frames -> features into the engine's buffer: the new state."""
        new = {"last_t": float(frames.t[-1]), "frames_in": st.frames_in + len(frames)} if len(frames) else {}
        grid, new["resample"] = self.resampler.step(frames, st.resample)
        if len(grid):
            if self.settings.condition and self.limits is not None:
                # the offsets are taken against this pose and applied to the input frames
                rot_c, k = condition(grid.rot, self.limits)
                if k:
                    new["conditioned"] = st.conditioned + k
                    grid = PoseFrames(grid.t, rot_c.astype(grid.rot.dtype, copy=False), grid.root_pos)
            feats, yaws, new["encoder"] = encode_frames(grid, st.encoder)
            new["grid_in"] = st.grid_in + tuple((float(grid.t[k]), grid.rot[k], grid.root_pos[k], float(yaws[k]))
                                                for k in range(len(grid)))
            new["engine"] = self.engine.push(st.engine, torch.from_numpy(
                ((feats - self._mean) / self._std).astype(np.float32)))
        return replace(st, **new)  # one new state per call (replace runs __init__ over every field)

    def _finish(self, sts: list[StreamState], x0s: list[torch.Tensor], inputs: list[PoseFrames] | None = None,
                engines: list | None = None, final: bool = False) -> list:
        """Styled grid frames -> output at the input timestamps (inputs: this call's accepted frames;
        engines: the streams' engine states after the run). NumPy float64 throughout
        (model/motion/quat_np.py: per-frame torch ops cost more in dispatch than in arithmetic
        here). -> per stream (frames, new state)."""
        out = []
        for k, (st, x0) in enumerate(zip(sts, x0s)):
            n = x0.shape[0]
            g_t = np.zeros(n)
            g_off = np.zeros((n, NUM_JOINTS, 4))
            g_dh = np.zeros(n)
            new = {} if engines is None else {"engine": engines[k]}
            if n:
                done = st.grid_in[:n]
                new["grid_in"] = st.grid_in[n:]
                feat = x0.numpy() * self._std + self._mean  # (n, 88) de-normalised, float64
                rot = qn.normalize(feat[:, : 4 * NUM_JOINTS].reshape(n, NUM_JOINTS, 4))
                rot[:, 0] = qn.mul(qn.yaw_quat(np.array([d[3] for d in done])), rot[:, 0])
                off = styled_offsets(np.stack([d[1] for d in done]), rot)  # (n, J, 4)
                s = st.strength
                if s != 1.0:  # geodesic scaling of the offset: slerp from identity by s
                    off = qn.slerp(np.broadcast_to(IDENTITY, off.shape), off, s)
                g_t = np.array([d[0] for d in done])
                g_off = off
                g_dh = s * (feat[:, -1] - np.array([d[2][1] for d in done]))
                g_off, g_dh, new["smooth_off"], new["smooth_dh"] = self._smooth_stages(st, g_off, g_dh)
            new_in = inputs[k] if inputs is not None else PoseFrames.empty()
            queued = st.upsample.pending  # the input frames the upsampler releases, in order
            frames, new["upsample"] = self.upsampler.step(new_in, g_t, g_off, g_dh, st.upsample, final)
            frames, new["contacts"], new["ground"] = self._ground(st, frames, queued, new_in)
            new["frames_out"] = st.frames_out + len(frames)
            out.append((frames, replace(st, **new)))  # one new state per stream and call
        return out

    def _ground(self, st: StreamState, frames: PoseFrames, queued, new_in: PoseFrames) -> tuple:
        """The grounding stage on this call's released frames, against the input frames they were
        made from (the upsampler releases its queue, then this call's input, in order).
        -> the grounded frames, their contacts and the new GroundState."""
        n = len(frames)
        if not n or not st.ground_on or not self.settings.ground.enabled:
            return frames, None, st.ground
        m = min(n, len(queued))
        in_rot = np.concatenate([np.stack([q[1] for q in queued[:m]]).reshape(m, NUM_JOINTS, 4),
                                 new_in.rot[: n - m]]) if m else new_in.rot[:n]
        in_root = np.concatenate([np.stack([q[2] for q in queued[:m]]).reshape(m, 3),
                                  new_in.root_pos[: n - m]]) if m else new_in.root_pos[:n]
        lim = self.limits if st.strength > 1.0 else None
        rot, root, contacts, ground = gnd.ground_frames(frames.t, in_rot, in_root, frames.rot, frames.root_pos,
                                                        st.ground, self.settings.ground, lim)
        if st.strength < 1.0:
            # below full style the legs' correction scales with it: the input is grounded already
            # (real motion), so at strength 0 the input comes back exactly, as without grounding
            s = st.strength
            legs = slice(gnd.LEGS[0][0], NUM_JOINTS)
            rot[:, legs] = qn.slerp(in_rot[:, legs].astype(np.float64), rot[:, legs], s)
            root[:, 1] = frames.root_pos[:, 1] + s * (root[:, 1] - frames.root_pos[:, 1])
        return PoseFrames(frames.t, rot.astype(np.float32), root.astype(np.float32), contacts), contacts, ground

    def _smooth_alpha(self) -> float:
        tau = self.settings.smooth_s
        return 1.0 if tau <= 0 else float(1.0 - np.exp(-1.0 / (MODEL_FPS * tau)))

    def _smooth(self, st: StreamState, off: np.ndarray, dh: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, StreamState]:
        """`_smooth_stages` with its stages put into a new state: -> (off, dh, new state)."""
        off, dh, z, zh = self._smooth_stages(st, off, dh)
        return off, dh, (st if z is st.smooth_off else replace(st, smooth_off=z, smooth_dh=zh))

    def _smooth_stages(self, st: StreamState, off: np.ndarray, dh: np.ndarray) -> tuple:
        """Causal filters over grid frames, on the offsets' quaternion components (each input
        turned to the hemisphere of what it is combined with), normalised at the end: one-pole
        stages, z_s <- z_s + alpha (x_s - z_s) with x_s the previous stage's output. Linear
        filters on the components are what the frequency
        figures in StreamSettings describe: at 30 fps the offsets move by a few degrees per frame,
        where they and slerp filters agree. -> filtered (off, dh) and the new filter stages
        (smooth_off (stages, J, 4), smooth_dh (stages,)); st's own arrays are not written: the
        stages are copied first."""
        a = self._smooth_alpha()
        if a >= 1.0:
            return off, dh, st.smooth_off, st.smooth_dh
        out_o, out_h = np.empty_like(off), np.empty_like(dh)
        # this call's own copies (stages x J x 4: a few hundred floats), updated in place below
        z = None if st.smooth_off is None else st.smooth_off.copy()
        zh = None if st.smooth_dh is None else st.smooth_dh.copy()
        for k in range(off.shape[0]):
            x, xh = off[k], float(dh[k])
            if z is None:  # the first frame: every stage starts settled on it
                z = np.repeat(x[None], self.settings.smooth_stages, 0)
                zh = np.full(self.settings.smooth_stages, xh)
            else:
                for i in range(z.shape[0]):
                    x = qn.toward(x, z[i])  # q and -q: one rotation
                    z[i] += a * (x - z[i])
                    zh[i] += a * (xh - zh[i])
                    x, xh = z[i], zh[i]
            x, xh = z[-1], zh[-1]
            out_o[k], out_h[k] = qn.normalize(x), xh
        return out_o, out_h, z, zh


def settle_heap() -> None:
    """Take every object alive now (torch, the model, the traced graphs: about 10^5 to 10^6 of
    them) out of the cyclic garbage collector's full passes (gc.freeze): measured on an
    8-stream loop, one full collection over them stalled a tick for 61-91 ms, about every
    18 s, a latency spike of our own on top of the VM's. Objects made later are collected as
    before. Called at the end of `Stylizer.warmup`, i.e. once a process is set up to serve."""
    gc.collect()
    gc.freeze()


def style_clip_positions(path: str) -> np.ndarray:
    """An example clip (any rig the project reads) -> (S, 63) float32 root-relative positions."""
    from umsd_live.model.motion.reader import read_canonical, to_model_rate

    pos = style_positions(encode(to_model_rate(read_canonical(path))))  # (S, J, 3)
    return pos.reshape(pos.shape[0], -1)
