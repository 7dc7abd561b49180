"""BVH uploads over the viewer's WebSocket: chunk codec and reassembly, no sockets.

python-websockets' HTTP side answers GET only, so the page sends a file as binary WebSocket
messages on the socket it already has. Each message is one chunk:

    2 bytes   H, big-endian: the header's length (1..MAX_HEADER)
    H bytes   JSON header (UTF-8): {"upload": ID, "seq": N, "last": bool,
                                    and on seq 0: "name": FILE.bvh, "size": TOTAL, "avatar"?: NAME}
    the rest  the chunk's data, at most MAX_CHUNK bytes

ID is 1-32 of A-Z a-z 0-9 _ -; seq counts 0, 1, 2, ... and the chunk with "last": true ends
the upload, whose bytes must then add up to the declared size. A connection has at most one
upload in progress, each at most MAX_UPLOAD_BYTES, and all connections together hold at most
an `UploadBudget`'s bytes (reserved at seq 0 for the declared size, so a refusal comes before
any data is sent). An upload with no chunk for STALL_S is dropped (`Assembler.expire`).

`Assembler.feed(frame, t)` answers None (more to come, or a chunk of an upload that already
failed: one error per upload, not one per chunk), `UploadDone` or `UploadFailed`, whose `kind`
is a short reason for the drop counters and `reason` the one-line error for the page.
The driver (adapters/ws_io.py) writes a finished file to a private folder and adds it as a
`bvh:` avatar; the BVH itself is parsed and checked there, by the usual reader.
"""
from __future__ import annotations

import json
import re
from collections import deque
from dataclasses import dataclass, field

from .pose_schema import AVATAR_RE

MAX_HEADER = 512
MAX_CHUNK = 48 * 1024  # data per message: with the header well under ws_io.MAX_WS_FRAME (64 KiB)
MAX_UPLOAD_BYTES = 32 << 20
MAX_HELD_BYTES = 64 << 20  # every connection's uploads in progress together
STALL_S = 10.0
MAX_NAME = 128
UPLOAD_ID_RE = re.compile(r"^[A-Za-z0-9_-]{1,32}$")


class UploadError(ValueError):
    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(reason)
        self.kind = kind


@dataclass(frozen=True)
class UploadDone:
    upload: str
    name: str  # sanitised file name
    data: bytes
    avatar: str = ""  # "" = the server picks one


@dataclass(frozen=True)
class UploadFailed:
    upload: str | None
    kind: str  # header, order, size, name, busy, stalled
    reason: str


def encode_chunk(header: dict, data: bytes = b"") -> bytes:
    h = json.dumps(header, separators=(",", ":")).encode()
    return len(h).to_bytes(2, "big") + h + bytes(data)


def decode_chunk(frame: bytes) -> tuple[dict, bytes]:
    """One binary message -> (header, data); UploadError("header", ...) when it is not a chunk."""
    if len(frame) < 2:
        raise UploadError("header", f"upload chunk of {len(frame)} byte(s): no header")
    n = int.from_bytes(frame[:2], "big")
    if not 1 <= n <= MAX_HEADER or len(frame) < 2 + n:
        raise UploadError("header", f"upload chunk header of {n} bytes (at most {MAX_HEADER}, within the message)")
    try:
        header = json.loads(frame[2:2 + n].decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise UploadError("header", "upload chunk header is not JSON") from None
    if not isinstance(header, dict):
        raise UploadError("header", "upload chunk header must be a JSON object")
    uid, seq, last = header.get("upload"), header.get("seq"), header.get("last", False)
    if not isinstance(uid, str) or not UPLOAD_ID_RE.match(uid):
        raise UploadError("header", "upload id must be 1-32 of A-Z a-z 0-9 _ -")
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        raise UploadError("header", f"upload {uid}: seq must be an integer >= 0")
    if not isinstance(last, bool):
        raise UploadError("header", f"upload {uid}: 'last' must be true or false")
    return header, frame[2 + n:]


def safe_name(name) -> str:
    """The client's file name -> a plain `X.bvh` file name (no folders, only A-Z a-z 0-9 . _ -),
    or UploadError("name", ...)."""
    if not isinstance(name, str) or not name.strip():
        raise UploadError("name", "upload needs a file name")
    if len(name) > MAX_NAME or any(ord(ch) < 32 for ch in name):
        raise UploadError("name", f"file name too long (at most {MAX_NAME}) or with control characters")
    base = re.split(r"[/\\]", name.strip())[-1]
    base = re.sub(r"[^A-Za-z0-9._-]", "_", base).lstrip(".")
    if not base.lower().endswith(".bvh") or len(base) <= 4:
        raise UploadError("name", f"{base[:60] or name[:60]!r} is not a .bvh file name")
    return base


def chunks(upload: str, name: str, data: bytes, avatar: str = "", size: int = MAX_CHUNK) -> list[bytes]:
    """A whole file -> its upload messages (the page does the same in viewer.js)."""
    parts = [data[i:i + size] for i in range(0, len(data), size)] or [b""]
    out = []
    for k, part in enumerate(parts):
        h = {"upload": upload, "seq": k, "last": k == len(parts) - 1}
        if k == 0:
            h.update(name=name, size=len(data), **({"avatar": avatar} if avatar else {}))
        out.append(encode_chunk(h, part))
    return out


class UploadBudget:
    """Bytes reserved by the uploads in progress, over every connection."""

    def __init__(self, limit: int = MAX_HELD_BYTES) -> None:
        self.limit, self.held = limit, 0

    def take(self, n: int) -> bool:
        if self.held + n > self.limit:
            return False
        self.held += n
        return True

    def give(self, n: int) -> None:
        self.held = max(0, self.held - n)


@dataclass
class _Upload:
    uid: str
    name: str
    avatar: str
    size: int
    t_last: float
    next_seq: int = 0
    got: int = 0
    parts: list = field(default_factory=list)


class Assembler:
    """One connection's uploads (at most one in progress), fed binary messages."""

    def __init__(self, budget: UploadBudget, max_bytes: int = MAX_UPLOAD_BYTES, stall_s: float = STALL_S) -> None:
        self.budget, self.max_bytes, self.stall_s = budget, max_bytes, stall_s
        self.active: _Upload | None = None
        self._failed: deque[str] = deque(maxlen=8)  # their later chunks are ignored, not answered

    def feed(self, frame: bytes, t: float) -> UploadDone | UploadFailed | None:
        try:
            header, data = decode_chunk(frame)
        except UploadError as e:
            return UploadFailed(None, e.kind, str(e))
        uid, seq = header["upload"], header["seq"]
        if uid in self._failed and seq != 0:  # seq 0 again: a retry under the same id
            return None
        try:
            if len(data) > MAX_CHUNK:
                raise UploadError("size", f"upload {uid}: chunk of {len(data)} bytes, at most {MAX_CHUNK}")
            up = self.active
            if up is None or up.uid != uid:
                if seq != 0:
                    raise UploadError("order", f"upload {uid}: chunk {seq} out of order (expected 0: no such upload "
                                               "in progress)")
                if up is not None:
                    self._failed.append(uid)  # the one in progress goes on
                    return UploadFailed(uid, "busy", f"upload {uid} refused: upload {up.uid} is still in progress "
                                                     "(one at a time)")
                up = self._begin(header, t)
                if uid in self._failed:
                    self._failed.remove(uid)
            elif seq != up.next_seq:
                raise UploadError("order", f"upload {uid}: chunk {seq} out of order (expected {up.next_seq})")
            up.got += len(data)
            if up.got > up.size:
                raise UploadError("size", f"upload {uid}: more than the declared {up.size} bytes")
            up.parts.append(data)
            up.next_seq, up.t_last = seq + 1, t
            if not header["last"]:
                return None
            if up.got != up.size:
                raise UploadError("size", f"upload {uid}: {up.got} bytes, {up.size} declared")
        except UploadError as e:
            return self._fail(uid, e.kind, str(e))
        self._release()
        return UploadDone(uid, up.name, b"".join(up.parts), up.avatar)

    def _begin(self, header: dict, t: float) -> _Upload:
        uid, size, avatar = header["upload"], header.get("size"), header.get("avatar", "")
        name = safe_name(header.get("name"))
        if isinstance(size, bool) or not isinstance(size, int) or size < 0:
            raise UploadError("header", f"upload {uid}: 'size' (the file's bytes) must be an integer >= 0")
        if size > self.max_bytes:
            raise UploadError("size", f"upload {uid}: {name} is {size} bytes, at most {self.max_bytes} "
                                      f"({self.max_bytes / 2**20:.0f} MiB)")
        if not isinstance(avatar, str) or (avatar and not AVATAR_RE.match(avatar)):
            raise UploadError("name", f"upload {uid}: avatar names are 1-32 of A-Z a-z 0-9 _ . -")
        if not self.budget.take(size):
            raise UploadError("busy", f"upload {uid} refused: the server holds {self.budget.held / 2**20:.0f} MiB "
                                      f"of uploads, at most {self.budget.limit / 2**20:.0f} MiB; try again")
        self.active = _Upload(uid, name, avatar, size, t)
        return self.active

    def _fail(self, uid: str, kind: str, reason: str) -> UploadFailed:
        if self.active is not None and self.active.uid == uid:
            self._release()
        self._failed.append(uid)
        return UploadFailed(uid, kind, reason)

    def _release(self) -> None:
        if self.active is not None:
            self.budget.give(self.active.size)
            self.active = None

    def expire(self, t: float) -> UploadFailed | None:
        """The upload in progress when it got no chunk for stall_s: dropped, its bytes given back."""
        up = self.active
        if up is None or t - up.t_last <= self.stall_s:
            return None
        return self._fail(up.uid, "stalled", f"upload {up.uid}: no chunk for {self.stall_s:g} s, dropped "
                                             f"({up.got} of {up.size} bytes)")

    def close(self) -> None:
        self._release()
