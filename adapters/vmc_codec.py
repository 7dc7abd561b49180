"""VMC protocol (OSC) codec: Unity-space poses <-> datagrams, no sockets.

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
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from umsd_live.model.motion.skeleton import NUM_JOINTS, UNITY_NAMES

from .base import Counters

MAX_DATAGRAM = 1500
BONE_INDEX = {n: i for i, n in enumerate(UNITY_NAMES)}
CHEST = BONE_INDEX["Chest"]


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
        return (self.root_pos + qrot_xyzw(self.root_rot, self.bone_pos[0]),
                qmul_xyzw(self.root_rot, self.bone_rot[0]))


def qmul_xyzw(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def qrot_xyzw(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    u, w = q[:3], q[3]
    uv = np.cross(u, v)
    return v + 2.0 * (w * uv + np.cross(u, uv))


def _floats(args, n: int) -> np.ndarray | None:
    """args[0:n] as finite floats, or None (ints are tolerated: some senders emit them)."""
    if len(args) < n:
        return None
    vals = args[:n]
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in vals):
        return None
    a = np.array(vals, np.float64)
    return a if np.isfinite(a).all() else None


@dataclass
class VmcAssembler:
    """Sans-I/O VMC receiver: feed(address, args) -> completed VmcFrame or None."""

    counters: Counters = field(default_factory=Counters)
    max_abs: float = 1e4  # metres; larger values are garbage
    _root_pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    _root_rot: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    _pos: np.ndarray = field(default_factory=lambda: np.zeros((NUM_JOINTS, 3)))
    _rot: np.ndarray = field(default_factory=lambda: np.tile([0.0, 0.0, 0.0, 1.0], (NUM_JOINTS, 1)))
    _upper_chest: np.ndarray | None = None
    _seen: set = field(default_factory=set)
    _known: np.ndarray = field(default_factory=lambda: np.zeros(NUM_JOINTS, bool))
    _dirty: bool = False

    def feed(self, address: str, args: list) -> VmcFrame | None:
        if address == "/VMC/Ext/Bone/Pos":
            return self._bone(args)
        if address == "/VMC/Ext/Root/Pos":
            if not args or not isinstance(args[0], str):
                self.counters.drop("malformed")
                return None
            v = _floats(args[1:], 7)
            if v is None or not self._sane(v):
                self.counters.drop("malformed")
                return None
            self._root_pos, self._root_rot = v[:3], self._unit(v[3:7])
            self._dirty = True
            return None
        if address == "/VMC/Ext/T":
            v = _floats(args, 1)
            if v is None:
                self.counters.drop("malformed")
            return self._emit(float(v[0]) if v is not None else None)
        if address.startswith("/VMC/"):
            self.counters.ignore("other_vmc")  # blend shapes, camera, trackers: not ours
            return None
        self.counters.drop("unknown_address")
        return None

    def _bone(self, args: list) -> VmcFrame | None:
        if len(args) < 8 or not isinstance(args[0], str):
            self.counters.drop("malformed")
            return None
        name = args[0]
        v = _floats(args[1:], 7)
        if v is None or not self._sane(v):
            self.counters.drop("malformed")
            return None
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

    def _sane(self, v: np.ndarray) -> bool:
        return bool(np.abs(v[:3]).max() <= self.max_abs) and 0.5 <= float(np.linalg.norm(v[3:7])) <= 2.0

    @staticmethod
    def _unit(q: np.ndarray) -> np.ndarray:
        return q / math.sqrt(float((q * q).sum()))

    def _emit(self, t: float | None) -> VmcFrame | None:
        if not self._dirty:
            return None
        rot = self._rot.copy()
        if self._upper_chest is not None:  # fold: Chest_local' = Chest o UpperChest
            rot[CHEST] = qmul_xyzw(rot[CHEST], self._upper_chest)
        f = VmcFrame(t, self._root_pos.copy(), self._root_rot.copy(), self._pos.copy(), rot, len(self._seen),
                     self._known.copy())
        self._seen = set()
        self._dirty = False
        self.counters.frames += 1
        return f
