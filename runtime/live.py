"""`umsd live`: restyle live pose streams and publish them (ZeroMQ, VMC/OSC, WebSocket viewer).

    umsd live                                   # built-in demo walk (a test signal), viewer on :8765
    umsd live --input bvh:clip.bvh --input vmc:127.0.0.1:39541 --style old
    umsd live --config live.toml --duration 30

Inputs (one avatar each): `demo[:FPS]`, `bvh:PATH`, `vmc:HOST:PORT` (listen for a mocap app),
`zmq:ENDPOINT[#AVATAR]` (subscribe to pose.v1 frames). Everything binds 127.0.0.1 unless
--bind-all. Settings come from flags or a TOML file (flags win); see docs/LIVE.md.
"""
from __future__ import annotations

import argparse
import asyncio
import os
import signal
import sys
import tomllib

from umsd_live.adapters.base import NullSink, Source
from umsd_live.adapters.demo import DemoSource
from umsd_live.adapters.replay import BvhRecorderSink, BvhReplaySource, record_folder
from umsd_live.adapters.vmc_io import OscControlServer, VmcReceiverSource, VmcSenderSink
from umsd_live.adapters.ws_io import WebSocketServer
from umsd_live.adapters.zmq_io import ZmqPubSink, ZmqSubSource
from umsd_live.model.settings import add_flags, check_toml, given_flags

from .passthrough import PassThroughStylizer
from .server import LiveConfig, LiveServer
from .stylizer import StylizerProtocol


SETTINGS = LiveConfig


def add_arguments(p: argparse.ArgumentParser) -> None:
    """LiveConfig's fields, one flag each (model/settings.py), and --config."""
    add_flags(p, LiveConfig)
    p.add_argument("--config", metavar="FILE.toml", help="settings file: LiveConfig's field names as keys "
                                                          "(flags override it)")


class StartupError(RuntimeError):
    """A start-up problem reported as one line (exit code 2), never as a traceback."""


def parse_hostport(text: str, what: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{what} {text!r}: expected HOST:PORT")
    return host.strip("[]"), int(port)


def make_source(inp: dict, cfg: LiveConfig) -> Source:
    spec = str(inp["spec"])
    kind, _, rest = spec.partition(":")
    if kind == "demo":
        try:
            fps = float(rest) if rest else 60.0
        except ValueError:
            raise ValueError(f"input {spec[:80]!r}: expected demo[:FPS], FPS a number") from None
        return DemoSource(fps=fps)
    if kind == "bvh":
        if not rest:
            raise ValueError("bvh input needs a path: bvh:PATH")
        if not os.path.isfile(rest):
            raise FileNotFoundError(f"bvh input {rest}: no such file")
        return BvhReplaySource(rest, speed=float(inp.get("speed", cfg.replay_speed)),
                               loop=bool(inp.get("loop", cfg.loop_replay)), motion=inp.get("motion"))
    if kind == "vmc":
        host, port = parse_hostport(rest, "vmc input")
        if cfg.vmc_out:
            out_host, out_port = parse_hostport(cfg.vmc_out, "--vmc-out")
            if out_port == port and (out_host == host or {out_host, host} <= {"127.0.0.1", "localhost", "0.0.0.0"}):
                raise ValueError(f"vmc input {rest} listens where --vmc-out {cfg.vmc_out} sends: the output would "
                                 f"feed back into the input; give the mocap app another port (e.g. vmc:{host}:39541)")
        return VmcReceiverSource(host, port, bind_all=cfg.bind_all)
    if kind == "zmq":
        endpoint, _, avatar = rest.partition("#")
        if not endpoint.startswith(("tcp://", "ipc://", "inproc://")):
            raise ValueError(f"zmq input {rest!r}: expected zmq:tcp://HOST:PORT[#AVATAR]")
        return ZmqSubSource(endpoint, avatar or None)
    raise ValueError(f"input {spec!r}: expected demo, bvh:PATH, vmc:HOST:PORT or zmq:ENDPOINT")


def load_settings(args: argparse.Namespace) -> tuple[LiveConfig, dict]:
    """TOML file, then flags on top -> (LiveConfig, extra {checkpoint, passthrough})."""
    d: dict = {}
    if args.config:
        try:
            with open(args.config, "rb") as f:
                d = tomllib.load(f)
        except OSError as e:
            raise ValueError(f"--config {args.config}: {e.strerror}") from None
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"--config {args.config}: {e}") from None
        d = check_toml(LiveConfig, d, f"--config {args.config}")
    d.update(given_flags(LiveConfig, args))
    inputs = d.pop("inputs", None) or ["demo"]
    if not isinstance(inputs, list):
        raise ValueError(f"inputs must be a list of specs or {{spec, name?, speed?, loop?}} tables, got {inputs!r}")
    d["inputs"] = [x if isinstance(x, dict) else {"spec": str(x)} for x in inputs]
    for x in d["inputs"]:
        if "spec" not in x:
            raise ValueError(f"input {x}: needs a 'spec'")
    for key in ("zmq_pub", "vmc_out"):
        if str(d.get(key, "")).lower() in ("off", "none", ""):
            d[key] = None if key in d else LiveConfig.__dataclass_fields__[key].default
    for key in ("http_port", "osc_control_port"):
        if d.get(key) == 0:
            d[key] = None
    cfg = LiveConfig(**d)
    return cfg, {"checkpoint": cfg.checkpoint, "passthrough": cfg.passthrough}


def choose_stylizer(style: str | None, checkpoint: str | None, passthrough: bool, compile: bool = False,
                    ground: bool = True, sampling_steps: int = 2, hop: int = 1, lookahead: int = 0,
                    condition: bool = True):
    """The real streaming Stylizer when it is importable and a checkpoint exists, else the
    pass-through. -> (stylizer, one-line reason)."""
    if passthrough:
        return PassThroughStylizer(style=style), "pass-through (--passthrough): output = input"
    try:
        from umsd_live.runtime.stream import Stylizer  # issue 4
    except ImportError as e:
        return PassThroughStylizer(style=style), f"pass-through: the streaming model is not installed ({e})"
    try:
        from umsd_live.model.net.checkpoint import CheckpointError
    except ImportError:
        CheckpointError = FileNotFoundError
    try:
        from umsd_live.runtime.stream import StreamSettings

        from umsd_live.model.motion.ground import GroundSettings

        st = Stylizer.from_checkpoint(path=checkpoint, style=style,
                                      settings=StreamSettings(compile=compile, ground=GroundSettings(enabled=ground),
                                                              steps=sampling_steps, hop=hop, lookahead=lookahead,
                                                              condition=condition))
    except (FileNotFoundError, CheckpointError) as e:
        # only a missing *default* checkpoint falls back; a named or corrupt one is an error
        if checkpoint or "not found" not in str(e):
            raise
        return PassThroughStylizer(style=style), f"pass-through: no default checkpoint yet ({e})"
    except (KeyboardInterrupt, MemoryError):
        raise
    except Exception as e:  # torch.load on a file that is no checkpoint: IndexError, UnpicklingError, ...
        what = f"--checkpoint {checkpoint}" if checkpoint else "the default checkpoint"
        raise StartupError(f"{what}: not a readable UMSD checkpoint ({type(e).__name__}: {str(e)[:120]})") from None
    return st, f"UMSD streaming model ({checkpoint or 'default checkpoint'})"


def _graphs_note(stylizer: StylizerProtocol) -> str:
    """The warm-up line's tail: ', N window graph(s) compiled', or why they were traced instead
    ('' when compilation is off, or for a ProcessPool, whose shares compile for themselves)."""
    g = stylizer.graphs()
    if not g.get("compile"):
        return ""
    if g["compile_error"]:
        return f", window graphs traced (compilation failed: {g['compile_error']})"
    if g.get("compiled_with") == "aoti":
        how = "AOTInductor"
    elif g.get("aot_error"):
        how = f"torch.compile; AOTInductor failed: {g['aot_error']}"
    else:
        how = g.get("compiled_with") or "none yet"
    return f", {g['compiled']} window graph(s) compiled ({how})"


def build_server(cfg: LiveConfig, stylizer, log=print) -> LiveServer:
    """Server with the sinks the config asks for (VMC output is skipped with a warning when
    the VRM retargeting module is not there)."""
    from .server_stream import AvatarStream  # noqa: F401  (import errors surface here, not mid-run)

    sinks = []
    if cfg.zmq_pub:
        sinks.append(ZmqPubSink(cfg.zmq_pub, bind_all=cfg.bind_all))
    if cfg.vmc_out:
        host, port = parse_hostport(cfg.vmc_out, "--vmc-out")
        try:
            sinks.append(VmcSenderSink(host, port, avatar=cfg.vmc_avatar, bundle=not cfg.no_bundle))
        except RuntimeError as e:
            log(f"  output VMC off: {e}")
    if cfg.record_dir:
        sinks.append(BvhRecorderSink(cfg.record_dir, avatars=len(cfg.inputs)))
    if not sinks:
        sinks.append(NullSink())
    server = LiveServer(cfg, stylizer, make_source, sinks, log=log)
    if cfg.http_port is not None:
        server.ws = WebSocketServer(cfg.host, cfg.http_port, cfg.web_dir, server.control, server.hello,
                                    bind_all=cfg.bind_all, allowed_hosts=cfg.allowed_hosts)
    if cfg.osc_control_port is not None:
        server.osc_control = OscControlServer(cfg.host, cfg.osc_control_port, server.control, bind_all=cfg.bind_all)
    return server


async def _main(cfg: LiveConfig, extra: dict) -> int:
    # Start-up (model load, warm-up) is synchronous work inside this coroutine: asyncio.run's own
    # SIGINT handler would only cancel the task, and the loop's first wait_for could swallow that
    # cancel (the server then ran on, deaf to the Ctrl-C). Until the server's handler is installed
    # below, Ctrl-C raises KeyboardInterrupt at once; run() reports it in one line.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    if cfg.record_dir:  # an unwritable --record fails now, not after the warm-up or at exit
        record_folder(cfg.record_dir)
    stylizer, why = choose_stylizer(cfg.style, extra["checkpoint"], extra["passthrough"], cfg.compile, cfg.ground,
                                    cfg.sampling_steps, cfg.hop, cfg.lookahead, cfg.condition)
    if cfg.workers > 1 and stylizer.checkpoint_path is not None:  # the pass-through has nothing to share out
        from .procpool import ProcessPool

        # the checkpoint and style were just checked here in the parent (clear errors before any
        # process starts); the workers load exactly that file
        stylizer = ProcessPool(stylizer.checkpoint_path, settings=stylizer.settings, workers=cfg.workers,
                               style=cfg.style, local=stylizer)  # this one serves share 0
        why += f", {cfg.workers} shares of the avatars (this process and {cfg.workers - 1} worker processes)"
    print(f"umsd live: stylizer = {why}")
    print(f"  styles: {', '.join(stylizer.styles)}")
    if stylizer.settings is not None:
        s = stylizer.settings
        print(f"  K = {s.steps} sampling steps, hop {s.hop}, lookahead {s.lookahead} "
              "(--sampling-steps, --hop, --lookahead)")
    if not isinstance(stylizer, PassThroughStylizer):
        print("  grounding " + ("on: the performer's foot plants locked, leg IK, toes above the floor, body limits "
                                "(--no-ground turns it off)" if cfg.ground else "off (--no-ground)"))
    # trace / compile the window graphs now, not on the first live frames
    if stylizer.settings is not None and stylizer.settings.compile:
        print("  compiling the window graphs (--no-compile skips this)", flush=True)
    took = stylizer.warmup(len(cfg.inputs))  # None: nothing to warm up (the pass-through)
    if took is not None:
        print(f"  warmed up in {took:.1f} s{_graphs_note(stylizer)}", flush=True)
    server = build_server(cfg, stylizer)
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            loop.add_signal_handler(sig, server.request_stop)
        except (NotImplementedError, RuntimeError):
            pass
    try:
        await server.start()
    except Exception:
        await server.shutdown()
        raise
    rec = next((s for s in server.sinks if isinstance(s, BvhRecorderSink)), None)
    if rec is not None:  # name each avatar's file now, so the line below says where it will be
        for name in server.avatars:
            rec.paths(name)
    for s in server.sinks:
        if s.kind != "null":
            print(f"  output {s.describe()}")
    if server.ws is not None:
        host = "127.0.0.1" if cfg.host in ("0.0.0.0", "::") else cfg.host
        print(f"  viewer: open http://{host}:{server.ws.port}/  (WebSocket ws://{host}:{server.ws.port}/ws)")
    if server.osc_control is not None:
        print(f"  control {server.osc_control.describe()}")
    if any(a.source.test_signal for a in server.avatars.values()):
        print("  NOTE: the demo input is a procedural TEST SIGNAL, not captured motion")
    print(f"  running{f' for {cfg.duration:g} s' if cfg.duration else ''}; Ctrl-C to stop", flush=True)
    try:
        await server.serve()
    finally:
        await server.shutdown()
        stylizer.close()  # a ProcessPool: stop its workers
        if rec is not None:
            for path, n in rec.written:
                print(f"  recorded {path} ({n} frames)")
            if not rec.written:
                print("  recorded nothing: no frames were published")
    return 0


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except KeyboardInterrupt:  # Ctrl-C before the server's own handler is installed (model load, warm-up)
        print("umsd live: interrupted during start-up", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    import torch

    # the stylizer's ops are tiny (a few frames per call): one intra-op thread is the fastest,
    # and it leaves the other core to the sockets and other streams' work
    torch.set_num_threads(1)
    try:
        cfg, extra = load_settings(args)
    except (ValueError, TypeError) as e:
        print(f"umsd live: {e}", file=sys.stderr)
        return 2
    try:
        return asyncio.run(_main(cfg, extra))
    except (ValueError, FileNotFoundError, OSError, KeyError, RuntimeError) as e:
        print(f"umsd live: {_one_line(e)}", file=sys.stderr)
        return 2
    except Exception as e:  # e.g. a corrupt checkpoint, a ZeroMQ endpoint it refuses: say what, not a traceback
        if type(e).__name__ not in ("CheckpointError", "ZMQError"):
            raise
        print(f"umsd live: {_one_line(e)}", file=sys.stderr)
        return 2


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    return text if not isinstance(e, KeyError) else f"missing {text}"
