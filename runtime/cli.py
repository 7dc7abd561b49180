"""`umsd` console script: one subcommand per module, imported lazily so `umsd data` does
not pay for importing the server stack.

Each command module defines `SETTINGS` (its settings dataclass, whose fields generate its flags:
model/settings.py), `add_arguments(parser)` and `run(args) -> int`.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

# Before torch is imported by any command: OpenMP's default busy-waiting makes small torch ops
# several times slower whenever another thread or process holds a core (measured in training
# and in the live server); passive waiting costs nothing measurable here.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# name -> (module, one-line help); modules are added by the issues that build them
COMMANDS: dict[str, tuple[str, str]] = {
    "data": ("umsd_live.model.motion.datacheck", "load the dataset, print counts, hours and skipped files"),
    "retarget": ("umsd_live.model.retarget.cli", "retarget a BVH between humanoid rigs (canonical, cmu31, mt19, vrm)"),
    "live": ("umsd_live.runtime.live", "restyle live pose streams; publish to ZeroMQ, VMC/OSC and the browser viewer"),
    "train": ("umsd_live.model.net.train", "train the UMSD network (AdamW, checkpoints, --resume, curve PNG)"),
    "eval": ("umsd_live.model.eval.evaluate", "score a checkpoint on validation transfer pairs (FMD, KMD, Diversity, CRA, SRA, skate, jerk)"),
    "distill": ("umsd_live.model.net.distill", "distil the few-step streaming student from the offline teacher"),
    "stream": ("umsd_live.runtime.stream_cli", "run a BVH through the streaming path (windows, recurrent state, K steps)"),
    "eval-stream": ("umsd_live.runtime.stream_eval", "umsd eval on the output of the real streaming path (student, windows)"),
    "bench": ("umsd_live.runtime.bench", "benchmark the streaming stylizer (per-window cost, latency, streams sustained)"),
    "transfer": ("umsd_live.runtime.transfer_cli", "restyle a whole BVH offline: --content C.bvh --style S.bvh --out O.bvh"),
}


# the training commands check their flags with ValueErrors (their tests expect them from run());
# at the command line those become one line naming what was wrong
ONE_LINE_ERRORS = ("train", "distill")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    top = argparse.ArgumentParser(prog="umsd", description="UMSD Live: real-time motion style transfer")
    sub = top.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, helptext) in COMMANDS.items():
        sub.add_parser(name, help=helptext, add_help=False)
    if not argv or argv[0] not in COMMANDS:
        top.parse_args(argv or ["--help"])
        return 2
    name = argv[0]
    mod = importlib.import_module(COMMANDS[name][0])
    p = argparse.ArgumentParser(prog=f"umsd {name}", description=COMMANDS[name][1])
    mod.add_arguments(p)
    args = p.parse_args(argv[1:])
    if name not in ONE_LINE_ERRORS or os.environ.get("UMSD_DEBUG"):
        return int(mod.run(args) or 0)
    try:
        return int(mod.run(args) or 0)
    except ValueError as e:  # a bad flag, data folder or checkpoint: its message, not a traceback
        print(f"umsd {name}: {e} (UMSD_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
