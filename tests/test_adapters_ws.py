"""The viewer's HTTP + WebSocket server on loopback: static files, same-origin check, and a
client that stops reading must not hold the others back."""
from __future__ import annotations

import asyncio
import base64
import json
import os
import socket

import numpy as np
import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from umsd_live.adapters.base import OutFrame, Sink, now
from umsd_live.runtime.live import build_server
from umsd_live.runtime.passthrough import PassThroughStylizer
from umsd_live.runtime.server import LiveConfig


class PublishLog(Sink):
    """Records when each frame was handed to the sinks (the WebSocket sink runs right after)."""

    kind = "log"

    def __init__(self) -> None:
        super().__init__()
        self.events: list[tuple[str, int, float]] = []

    def send(self, frames: list[OutFrame]) -> None:
        t = now()
        self.events.extend((f.avatar, f.seq, t) for f in frames)


def make(n_avatars=1):
    cfg = LiveConfig(inputs=[{"spec": "demo:60", "name": f"d{i}"} for i in range(n_avatars)], zmq_pub=None,
                     vmc_out=None, http_port=0, osc_control_port=None, stats_every_s=0.5)
    server = build_server(cfg, PassThroughStylizer(), log=lambda s: None)
    log = PublishLog()
    server.sinks.append(log)
    return server, log


async def raw_http(port: int, request: bytes) -> bytes:
    r, w = await asyncio.open_connection("127.0.0.1", port)
    w.write(request)
    data = await r.read()
    w.close()
    return data


def test_static_files_and_origin_check():
    async def scenario():
        server, _ = make()
        await server.start()
        task = asyncio.get_running_loop().create_task(server.serve())
        port = server.ws.port
        host = f"127.0.0.1:{port}"
        index = await raw_http(port, f"GET / HTTP/1.1\r\nHost: {host}\r\n\r\n".encode())
        three = await raw_http(port, f"GET /vendor/three.module.js HTTP/1.1\r\nHost: {host}\r\n\r\n".encode())
        escape = await raw_http(port, f"GET /../runtime/server.py HTTP/1.1\r\nHost: {host}\r\n\r\n".encode())
        missing = await raw_http(port, f"GET /nope.js HTTP/1.1\r\nHost: {host}\r\n\r\n".encode())
        with pytest.raises(InvalidStatus) as e:
            async with connect(f"ws://{host}/ws", origin="http://evil.example"):
                pass
        cross = e.value.response.status_code
        async with connect(f"ws://{host}/ws", origin=f"http://{host}") as ws:  # the page's own origin
            first = [json.loads(await ws.recv())["type"] for _ in range(3)]
        server.request_stop()
        await task
        await server.shutdown()
        return index, three, escape, missing, cross, first

    index, three, escape, missing, cross, first = asyncio.run(scenario())
    assert index.startswith(b"HTTP/1.1 200") and b"<canvas" in index and b"importmap" in index
    assert b"cdn" not in index.lower() and b"https://" not in index  # no CDN: everything is served locally
    assert three.startswith(b"HTTP/1.1 200") and b"text/javascript" in three and b"REVISION" in three
    assert escape.startswith(b"HTTP/1.1 404") and missing.startswith(b"HTTP/1.1 404")
    assert cross == 403
    assert first[:2] == ["hello", "skeleton"] and first[2] in ("pose", "avatars")


async def stalled_client(port: int) -> socket.socket:
    """A real WebSocket client that completes the handshake and then never reads again."""
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # small window: it backs up quickly
    s.setblocking(False)
    loop = asyncio.get_running_loop()
    await loop.sock_connect(s, ("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    await loop.sock_sendall(s, (f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                                f"Sec-WebSocket-Version: 13\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += await loop.sock_recv(s, 1)
    assert head.startswith(b"HTTP/1.1 101"), head
    return s


def test_stalled_websocket_client_does_not_delay_others():
    async def scenario():
        server, log = make(n_avatars=3)
        await server.start()
        task = asyncio.get_running_loop().create_task(server.serve())
        port = server.ws.port
        slow = await stalled_client(port)
        received: list[tuple[str, int, float]] = []
        async with connect(f"ws://127.0.0.1:{port}/ws", max_size=2 ** 20) as ws:
            t_end = now() + 3.0
            while now() < t_end:
                try:
                    m = json.loads(await asyncio.wait_for(ws.recv(), 0.5))
                except asyncio.TimeoutError:
                    continue
                if m["type"] == "pose":
                    received.append((m["avatar"], m["seq"], now()))
            stats = sorted(server.ws.client_stats(), key=lambda c: c["dropped"])
        slow.close()
        server.request_stop()
        await task
        await server.shutdown()
        return log.events, received, stats

    events, received, stats = asyncio.run(scenario())
    pub_times = {}
    for a, s, t in events:
        pub_times.setdefault(a, []).append((s, t))
    delays = []
    for a, s, tr in received:
        # frames of the same avatar published after this one but before it reached the client
        delays.append(sum(1 for s2, t2 in pub_times[a] if s2 > s and t2 < tr))
    published = sum(1 for a, s, t in events if t < received[-1][2])
    missed = published - len(received)
    slow_dropped = stats[-1]["dropped"]
    print(json.dumps({"max_delay_frames": max(delays), "frames_received_fast": len(received),
                      "frames_published": published, "fast_missed": missed,
                      "slow_client_dropped": slow_dropped, "fast_client_dropped": stats[0]["dropped"]}))
    assert slow_dropped > 50  # the stalled client really was backed up (its slots overwritten)
    # ...while the fast client kept getting fresh frames of every avatar all along. A server that
    # waited on the stalled client would hold the fast one back for good once the stalled socket's
    # buffers filled (nothing more after the first few hundred ms, or ever-growing delays). The
    # bounds leave room for this test's own receiving loop, which shares the server's event loop
    # and CPU: on a loaded 2-core CI machine it falls 5-7 frames behind for stretches (measured
    # there: p95 5, max 7, 24 % of frames overwritten in the fast client's own slots; with two
    # busy processes beside it here: median 8, max 16).
    t0, t1 = received[0][2], received[-1][2]
    bins = np.linspace(t0, t1, 7)  # six ~0.5 s stretches of the 3 s window
    for lo, hi in zip(bins[:-1], bins[1:]):
        avatars = {a for a, s, t in received if lo <= t <= hi}
        assert len(avatars) == 3, (lo - t0, avatars)  # every avatar arrived in every stretch
    assert max(delays) <= 30, sorted(delays)[-10:]  # never more than 0.5 s behind
    assert missed <= 0.5 * published
