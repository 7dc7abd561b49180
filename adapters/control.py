"""Control messages (style, strength, blend, add/remove avatar): validation, no sockets.

The same commands arrive as JSON over the viewer's WebSocket and as OSC messages; both are
parsed here into one `ControlCommand` and checked for types, ranges and sizes before the
server sees them. What needs the server's knowledge (does the avatar or style exist?) is
checked by the server and reported back the same way (`ControlError`).

JSON (WebSocket text message, at most MAX_JSON_BYTES):
    {"op": "style", "avatar": "a0" | "*", "style": "old", "crossfade": 0.5}
    {"op": "strength", "avatar": "a0" | "*", "value": 0.8}
    {"op": "blend", "avatar": "a0" | "*", "a": "old", "b": "proud", "w": 0.3}
    {"op": "add_avatar", "spec": "demo" | "bvh:PATH" | "vmc:HOST:PORT" | "zmq:ENDPOINT", "name": "a2"}
    {"op": "remove_avatar", "avatar": "a2"}
    {"op": "ground", "avatar": "a0" | "*", "on": false}   (grounding: foot plants, leg IK, floor)
    {"op": "record", "avatar": "a0", "on": true}          (viewer recording to BVH: runtime/recorder.py)
OSC (address, then args; numbers may be int or float):
    /umsd/style s avatar, s style[, f crossfade]     /umsd/strength s avatar, f value
    /umsd/blend s avatar, s a, s b, f w               /umsd/avatar/add s spec[, s name]
    /umsd/avatar/remove s avatar                     /umsd/ground s avatar, i on (0 or 1; T/F too)
    /umsd/record s avatar, i on
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

from .pose_schema import AVATAR_RE

MAX_JSON_BYTES = 4096
MAX_STR = 256
MAX_SPEC = 512
STRENGTH_RANGE = (0.0, 2.0)  # 0 = input, 1 = full style, above 1 exaggerates
CROSSFADE_RANGE = (0.0, 10.0)  # seconds
OPS = ("style", "strength", "blend", "add_avatar", "remove_avatar", "ground", "record")


class ControlError(ValueError):
    pass


@dataclass
class ControlCommand:
    op: str
    avatar: str = "*"  # "*" = every avatar (style/strength/blend)
    style: str = ""
    crossfade: float = 0.5
    value: float = 1.0
    a: str = ""
    b: str = ""
    w: float = 0.0
    spec: str = ""
    name: str = ""
    on: bool = True  # ground


def _str(v, key: str, limit: int = MAX_STR, allow_empty: bool = False) -> str:
    if not isinstance(v, str):
        raise ControlError(f"{key!r} must be a string, got {type(v).__name__}")
    if len(v) > limit:
        raise ControlError(f"{key!r} is {len(v)} characters, at most {limit}")
    if not v and not allow_empty:
        raise ControlError(f"{key!r} must not be empty")
    if any(ord(c) < 32 for c in v):
        raise ControlError(f"{key!r} holds control characters")
    return v


def _num(v, key: str, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ControlError(f"{key!r} must be a number, got {type(v).__name__}")
    v = float(v)
    if not math.isfinite(v):
        raise ControlError(f"{key!r} is {v}")
    if not lo <= v <= hi:
        raise ControlError(f"{key!r} = {v:g} outside [{lo:g}, {hi:g}]")
    return v


def _avatar(v, key: str = "avatar", allow_all: bool = True) -> str:
    v = _str(v, key, 32)
    if v == "*" and allow_all:
        return v
    if not AVATAR_RE.match(v):
        raise ControlError(f"{key!r} = {v!r}: avatar names are 1-32 of A-Z a-z 0-9 _ . -")
    return v


def command_from_dict(d) -> ControlCommand:
    """A decoded JSON object -> ControlCommand (ControlError on anything off)."""
    if not isinstance(d, dict):
        raise ControlError(f"control message must be a JSON object, got {type(d).__name__}")
    op = d.get("op")
    if op not in OPS:
        raise ControlError(f"unknown op {str(op)[:40]!r}; expected one of {', '.join(OPS)}")
    allowed = {"op", "type", "id", "avatar", "style", "crossfade", "value", "a", "b", "w", "spec", "name", "on"}
    extra = set(d) - allowed
    if extra:
        raise ControlError(f"unknown field(s) {', '.join(sorted(map(str, extra)))[:80]}")
    if op == "style":
        return ControlCommand(op, _avatar(d.get("avatar", "*")), style=_str(d.get("style"), "style"),
                              crossfade=_num(d.get("crossfade", 0.5), "crossfade", *CROSSFADE_RANGE))
    if op == "strength":
        return ControlCommand(op, _avatar(d.get("avatar", "*")), value=_num(d.get("value"), "value", *STRENGTH_RANGE))
    if op == "blend":
        return ControlCommand(op, _avatar(d.get("avatar", "*")), a=_str(d.get("a"), "a"),
                              b=_str(d.get("b"), "b"), w=_num(d.get("w"), "w", 0.0, 1.0))
    if op in ("ground", "record"):
        on = d.get("on")
        if isinstance(on, int) and not isinstance(on, bool) and on in (0, 1):  # OSC sends an int
            on = bool(on)
        if not isinstance(on, bool):
            raise ControlError(f"'on' must be true or false, got {str(on)[:40]!r}")
        if op == "record":  # one avatar per recording, named
            return ControlCommand(op, _avatar(d.get("avatar"), allow_all=False), on=on)
        return ControlCommand(op, _avatar(d.get("avatar", "*")), on=on)
    if op == "add_avatar":
        name = d.get("name", "")
        return ControlCommand(op, spec=_str(d.get("spec"), "spec", MAX_SPEC),
                              name=_avatar(name, "name", allow_all=False) if name != "" else "")
    return ControlCommand(op, _avatar(d.get("avatar"), allow_all=False))


def message_bytes(text: str | bytes) -> int:
    """Size on the wire (UTF-8): 4096 characters of CJK text are 12 KiB."""
    return len(text.encode("utf-8", "surrogatepass")) if isinstance(text, str) else len(text)


def parse_json_command(text: str | bytes) -> ControlCommand:
    n = message_bytes(text)
    if n > MAX_JSON_BYTES:
        raise ControlError(f"control message of {n} bytes, at most {MAX_JSON_BYTES}")

    def no_constants(c):  # json.loads accepts NaN/Infinity by default
        raise ControlError(f"{c} is not allowed")

    try:
        d = json.loads(text, parse_constant=no_constants)
    except ControlError:
        raise
    except Exception as e:  # JSONDecodeError, UnicodeDecodeError, RecursionError
        raise ControlError(f"not valid JSON: {type(e).__name__}") from None
    return command_from_dict(d)


OSC_ADDRESSES = ("/umsd/style", "/umsd/strength", "/umsd/blend", "/umsd/avatar/add", "/umsd/avatar/remove",
                 "/umsd/ground", "/umsd/record")


def command_from_osc(address: str, args: list) -> ControlCommand:
    """An OSC control message -> ControlCommand (ControlError on anything off)."""
    n = len(args)

    def need(lo: int, hi: int) -> None:
        if not lo <= n <= hi:
            raise ControlError(f"{address}: {n} argument(s), expected {lo}" + (f"-{hi}" if hi > lo else ""))

    if address == "/umsd/style":
        need(2, 3)
        d = {"op": "style", "avatar": args[0], "style": args[1]}
        if n == 3:
            d["crossfade"] = args[2]
    elif address == "/umsd/strength":
        need(2, 2)
        d = {"op": "strength", "avatar": args[0], "value": args[1]}
    elif address == "/umsd/blend":
        need(4, 4)
        d = {"op": "blend", "avatar": args[0], "a": args[1], "b": args[2], "w": args[3]}
    elif address == "/umsd/avatar/add":
        need(1, 2)
        d = {"op": "add_avatar", "spec": args[0]}
        if n == 2:
            d["name"] = args[1]
    elif address == "/umsd/avatar/remove":
        need(1, 1)
        d = {"op": "remove_avatar", "avatar": args[0]}
    elif address == "/umsd/ground":
        need(2, 2)
        d = {"op": "ground", "avatar": args[0], "on": args[1]}
    elif address == "/umsd/record":
        need(2, 2)
        d = {"op": "record", "avatar": args[0], "on": args[1]}
    else:
        raise ControlError(f"unknown OSC control address {address[:60]!r}")
    return command_from_dict(d)
