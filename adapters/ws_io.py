"""The viewer's server: static files over plain HTTP and a WebSocket at /ws, one port.

One asyncio server (python-websockets) answers both: a GET without Upgrade gets a file from
web_viewer/ (same origin for the page and its socket, one port to open), /ws upgrades.

Latest-only relay: each client has a slot per avatar holding only the newest encoded frame
and its own sender task. A client that stops reading blocks only its own `await send()`;
meanwhile its slots are overwritten (counted as dropped for that client) and every other
client keeps getting every frame. Frames are encoded once per tick, not once per client.
The socket's kernel send buffer is kept small so a stalled client holds little stale data.

Security: bound to 127.0.0.1 unless --bind-all. The WebSocket's Host header must name this
server: a loopback name by default (a DNS-rebinding page reaches 127.0.0.1 under its own
domain name, which is refused here), with --bind-all also any IP literal and this machine's
host name, plus the names of `allowed_hosts`; a browser connection must moreover be
same-origin (Origin host:port = Host), so another web page cannot drive the controls.
Control messages over MAX_JSON_BYTES get an error reply (frames up to MAX_WS_FRAME are read;
a larger frame closes that connection, 1009); all are validated by adapters/control.py.
Binary messages are BVH upload chunks (adapters/upload.py): a finished file is written to a
private folder of this server's, added as a `bvh:` avatar through on_control, then deleted
(the replay source has read it); the reply is an `upload` ack naming the avatar, or an error.
"""
from __future__ import annotations

import asyncio
import http
import ipaddress
import json
import logging
import mimetypes
import os
import shutil
import socket
import tempfile
import time
import weakref
from collections import deque
from typing import Awaitable, Callable
from urllib.parse import urlsplit

import numpy as np
from websockets.asyncio.server import ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from umsd_live.model.motion.skeleton import JOINTS, OFFSETS, PARENTS
from umsd_live.model.retarget.vrm import viewer_rig

from .base import Counters, OutFrame, Sink, check_bind_host
from .control import MAX_JSON_BYTES, ControlCommand, ControlError, message_bytes, parse_json_command
from .upload import STALL_S, Assembler, UploadBudget, UploadDone, UploadFailed

logging.getLogger("websockets").setLevel(logging.ERROR)  # HTTP file responses log as "rejected"
SNDBUF = 64 * 1024
MAX_WS_FRAME = 64 * 1024  # read and answered with an error above MAX_JSON_BYTES; beyond this: closed
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


def host_name(netloc: str) -> str:
    """'Host' header / URL netloc -> its lower-case name without port or IPv6 brackets."""
    netloc = netloc.strip().lower()
    if netloc.startswith("["):
        return netloc[1:netloc.find("]")] if "]" in netloc else ""
    return netloc.rsplit(":", 1)[0] if netloc.count(":") == 1 else netloc


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


def encode_frame_json(f: OutFrame) -> str:
    """OutFrame -> the viewer's JSON (numbers rounded to keep it small)."""
    return json.dumps({
        "type": "pose", "avatar": f.avatar, "seq": f.seq, "t_src": f.t_src, "t_pub": f.t_pub,
        "lat_ms": round(f.latency_ms, 3), "fps": round(f.fps, 2), "style": f.style,
        "strength": f.strength, "stale": f.stale,
        "rot": np.round(f.rot, 5).reshape(-1).tolist(), "root": np.round(f.root_pos, 3).tolist(),
        "in_rot": np.round(f.in_rot, 5).reshape(-1).tolist(), "in_root": np.round(f.in_root_pos, 3).tolist(),
        "contacts": None if f.contacts is None else [bool(c) for c in f.contacts],
    }, separators=(",", ":"))


def skeleton_json() -> str:
    return json.dumps({"type": "skeleton", "joints": JOINTS, "parents": PARENTS,
                       "offsets": np.round(OFFSETS, 5).reshape(-1).tolist(), "units": "cm",
                       "vrm": viewer_rig()})  # the VRM preview's retarget (VMC's conventions)


class _Client:
    def __init__(self, ws: ServerConnection, uploads: UploadBudget, stall_s: float = STALL_S) -> None:
        self.ws = ws
        self.upload = Assembler(uploads, stall_s=stall_s)  # BVH upload chunks (binary messages)
        self.upload_watch: asyncio.Task | None = None
        self.latest: dict[str, str] = {}  # slot key (avatar or info kind) -> newest message
        self.replies: deque[str] = deque(maxlen=32)  # acks/errors/hello: never overwritten
        self.event = asyncio.Event()
        self.sent = 0
        self.dropped = 0

    def put(self, key: str, text: str) -> None:
        if key in self.latest:
            self.dropped += 1
        self.latest[key] = text
        self.event.set()

    def reply(self, text: str) -> None:
        self.replies.append(text)
        self.event.set()


class WebSocketServer(Sink):
    kind = "websocket"

    def __init__(self, host: str, port: int, static_dir: str,
                 on_control: Callable[[ControlCommand], Awaitable[dict]],
                 hello: Callable[[], dict], bind_all: bool = False, max_clients: int = 32,
                 allowed_hosts: list[str] | tuple = ()) -> None:
        super().__init__()
        self.host, self.port = check_bind_host(host, bind_all, "viewer server"), port
        self.bind_all = bind_all
        names = set(LOOPBACK_NAMES) | {host_name(h) for h in allowed_hosts}
        if host not in ("0.0.0.0", "::", ""):
            names.add(host_name(host))
        if bind_all:
            names |= {socket.gethostname().lower(), socket.getfqdn().lower()}
        self.allowed_hosts = frozenset(n for n in names if n)
        self.static_dir = os.path.realpath(static_dir)
        self.on_control, self.hello = on_control, hello
        self.max_clients = max_clients
        self.clients: set[_Client] = set()
        self.control = Counters()
        self.server = None
        self.http_requests = 0
        self.downloads: Callable[[str], str | None] | None = None  # recording name -> path (runtime/recorder.py)
        self.uploads = UploadBudget()  # bytes of BVH uploads in progress, every client together
        self.upload_dir: str | None = None  # made (mode 0700) at the first finished upload
        self.upload_stall_s = STALL_S  # an upload with no chunk for this long is dropped

    # -- HTTP ---------------------------------------------------------------------------
    def _file_response(self, path: str) -> Response:
        rel = path.lstrip("/") or "index.html"
        full = os.path.realpath(os.path.join(self.static_dir, rel))
        if not full.startswith(self.static_dir + os.sep) or not os.path.isfile(full):
            return self._response(http.HTTPStatus.NOT_FOUND, b"not found\n", "text/plain; charset=utf-8")
        ctype = mimetypes.guess_type(full)[0] or "application/octet-stream"
        if full.endswith((".js", ".mjs")):
            ctype = "text/javascript"
        with open(full, "rb") as fh:
            body = fh.read()
        if ctype.startswith("text/"):
            ctype += "; charset=utf-8"
        return self._response(http.HTTPStatus.OK, body, ctype)

    @staticmethod
    def _response(status: http.HTTPStatus, body: bytes, ctype: str) -> Response:
        headers = Headers([("Content-Type", ctype), ("Content-Length", str(len(body))),
                           ("Cache-Control", "no-cache"), ("Connection", "close"),
                           ("X-Content-Type-Options", "nosniff")])
        return Response(status.value, status.phrase, headers, body)

    def _process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        path = urlsplit(request.path).path
        if path.startswith("/recordings/"):
            self.http_requests += 1
            return self._download(request, path[len("/recordings/"):])
        if path != "/ws":
            self.http_requests += 1
            return self._file_response(path)
        hosts = request.headers.get_all("Host")
        host = hosts[0] if len(hosts) == 1 else ""  # two Host headers: refused, never guessed
        if not self.host_allowed(host):
            self.control.drop("bad_host")
            return self._response(http.HTTPStatus.FORBIDDEN, b"unknown Host refused (see --allow-host)\n",
                                  "text/plain")
        origin = request.headers.get("Origin")
        if origin is not None and urlsplit(origin).netloc.lower() != host.lower():
            self.control.drop("cross_origin")
            return self._response(http.HTTPStatus.FORBIDDEN, b"cross-origin WebSocket refused\n", "text/plain")
        if len(self.clients) >= self.max_clients:
            return self._response(http.HTTPStatus.SERVICE_UNAVAILABLE, b"too many viewers\n", "text/plain")
        return None

    def _download(self, request: Request, name: str) -> Response:
        """A finished viewer recording as an attachment. The name is looked up among the files the
        recorder wrote (never joined to a path), under a Host this server serves."""
        hosts = request.headers.get_all("Host")
        if not self.host_allowed(hosts[0] if len(hosts) == 1 else ""):
            return self._response(http.HTTPStatus.FORBIDDEN, b"unknown Host refused\n", "text/plain")
        path = self.downloads(name) if self.downloads is not None else None
        if path is None:
            return self._response(http.HTTPStatus.NOT_FOUND, b"no such recording\n", "text/plain; charset=utf-8")
        with open(path, "rb") as fh:
            resp = self._response(http.HTTPStatus.OK, fh.read(), "text/plain; charset=utf-8")
        resp.headers["Content-Disposition"] = f'attachment; filename="{os.path.basename(path)}"'
        return resp

    def host_allowed(self, host: str) -> bool:
        """Is `host` (a Host header) a name this server serves? IP literals cannot be rebound by
        DNS, so with --bind-all any of them is fine; names must be loopback or listed."""
        name = host_name(host)
        if not name:
            return False
        return name in self.allowed_hosts or (self.bind_all and _is_ip(name))

    # -- WebSocket ----------------------------------------------------------------------
    async def start(self) -> None:
        self.server = await serve(self._handler, self.host, self.port, process_request=self._process_request,
                                  max_size=MAX_WS_FRAME, max_queue=4, write_limit=2 ** 15,
                                  compression=None, ping_interval=20, ping_timeout=20, close_timeout=1)
        self.port = next(iter(self.server.sockets)).getsockname()[1]

    async def _handler(self, ws: ServerConnection) -> None:
        sock = ws.transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SNDBUF)
        c = _Client(ws, self.uploads, self.upload_stall_s)
        self.clients.add(c)
        c.reply(json.dumps({"type": "hello", **self.hello()}))
        c.reply(skeleton_json())
        sender = asyncio.create_task(self._sender(c))
        try:
            async for message in ws:
                await self._on_message(c, message)
        except ConnectionClosed:
            pass
        finally:
            sent = ws.protocol.close_sent
            if sent is not None and sent.code == 1009:  # we closed it: a frame over MAX_WS_FRAME
                self.control.drop("oversize_frame")
            self.clients.discard(c)
            sender.cancel()
            c.upload.close()
            if c.upload_watch is not None:
                c.upload_watch.cancel()
            self.counters.drop("slow_client", c.dropped)

    async def _on_message(self, c: _Client, message: str | bytes) -> None:
        self.control.received += 1
        if isinstance(message, bytes):
            await self._on_upload_chunk(c, message)
            return
        req_id = None
        try:
            try:
                req_id = json.loads(message).get("id") if message_bytes(message) <= MAX_JSON_BYTES else None
            except Exception:
                req_id = None
            cmd = parse_json_command(message)
        except ControlError as e:
            self.control.drop("oversize" if message_bytes(message) > MAX_JSON_BYTES else "invalid")
            c.reply(json.dumps({"type": "error", "id": req_id if isinstance(req_id, (int, str)) else None,
                                "error": str(e)}))
            return
        res = await self.on_control(cmd)
        if res.get("ok"):
            self.control.frames += 1
        else:
            self.control.drop("rejected")
        c.reply(json.dumps({"type": "ack" if res.get("ok") else "error",
                            "id": req_id if isinstance(req_id, (int, str)) else None, **res}))

    # -- BVH uploads (adapters/upload.py) ------------------------------------------------------
    def _upload_failed(self, c: _Client, ev: UploadFailed) -> None:
        self.control.drop("upload_" + ev.kind)  # logged by the server's drop report, rate-limited
        c.reply(json.dumps({"type": "error", "op": "upload", "upload": ev.upload, "error": ev.reason}))

    async def _on_upload_chunk(self, c: _Client, message: bytes) -> None:
        ev = c.upload.feed(message, time.monotonic())
        if c.upload.active is not None and (c.upload_watch is None or c.upload_watch.done()):
            c.upload_watch = asyncio.create_task(self._watch_upload(c))
        if isinstance(ev, UploadFailed):
            self._upload_failed(c, ev)
        elif isinstance(ev, UploadDone):
            await self._finish_upload(c, ev)

    async def _watch_upload(self, c: _Client) -> None:
        """Drops the client's upload once it stalls (no chunk for upload.STALL_S)."""
        while c.upload.active is not None:
            await asyncio.sleep(min(1.0, self.upload_stall_s / 4))
            ev = c.upload.expire(time.monotonic())
            if ev is not None:
                self._upload_failed(c, ev)

    def _write_upload(self, ev: UploadDone) -> str:
        """(worker thread) the file under a fresh folder of the server's private upload folder."""
        if self.upload_dir is None or not os.path.isdir(self.upload_dir):
            self.upload_dir = tempfile.mkdtemp(prefix="umsd-uploads-")  # mode 0700: this user only
            weakref.finalize(self, shutil.rmtree, self.upload_dir, True)  # at exit too (or aclose, below)
        path = os.path.join(tempfile.mkdtemp(dir=self.upload_dir), ev.name)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "wb") as fh:
            fh.write(ev.data)
        return path

    async def _finish_upload(self, c: _Client, ev: UploadDone) -> None:
        """A whole file: written off the loop, added as a `bvh:` avatar (parsed off the loop by the
        server's add_avatar), then deleted: the replay source holds the motion in memory."""
        path = None
        try:
            path = await asyncio.to_thread(self._write_upload, ev)
            res = await self.on_control(ControlCommand("add_avatar", spec="bvh:" + path, name=ev.avatar))
        except Exception as e:  # noqa: BLE001 - a full disk, a refusal: the reply says why
            res = {"ok": False, "error": f"{type(e).__name__}: {e}"}
        finally:
            if path is not None:
                await asyncio.to_thread(shutil.rmtree, os.path.dirname(path), True)
        out = {"type": "ack" if res.get("ok") else "error", "op": "upload", "upload": ev.upload, "file": ev.name,
               "bytes": len(ev.data)}
        if res.get("ok"):
            self.control.frames += 1
            out["avatar"] = res.get("avatar")
        else:
            self.control.drop("upload_rejected")
            err = " ".join(str(res.get("error", "refused")).split())
            out["error"] = f"{ev.name}: " + (err.replace(path, ev.name) if path else err)
        c.reply(json.dumps(out))

    async def _sender(self, c: _Client) -> None:
        try:
            while True:
                await c.event.wait()
                c.event.clear()
                while c.replies:
                    await c.ws.send(c.replies.popleft())
                pending, c.latest = c.latest, {}
                for text in pending.values():
                    await c.ws.send(text)
                    c.sent += 1
        except (ConnectionClosed, asyncio.CancelledError):
            pass

    # -- Sink -----------------------------------------------------------------------------
    def send(self, frames: list[OutFrame]) -> None:
        if not self.clients or not frames:
            return
        texts = [(f.avatar, encode_frame_json(f)) for f in frames]
        for c in list(self.clients):
            for key, text in texts:
                c.put(key, text)
        self.counters.frames += len(frames)

    def broadcast(self, key: str, payload: dict) -> None:
        """Status/avatar-list updates: latest-only too (key names the slot)."""
        if not self.clients:
            return
        text = json.dumps(payload)
        for c in list(self.clients):
            c.put("#" + key, text)

    def client_stats(self) -> list[dict]:
        return [{"sent": c.sent, "dropped": c.dropped} for c in self.clients]

    async def aclose(self) -> None:
        if self.server is not None:
            self.server.close()  # closes every connection (close_timeout bounds the wait)
            await self.server.wait_closed()
            self.server = None
        if self.upload_dir is not None:
            shutil.rmtree(self.upload_dir, ignore_errors=True)
            self.upload_dir = None

    def close(self) -> None:
        if self.server is not None:
            self.server.close()

    def describe(self) -> str:
        return f"viewer http://{self.host}:{self.port}/  (WebSocket ws://{self.host}:{self.port}/ws)"
