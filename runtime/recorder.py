"""Recording started and stopped from the viewer: one avatar's styled motion to a BVH file.

The `record` control message (`{"op": "record", "avatar": "a0", "on": true}`) starts a
recording of that avatar's published frames (held, stale frames are skipped) and `on: false`
stops it and writes the file with the project's BVH writer (adapters/replay.BvhRecorderSink,
the same writer as `--record`), on the canonical skeleton at the avatar's frame rate. The
viewer then downloads it from `/recordings/<name>` (runtime: WebSocketServer.downloads).

Files go into one folder per server run (`folder`, default a fresh temporary directory,
created on the first recording). Only files this recorder wrote are served, looked up by a
name that must match RECORDING_RE: no path from a request ever reaches the file system, so
no `..`, slash or symlink can lead out of the folder.
"""
from __future__ import annotations

import os
import re
import tempfile
import time

from umsd_live.adapters.base import OutFrame, Sink
from umsd_live.adapters.replay import BvhRecorderSink

RECORDING_RE = re.compile(r"^[A-Za-z0-9_.-]{1,80}\.bvh$")
MAX_RECORDINGS = 64  # per run; the oldest name is forgotten (its file stays on disk)


class PageRecorder(Sink):
    """At most one recording at a time. start(avatar) -> file name; stop() -> (name, frames)."""

    kind = "page-record"

    def __init__(self, folder: str | None = None, max_frames: int = 60 * 60 * 30) -> None:
        super().__init__()
        self._folder = folder
        self.max_frames = max_frames
        self.avatar: str | None = None
        self.name: str | None = None
        self._sink: BvhRecorderSink | None = None
        self.files: dict[str, str] = {}  # name -> absolute path, finished recordings only

    @property
    def folder(self) -> str:
        if self._folder is None:
            self._folder = tempfile.mkdtemp(prefix="umsd-recordings-")
        os.makedirs(self._folder, exist_ok=True)
        return os.path.realpath(self._folder)

    @property
    def active(self) -> bool:
        return self._sink is not None

    def start(self, avatar: str) -> str:
        if self._sink is not None:
            raise ValueError(f"already recording [{self.avatar}] to {self.name}; stop it first")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        name, k = f"{avatar}_{stamp}.bvh", 1
        while name in self.files or os.path.exists(os.path.join(self.folder, name)):
            k += 1
            name = f"{avatar}_{stamp}_{k}.bvh"
        self._sink = BvhRecorderSink(os.path.join(self.folder, name), avatars=1, max_frames=self.max_frames)
        self.avatar, self.name = avatar, name
        return name

    def stop(self) -> tuple[str, int]:
        """Write the file. -> (name, frames); frames 0 writes nothing (and serves nothing)."""
        if self._sink is None:
            raise ValueError("not recording")
        sink, name = self._sink, self.name
        self._sink = self.avatar = self.name = None
        sink.close()
        frames = sum(n for _, n in sink.written)
        if frames:
            self.files[name] = os.path.join(self.folder, name)
            while len(self.files) > MAX_RECORDINGS:
                self.files.pop(next(iter(self.files)))
        return name, frames

    def path_of(self, name: str) -> str | None:
        """A finished recording's path by its file name; None for any other name."""
        if not isinstance(name, str) or not RECORDING_RE.match(name) or name not in self.files:
            return None
        path = os.path.realpath(self.files[name])
        if os.path.dirname(path) != self.folder or not os.path.isfile(path):
            return None
        return path

    def control(self, avatar: str, on: bool, avatars) -> dict:
        """The `record` op: avatars is the server's current avatar names."""
        if on:
            if avatar not in avatars:
                raise ValueError(f"no avatar {avatar!r} to record (avatars: {', '.join(avatars) or 'none'})")
            return {"on": True, "avatar": avatar, "file": self.start(avatar)}
        name, frames = self.stop()
        out = {"on": False, "file": name, "frames": frames}
        if frames:
            out["url"] = f"/recordings/{name}"
        return out

    # -- Sink ---------------------------------------------------------------------------
    def send(self, frames: list[OutFrame]) -> None:
        if self._sink is None:
            return
        mine = [f for f in frames if f.avatar == self.avatar]
        if mine:
            self._sink.send(mine)
            self.counters.frames += len(mine)

    def avatar_removed(self, avatar: str) -> None:
        if avatar == self.avatar:  # keep what was recorded
            self.stop()

    def close(self) -> None:
        if self._sink is not None:
            self.stop()

    def describe(self) -> str:
        return f"viewer recordings in {self._folder or '(a temporary folder, made on the first recording)'}"
