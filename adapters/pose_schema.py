"""The project's ZeroMQ pose schema (v1): bytes <-> messages, no sockets.

Two-frame multipart messages `[topic, msgpack payload]`:

* `pose.v1.<avatar>` every frame: ``{v, seq, t_src, t_pub, fps, avatar, style, strength,
  stale, root_pos, rot}``. `rot` is the canonical skeleton's local rotations, (J=21, 4)
  quaternions (w, x, y, z), Hips = world rotation, as little-endian float32 bytes (336 B);
  `root_pos` the Hips world position in cm, right-handed Y-up, 3 little-endian float32.
  `t_src`/`t_pub` are wall-clock seconds of ingest and publish (latency = t_pub - t_src).
* `skeleton.v1.<avatar>` on subscribe and every couple of seconds: joint names (canonical
  and Unity HumanBodyBones), parents, rest offsets (cm, float32 bytes) and the conventions.

Arrays travel as bytes because msgpack cannot pack numpy scalars and a list of 84 floats
would cost twice the bytes as float64. The decoder validates everything a peer could get
wrong (size, msgpack, fields and types, version, NaN) and raises `SchemaError` whose
`reason` is one short key, so drivers can count drops per reason.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import msgpack
import numpy as np

from umsd_live.model.motion.skeleton import JOINTS, NUM_JOINTS, OFFSETS, PARENTS, UNITY_NAMES

VERSION = 1
POSE_PREFIX = b"pose.v1."
SKELETON_PREFIX = b"skeleton.v1."
MAX_MESSAGE_BYTES = 16 * 1024  # a pose is ~500 B; anything this large is not ours
AVATAR_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,32}$")
_F32 = np.dtype("<f4")
ROT_BYTES = NUM_JOINTS * 4 * 4
ROOT_BYTES = 3 * 4
MAX_ROOT_CM = 1e5  # 1 km from the origin: beyond it a value is garbage, not motion (10 km drove the model to NaN)


class SchemaError(ValueError):
    def __init__(self, reason: str, message: str):
        self.reason = reason
        super().__init__(f"{reason}: {message}")


@dataclass
class PoseMessage:
    avatar: str
    seq: int
    t_src: float
    t_pub: float
    fps: float
    style: str
    strength: float
    stale: bool
    rot: np.ndarray  # (J, 4) float32 (w, x, y, z)
    root_pos: np.ndarray  # (3,) float32 cm


def pose_topic(avatar: str) -> bytes:
    return POSE_PREFIX + avatar.encode()


def skeleton_topic(avatar: str) -> bytes:
    return SKELETON_PREFIX + avatar.encode()


def encode_pose(avatar: str, seq: int, t_src: float, t_pub: float, fps: float, style: str,
                strength: float, stale: bool, rot: np.ndarray, root_pos: np.ndarray,
                contacts=None) -> list[bytes]:
    """-> [topic, payload]. rot (J, 4), root_pos (3,); contacts: 4 bools (Foot_L, Toes_L, Foot_R,
    Toes_R: the performer's planted foot joints) or None, sent only when known."""
    payload = {
        "v": VERSION, "seq": int(seq), "t_src": float(t_src), "t_pub": float(t_pub),
        "fps": float(fps), "avatar": avatar, "style": style, "strength": float(strength),
        "stale": bool(stale),
        "root_pos": np.ascontiguousarray(root_pos, _F32).tobytes(),
        "rot": np.ascontiguousarray(rot, _F32).tobytes(),
    }
    if contacts is not None:
        payload["contacts"] = [bool(c) for c in contacts]
    return [pose_topic(avatar), msgpack.packb(payload, use_bin_type=True)]


def encode_skeleton(avatar: str) -> list[bytes]:
    payload = {
        "v": VERSION, "avatar": avatar, "joints": list(JOINTS), "unity_names": list(UNITY_NAMES),
        "parents": list(PARENTS), "offsets": OFFSETS.astype(_F32).tobytes(),
        "units": "cm", "up": "+Y", "handedness": "right",
        "rot": "local unit quaternions (w, x, y, z), float32 LE; joint 0 (Hips) = world rotation",
    }
    return [skeleton_topic(avatar), msgpack.packb(payload, use_bin_type=True)]


def _field(d: dict, key: str, types: tuple, what: str):
    if key not in d:
        raise SchemaError("schema", f"missing field {key!r}")
    v = d[key]
    if isinstance(v, bool) and bool not in types:
        raise SchemaError("schema", f"field {key!r} must be {what}, got bool")
    if not isinstance(v, types):
        raise SchemaError("schema", f"field {key!r} must be {what}, got {type(v).__name__}")
    return v


def _finite(x: float, key: str) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise SchemaError("nan", f"field {key!r} is {x}")
    return x


def _array(d: dict, key: str, nbytes: int, shape: tuple) -> np.ndarray:
    b = _field(d, key, (bytes,), "bytes")
    if len(b) != nbytes:
        raise SchemaError("schema", f"field {key!r} has {len(b)} bytes, expected {nbytes}")
    a = np.frombuffer(b, _F32).reshape(shape).astype(np.float32)
    if not np.isfinite(a).all():
        raise SchemaError("nan", f"field {key!r} holds NaN/inf")
    return a


def decode_pose(parts: list[bytes], max_bytes: int = MAX_MESSAGE_BYTES) -> PoseMessage:
    """[topic, payload] -> PoseMessage, or SchemaError(reason in size/frames/topic/msgpack/
    schema/version/nan/range)."""
    if len(parts) != 2:
        raise SchemaError("frames", f"expected 2 frames [topic, payload], got {len(parts)}")
    topic, payload = parts
    if len(topic) + len(payload) > max_bytes:
        raise SchemaError("size", f"{len(topic) + len(payload)} bytes > {max_bytes}")
    if not topic.startswith(POSE_PREFIX):
        if topic.startswith(b"pose.v"):
            raise SchemaError("version", f"topic {topic[:40]!r}: this build reads pose.v{VERSION}")
        raise SchemaError("topic", f"unexpected topic {topic[:40]!r}")
    try:
        d = msgpack.unpackb(payload, raw=False, strict_map_key=True)
    except Exception as e:  # msgpack raises several types on truncated/garbage input
        raise SchemaError("msgpack", f"{type(e).__name__}: {e}") from None
    if not isinstance(d, dict):
        raise SchemaError("schema", f"payload must be a map, got {type(d).__name__}")
    v = _field(d, "v", (int,), "int")
    if v != VERSION:
        raise SchemaError("version", f"schema version {v}, this build reads {VERSION}")
    avatar = _field(d, "avatar", (str,), "str")
    if not AVATAR_RE.match(avatar):
        raise SchemaError("schema", f"bad avatar name {avatar[:40]!r}")
    if topic[len(POSE_PREFIX):] != avatar.encode():
        raise SchemaError("topic", f"topic {topic[:40]!r} does not match avatar {avatar!r}")
    seq = _field(d, "seq", (int,), "int")
    t_src = _finite(_field(d, "t_src", (int, float), "number"), "t_src")
    t_pub = _finite(_field(d, "t_pub", (int, float), "number"), "t_pub") if "t_pub" in d else t_src
    fps = _finite(_field(d, "fps", (int, float), "number"), "fps")
    if not 0.0 < fps <= 1000.0:
        raise SchemaError("range", f"fps {fps} outside (0, 1000]")
    style = d.get("style", "")
    strength = d.get("strength", 1.0)
    stale = d.get("stale", False)
    if not isinstance(style, str) or len(style) > 256:
        raise SchemaError("schema", "field 'style' must be a str of at most 256 chars")
    if isinstance(strength, bool) or not isinstance(strength, (int, float)):
        raise SchemaError("schema", "field 'strength' must be a number")
    strength = _finite(strength, "strength")
    if not isinstance(stale, bool):
        raise SchemaError("schema", "field 'stale' must be a bool")
    rot = _array(d, "rot", ROT_BYTES, (NUM_JOINTS, 4))
    root = _array(d, "root_pos", ROOT_BYTES, (3,))
    with np.errstate(over="ignore"):  # 1e30-sized components: the norm is inf, refused below
        norm = np.linalg.norm(rot, axis=-1)
    if (norm < 0.5).any() or (norm > 2.0).any():
        raise SchemaError("range", f"rotation quaternion norms {norm.min():.3g}..{norm.max():.3g}, expected ~1")
    if np.abs(root).max() > MAX_ROOT_CM:
        raise SchemaError("range", f"root position {np.abs(root).max():.3g} cm out of range")
    rot = (rot / norm[:, None]).astype(np.float32)  # senders round; keep quaternions unit
    return PoseMessage(avatar, int(seq), t_src, float(t_pub), fps, style, strength, stale, rot, root)


@dataclass
class SkeletonMessage:
    avatar: str
    joints: list[str]
    parents: list[int]
    offsets: np.ndarray  # (J, 3) float32 cm


def decode_skeleton(parts: list[bytes]) -> SkeletonMessage:
    if len(parts) != 2 or not parts[0].startswith(SKELETON_PREFIX):
        raise SchemaError("topic", "not a skeleton.v1 message")
    try:
        d = msgpack.unpackb(parts[1], raw=False)
    except Exception as e:
        raise SchemaError("msgpack", str(e)) from None
    if not isinstance(d, dict) or d.get("v") != VERSION:
        raise SchemaError("version", f"skeleton schema {d.get('v') if isinstance(d, dict) else '?'}")
    joints = _field(d, "joints", (list,), "list")
    offs = _field(d, "offsets", (bytes,), "bytes")
    if len(offs) != len(joints) * 12:
        raise SchemaError("schema", "offsets size does not match joints")
    return SkeletonMessage(_field(d, "avatar", (str,), "str"), joints, list(d["parents"]),
                           np.frombuffer(offs, _F32).reshape(-1, 3).copy())
