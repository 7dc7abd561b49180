"""VMC protocol (OSC) codec: canonical pose frames <-> datagrams, no sockets.

    dgs = encode_canonical_frame(t, rot, root_pos)        # canonical frame -> list[bytes]
    dec = VmcDecoder(); fr = dec.receive_datagram(dg, t)  # bytes -> PoseFrames (1 frame) or None

Both ends go through model/retarget/vrm.py (canonical <-> the VRM T-pose rest, Unity's
left-handed metres); the socket drivers in adapters/vmc_io.py only move the bytes.
Quaternions: the wire, and the messages' contents (`VmcFrame`, `encode_vmc_frame`), carry Unity's
(x, y, z, w); everything past them (VrmPose, model/motion/quat_np.py's products) is in the
project's (w, x, y, z), reached through `from_wire` / `to_wire` where messages meet VrmPose.

Sending (we are a Performer, the VTuber app a Marionette), per frame:
  /VMC/Ext/Root/Pos "root" px py pz qx qy qz qw
  /VMC/Ext/Bone/Pos <HumanBodyBones name> px py pz qx qy qz qw   (x21, LOCAL pose)
  /VMC/Ext/OK 1
  /VMC/Ext/T <time>                                              (exactly one, last)
Every number but OK's is typed `f` explicitly (python-osc would send a Python int as `i`,
which strict receivers skip). Messages are packed greedily into bundles of at most
`max_bytes` (1500, one Ethernet MTU; 21 bones need two datagrams), in this order, so the
frame's /VMC/Ext/T arrives after its bones. `bundle=False` sends one message per datagram
for receivers that cannot take bundles.

Receiving (from a mocap app as Performer): `VmcAssembler` is fed OSC messages and returns a
`VmcFrame` whenever a frame is complete: on /VMC/Ext/T, or, for senders that never send T,
when a bone repeats before a T. Unknown bones (fingers, eyes) are ignored and counted;
UpperChest is folded into Chest (the canonical skeleton has no UpperChest).

Parsing (`parse_packet`) is our own, not python-osc's: its bundle loop trusts the element size
(a size of -4 steps back onto itself for good) and it reads a float cut off by the datagram's
end as 0.0. Ours is bounded by construction: every size is checked against the bytes that are
left before anything is read, a bundle element is at least 8 bytes (so a datagram of n bytes
has at most n / 8 of them), nesting is at most MAX_DEPTH deep, a datagram yields at most
MAX_MESSAGES messages, and a message's arguments must end exactly where its element ends.
Any violation drops the whole datagram with one `OscError(reason)`.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from umsd_live.model.motion import quat_np as qn
from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion.skeleton import NUM_JOINTS, UNITY_NAMES

from .base import Counters

MAX_DATAGRAM = 1500
MAX_OSC_DATAGRAM = 16 * 1024  # received datagrams; a VMC frame sends ~2 of 1500 bytes
MAX_DEPTH = 4  # nested bundles
MAX_MESSAGES = 256  # per datagram: a VMC frame is 24 messages, a hand-tracked one ~60
MAX_ARGS = 64  # per message
BONE_INDEX = {n: i for i, n in enumerate(UNITY_NAMES)}
CHEST = BONE_INDEX["Chest"]
REST_EVERY_S = 1.0  # VmcDecoder takes up a sender's changed rest offsets at most this often


def from_wire(q) -> np.ndarray:
    """Wire / Unity order (x, y, z, w) (..., 4) -> (w, x, y, z), the order of quat_np."""
    return np.asarray(q, np.float64)[..., [3, 0, 1, 2]]


def to_wire(q) -> np.ndarray:
    """(w, x, y, z) (..., 4) -> the wire / Unity order (x, y, z, w)."""
    return np.asarray(q, np.float64)[..., [1, 2, 3, 0]]


def load_vrm():
    """model.retarget.vrm (issue 6), imported when first needed so the rest runs without it."""
    try:
        from umsd_live.model.retarget import vrm
    except ImportError as e:
        raise RuntimeError("VMC needs model/retarget/vrm.py (canonical <-> VRM T-pose retargeting), "
                           f"which is not installed: {e}") from None
    return vrm


def _msg(address: str, args: list, types: str):
    b = OscMessageBuilder(address)
    for v, ty in zip(args, types):
        b.add_arg(float(v) if ty == "f" else v, ty)
    return b.build()


def vmc_messages(t: float, root_pos, root_rot, bone_pos, bone_rot, ok: bool = True) -> list:
    """One frame's OSC messages, in send order.

    root_pos (3,) m, root_rot (4,) (x, y, z, w), bone_pos (J, 3) local positions (m, the
    avatar's rest offsets; Hips' is its position under the root), bone_rot (J, 4) local
    (x, y, z, w); all Unity coordinates (left-handed, Y-up).
    """
    rp, rq = np.asarray(root_pos, np.float64), np.asarray(root_rot, np.float64)
    bp, bq = np.asarray(bone_pos, np.float64), np.asarray(bone_rot, np.float64)
    msgs = [_msg("/VMC/Ext/Root/Pos", ["root", *rp.tolist(), *rq.tolist()], "sfffffff")]
    for j, name in enumerate(UNITY_NAMES):
        msgs.append(_msg("/VMC/Ext/Bone/Pos", [name, *bp[j].tolist(), *bq[j].tolist()], "sfffffff"))
    if ok:
        msgs.append(_msg("/VMC/Ext/OK", [1], "i"))
    msgs.append(_msg("/VMC/Ext/T", [t], "f"))
    return msgs


def pack_datagrams(msgs: list, bundle: bool = True, max_bytes: int = MAX_DATAGRAM) -> list[bytes]:
    """Messages -> datagrams: greedy bundles of at most max_bytes, or one message each."""
    if not bundle:
        return [m.dgram for m in msgs]
    out: list[bytes] = []
    cur: list = []
    size = 16  # "#bundle\0" + 8-byte timetag
    for m in msgs:
        n = 4 + m.size  # each element is prefixed by its int32 size
        if n + 16 > max_bytes:
            raise ValueError(f"OSC message {m.address} of {m.size} bytes does not fit a {max_bytes}-byte bundle")
        if cur and size + n > max_bytes:
            out.append(_bundle(cur))
            cur, size = [], 16
        cur.append(m)
        size += n
    if cur:
        out.append(_bundle(cur))
    return out


def _bundle(msgs: list) -> bytes:
    b = OscBundleBuilder(IMMEDIATELY)
    for m in msgs:
        b.add_content(m)
    return b.build().dgram


def encode_vmc_frame(t: float, root_pos, root_rot, bone_pos, bone_rot, bundle: bool = True,
                     max_bytes: int = MAX_DATAGRAM) -> list[bytes]:
    return pack_datagrams(vmc_messages(t, root_pos, root_rot, bone_pos, bone_rot), bundle, max_bytes)


# ---------------------------------------------------------------- parsing (OSC 1.0)
class OscError(ValueError):
    """A malformed OSC datagram; `reason` is one short key for the drop counters."""

    def __init__(self, reason: str, message: str):
        self.reason = reason
        super().__init__(f"{reason}: {message}")


@dataclass(frozen=True)
class OscMessage:
    address: str
    args: tuple
    types: str  # the type tags as received, without the comma


# fixed-size argument types: tag -> (bytes, struct format or None for no value)
_FIXED = {"i": (4, ">i"), "f": (4, ">f"), "d": (8, ">d"), "h": (8, ">q"), "t": (8, ">Q"), "c": (4, ">i"),
          "r": (4, ">I"), "m": (4, ">I")}
_NO_DATA = {"T": True, "F": False, "N": None, "I": math.inf}


def _string(data: bytes, i: int, end: int, what: str) -> tuple[str, int]:
    """OSC-string at data[i:end] -> (text, index after its padding)."""
    z = data.find(b"\0", i, end)
    if z < 0:
        raise OscError("truncated", f"{what} not terminated")
    nxt = i + ((z - i) // 4 + 1) * 4  # the NUL plus padding to a multiple of 4
    if nxt > end:
        raise OscError("truncated", f"{what} padding past the end")
    try:
        return data[i:z].decode("utf-8"), nxt
    except UnicodeDecodeError:
        raise OscError("bad_string", f"{what} is not UTF-8") from None


def _message(data: bytes, i: int, end: int) -> OscMessage:
    address, i = _string(data, i, end, "address")
    if not address.startswith("/"):
        raise OscError("address", f"address {address[:40]!r} does not start with '/'")
    if i == end:  # OSC 1.0 allows a message without a type tag string: no arguments
        return OscMessage(address, (), "")
    if data[i:i + 1] != b",":
        raise OscError("type_tag", "type tag string does not start with ','")
    tags, i = _string(data, i, end, "type tags")
    tags = tags[1:]
    if len(tags) > MAX_ARGS:
        raise OscError("too_many", f"{len(tags)} arguments, at most {MAX_ARGS}")
    args = []
    for ty in tags:
        if ty in _NO_DATA:
            args.append(_NO_DATA[ty])
        elif ty in _FIXED:
            n, fmt = _FIXED[ty]
            if i + n > end:  # a value cut off by the datagram's end is an error, never 0
                raise OscError("truncated", f"argument {ty!r} of {address[:40]} cut off")
            args.append(struct.unpack_from(fmt, data, i)[0])
            i += n
        elif ty in "sS":
            v, i = _string(data, i, end, "string argument")
            args.append(v)
        elif ty == "b":
            if i + 4 > end:
                raise OscError("truncated", "blob size cut off")
            n = struct.unpack_from(">i", data, i)[0]
            if n < 0 or i + 4 + n > end:
                raise OscError("bad_size", f"blob of {n} bytes, {end - i - 4} left")
            args.append(bytes(data[i + 4:i + 4 + n]))
            i += 4 + -(-n // 4) * 4
            if i > end:
                raise OscError("truncated", "blob padding past the end")
        else:  # arrays ('[', ']') and unknown tags
            raise OscError("type_tag", f"unsupported type tag {ty!r}")
    if i != end:
        raise OscError("trailing", f"{end - i} byte(s) after the arguments of {address[:40]}")
    return OscMessage(address, tuple(args), tags)


def _element(data: bytes, i: int, end: int, depth: int, out: list) -> None:
    if data.startswith(b"#bundle\0", i):
        if depth >= MAX_DEPTH:
            raise OscError("depth", f"bundles nested deeper than {MAX_DEPTH}")
        if end - i < 16:
            raise OscError("truncated", "bundle header cut off")
        i += 16  # "#bundle\0" + 8-byte time tag (ignored: we apply poses on arrival)
        while i < end:
            if end - i < 4:
                raise OscError("truncated", "bundle element size cut off")
            n = struct.unpack_from(">i", data, i)[0]
            # n >= 4 and a multiple of 4: every element moves i forward by at least 8
            if n <= 0 or n % 4 or n > end - i - 4:
                raise OscError("bad_size", f"bundle element of {n} bytes, {end - i - 4} left")
            _element(data, i + 4, i + 4 + n, depth + 1, out)
            i += 4 + n
        return
    if len(out) >= MAX_MESSAGES:
        raise OscError("too_many", f"more than {MAX_MESSAGES} messages in one datagram")
    out.append(_message(data, i, end))


def parse_packet(data: bytes, max_bytes: int = MAX_OSC_DATAGRAM) -> list[OscMessage]:
    """One UDP datagram (an OSC message or bundle) -> its messages, in order; OscError when
    any part of it is malformed (the whole datagram is dropped, never half of it)."""
    if len(data) > max_bytes:
        raise OscError("oversize", f"{len(data)} bytes > {max_bytes}")
    if not data or len(data) % 4:  # OSC 1.0: sizes are multiples of 4
        raise OscError("alignment", f"{len(data)} bytes is not a multiple of 4")
    out: list[OscMessage] = []
    _element(bytes(data), 0, len(data), 0, out)
    return out


@dataclass
class VmcFrame:
    """One received frame in Unity coordinates; bones never received stay at identity."""

    t: float | None  # the sender's /VMC/Ext/T, if it sent one
    root_pos: np.ndarray  # (3,) m
    root_rot: np.ndarray  # (4,) (x, y, z, w)
    bone_pos: np.ndarray  # (J, 3) m, local
    bone_rot: np.ndarray  # (J, 4) (x, y, z, w), local
    updated: int  # how many canonical bones this frame carried
    known: np.ndarray  # (J,) bool: bones received at least once (their bone_pos is the sender's rest offset)

    def hips_world(self) -> tuple[np.ndarray, np.ndarray]:
        """Hips world position (3,) m and rotation (4,) xyzw: root transform o Hips local."""
        r = from_wire(self.root_rot)
        return self.root_pos + qn.rotate(r, self.bone_pos[0]), to_wire(qn.mul(r, from_wire(self.bone_rot[0])))


MAX_POS_M = 1000.0  # 1 km from the origin: a mocap volume is tens of metres (1e4 m drove the model to NaN)
QUAT_NORM = (0.5, 2.0)  # senders round; anything further from 1 is not a rotation


def _floats(args, what: str) -> np.ndarray:
    """args as finite floats (ints are tolerated: some senders emit them), else VmcError."""
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in args):
        raise VmcError("type", f"{what}: expected numbers")
    a = np.array(args, np.float64)
    if not np.isfinite(a).all():
        raise VmcError("nan", f"{what}: NaN/inf")
    return a


class VmcError(ValueError):
    def __init__(self, reason: str, message: str):
        self.reason = reason
        super().__init__(f"{reason}: {message}")


@dataclass
class VmcAssembler:
    """Sans-I/O VMC receiver: feed(address, args) -> completed VmcFrame or None."""

    counters: Counters = field(default_factory=Counters)
    max_abs: float = MAX_POS_M  # metres; larger values are garbage
    _root_pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    _root_rot: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    _pos: np.ndarray = field(default_factory=lambda: np.zeros((NUM_JOINTS, 3)))
    _rot: np.ndarray = field(default_factory=lambda: np.tile([0.0, 0.0, 0.0, 1.0], (NUM_JOINTS, 1)))
    _upper_chest: np.ndarray | None = None
    _seen: set = field(default_factory=set)
    _known: np.ndarray = field(default_factory=lambda: np.zeros(NUM_JOINTS, bool))
    _dirty: bool = False

    def feed(self, address: str, args: list | tuple) -> VmcFrame | None:
        """One message; a bad one is dropped and counted by reason (arity, type, nan, range)."""
        try:
            return self._feed(address, args)
        except VmcError as e:
            self.counters.drop(e.reason)
            return None

    def _feed(self, address: str, args) -> VmcFrame | None:
        if address == "/VMC/Ext/Bone/Pos":
            return self._bone(args)
        if address == "/VMC/Ext/Root/Pos":
            # v2.0: name + 7 numbers; v2.1 adds scale and offset (6 more), which we do not use
            if len(args) not in (8, 14):
                raise VmcError("arity", f"Root/Pos with {len(args)} arguments, expected 8 or 14")
            if not isinstance(args[0], str):
                raise VmcError("type", "Root/Pos name is not a string")
            v = self._pose(_floats(args[1:8], "Root/Pos"))
            self._root_pos, self._root_rot = v[:3], self._unit(v[3:7])
            self._dirty = True
            return None
        if address == "/VMC/Ext/T":
            if len(args) != 1:
                raise VmcError("arity", f"T with {len(args)} arguments, expected 1")
            return self._emit(float(_floats(args, "T")[0]))
        if address.startswith("/VMC/"):
            self.counters.ignore("other_vmc")  # blend shapes, camera, trackers: not ours
            return None
        raise VmcError("unknown_address", address[:40])

    def _bone(self, args) -> VmcFrame | None:
        if len(args) != 8:  # a cut message must never read as a rotation (a lost w flips a bone)
            raise VmcError("arity", f"Bone/Pos with {len(args)} arguments, expected 8")
        if not isinstance(args[0], str):
            raise VmcError("type", "Bone/Pos name is not a string")
        name = args[0]
        v = self._pose(_floats(args[1:], "Bone/Pos"))
        if name == "UpperChest":
            self._upper_chest = self._unit(v[3:7])
            return None
        j = BONE_INDEX.get(name)
        if j is None:
            self.counters.ignore("other_bone")  # fingers, eyes, jaw
            return None
        out = None
        if j in self._seen:  # a sender without /VMC/Ext/T: a repeated bone starts a new frame
            out = self._emit(None)
        self._pos[j], self._rot[j] = v[:3], self._unit(v[3:7])
        self._seen.add(j)
        self._known[j] = True
        self._dirty = True
        return out

    def _pose(self, v: np.ndarray) -> np.ndarray:
        """(px, py, pz, qx, qy, qz, qw) inside the physical ranges, else VmcError("range")."""
        if float(np.abs(v[:3]).max()) > self.max_abs:
            raise VmcError("range", f"position {np.abs(v[:3]).max():.3g} m beyond {self.max_abs:g} m")
        n = float(np.linalg.norm(v[3:7]))
        if not QUAT_NORM[0] <= n <= QUAT_NORM[1]:
            raise VmcError("range", f"quaternion norm {n:.3g}, expected ~1")
        return v

    @staticmethod
    def _unit(q: np.ndarray) -> np.ndarray:
        return q / math.sqrt(float((q * q).sum()))

    def _emit(self, t: float | None) -> VmcFrame | None:
        if not self._dirty:
            return None
        rot = self._rot.copy()
        if self._upper_chest is not None:  # fold: Chest_local' = Chest o UpperChest
            rot[CHEST] = to_wire(qn.mul(from_wire(rot[CHEST]), from_wire(self._upper_chest)))
        f = VmcFrame(t, self._root_pos.copy(), self._root_rot.copy(), self._pos.copy(), rot, len(self._seen),
                     self._known.copy())
        self._seen = set()
        self._dirty = False
        self.counters.frames += 1
        return f


# ---------------------------------------------------------------- canonical frames <-> datagrams
def encode_canonical_frame(t: float, rot, root_pos, rest=None, bundle: bool = True,
                           max_bytes: int = MAX_DATAGRAM) -> list[bytes]:
    """One canonical frame -> its VMC datagrams (module docstring's send order).

    rot (J, 4) canonical local rotations (w, x, y, z; Hips' = world), root_pos (3,) Hips world
    position (cm), t the /VMC/Ext/T time (s), rest (J, 3) the bone positions to send (m, Unity;
    default the VRM T-pose of the canonical bone lengths). Root/Pos carries the ground-plane
    travel, the Hips bone its height and rotation. VmcError("nonfinite") rather than a NaN or
    inf on the wire."""
    vrm = load_vrm()
    pose = vrm.canonical_to_vrm(np.asarray(rot, np.float32)[None], np.asarray(root_pos, np.float32)[None])
    q = to_wire(pose.rot[0])  # (J, 4) Unity local, wire order
    hips = np.asarray(pose.root_pos, np.float64)[0]  # (3,) m Unity
    if not (np.isfinite(q).all() and np.isfinite(hips).all()):
        raise VmcError("nonfinite", "the retargeted pose holds NaN/inf")
    bone_pos = np.array(vrm.vrm_rest_offsets() if rest is None else rest, np.float64)
    bone_pos[0] = (0.0, hips[1], 0.0)
    return encode_vmc_frame(t, (hips[0], 0.0, hips[2]), (0.0, 0.0, 0.0, 1.0), bone_pos, q, bundle, max_bytes)


class VmcDecoder:
    """Sans-I/O VMC receiver: `receive_datagram(bytes, t)` -> a one-frame canonical PoseFrames or None.

    Per datagram: parse (a malformed one is dropped whole, counted by OscError.reason), feed
    each message to the VmcAssembler, keep only the newest frame the datagram completed (the
    others are counted "superseded": a datagram of 256 repeated Hips bones completes 255), and
    retarget it from the sender's avatar to the canonical skeleton, stamped `t`. The sender's
    bone positions are its rest offsets: they tell the retargeter its T-pose bone directions and
    leg length (bones it never sent keep the reference VRM's); a change of them is taken up at
    most once per `rest_every_s`, since a new retarget rig costs ~100 ms to build.
    """

    def __init__(self, counters: Counters | None = None, max_datagram: int = MAX_OSC_DATAGRAM,
                 rest_every_s: float = REST_EVERY_S) -> None:
        self.counters = counters if counters is not None else Counters()
        self.max_datagram, self.rest_every_s = max_datagram, rest_every_s
        self.assembler = VmcAssembler(self.counters)
        self.vrm = load_vrm()
        self.rest = np.asarray(self.vrm.vrm_rest_offsets(), np.float32)
        self._rest_used: np.ndarray | None = None  # the rest offsets the retargeter uses now
        self._rest_at = -math.inf

    def receive_datagram(self, data: bytes, t: float) -> PoseFrames | None:
        self.counters.received += 1
        try:
            msgs = parse_packet(data, self.max_datagram)
        except OscError as e:
            self.counters.drop(e.reason)
            return None
        newest = None
        for m in msgs:
            try:
                f = self.assembler.feed(m.address, m.args)
            except Exception:  # a bug on one message must not kill the receiver; count it
                self.counters.drop("handler_error")
                continue
            if f is not None:
                if newest is not None:
                    self.counters.drop("superseded")
                newest = f
        return None if newest is None else self._canonical(newest, t)

    def _rest_of(self, f: VmcFrame, t: float) -> np.ndarray:
        rest = self.rest.copy()
        known = f.known.copy()
        known[0] = False  # Hips' local position is its current height, not a rest offset
        rest[known] = f.bone_pos[known]
        if self._rest_used is None or not np.array_equal(rest, self._rest_used):
            if t - self._rest_at < self.rest_every_s:
                self.counters.ignore("rest_change_deferred")
                return self._rest_used
            self._rest_used, self._rest_at = rest, t
        return self._rest_used

    def _canonical(self, f: VmcFrame, t: float) -> PoseFrames | None:
        hips_p, hips_q = f.hips_world()
        rot = f.bone_rot.copy()
        rot[0] = hips_q
        pose = self.vrm.VrmPose(rot=from_wire(rot)[None].astype(np.float32), root_pos=hips_p[None].astype(np.float32),
                                rest_offsets=self._rest_of(f, t).astype(np.float32))
        crot, croot = self.vrm.vrm_to_canonical(pose)
        crot, croot = np.asarray(crot, np.float32), np.asarray(croot, np.float32)
        if not (np.isfinite(crot).all() and np.isfinite(croot).all()):
            self.counters.drop("nan")
            return None
        return PoseFrames(np.array([t]), crot.reshape(1, -1, 4), croot.reshape(1, 3))
