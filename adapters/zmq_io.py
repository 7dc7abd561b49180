"""ZeroMQ drivers: the PUB sink engines subscribe to, and a SUB source of the same schema.

The sink is an XPUB (wire-compatible with PUB for subscribers) so that it sees each new
subscription and answers it with the skeleton messages at once: a late subscriber gets the
skeleton immediately instead of waiting for the periodic resend. Sends never block: a
subscriber that stops reading loses frames inside ZeroMQ once its queue holds SEND_HWM
messages (PUB semantics: silently, the newest first), and we count `zmq.Again` when the whole
socket is full. LINGER 0 so closing never waits on peers.
"""
from __future__ import annotations

import asyncio
import re

import zmq
import zmq.asyncio

from umsd_live.model.motion.frames import PoseFrames

from .base import Budget, OutFrame, Sink, Source, SourceClosed, check_bind_host, now
from .pose_schema import (MAX_MESSAGE_BYTES, SKELETON_PREFIX, SchemaError, decode_pose, encode_pose,
                          encode_skeleton)

MAX_RECV_BYTES = 1 << 20  # per message, enforced inside ZeroMQ (decode_pose's own limit is 16 KiB)


def check_bind_endpoint(endpoint: str, bind_all: bool) -> str:
    """Refuse to bind beyond loopback unless the user asked for it (--bind-all)."""
    m = re.match(r"^(tcp)://(\[[^\]]+\]|[^:/]+):(\d+|\*)$", endpoint)
    if endpoint.startswith(("ipc://", "inproc://")):
        return endpoint
    if not m:
        raise ValueError(f"ZeroMQ endpoint {endpoint!r}: expected tcp://HOST:PORT (or ipc://PATH)")
    check_bind_host(m.group(2), bind_all, "ZeroMQ endpoint")
    return endpoint


class _OwnedSocket:
    """One ZeroMQ socket and, when this object created it, its context (closed together)."""

    sock = None
    ctx = None
    _own_ctx = False

    def _close_socket(self) -> None:
        if self.sock is not None:
            self.sock.close(linger=0)  # LINGER 0: never block shutdown on unsent frames
            self.sock = None
        if self._own_ctx:
            self.ctx.term()
            self._own_ctx = False


# Per-subscriber send queue, in messages. One tick publishes every frame that waited for it:
# after a slow tick (a VM stall, a late worker) that is a burst of avatars x fps x stall, and
# ZeroMQ drops what does not fit, the newest frames first, even for a subscriber that reads at
# once (it was 32: a 300-frame burst reached a reading subscriber as 64 frames, the others lost
# without a trace; tests/test_adapters_zmq.py). 4096 takes a 2 s stall of 32 avatars at 60 fps
# and bounds a subscriber that stops reading to about 2 MB (pose messages are ~500 bytes).
SEND_HWM = 4096

# The SUB's budget (ZmqSubSource): messages held by ZeroMQ, parsed per second and at once, the
# tokens an empty bucket waits for, and how many parses run between yields to the loop. 1000/s
# is the fastest source rate the server takes (MAX_SOURCE_FPS); the fuzz suite's 660 messages
# a second stay under it.
RECV_HWM = 64
PARSE_RATE_HZ = 1000.0
PARSE_BURST = 128
PACE_CHUNK = 32
PARSE_YIELD = 16


class ZmqPubSink(_OwnedSocket, Sink):
    kind = "zmq"

    def __init__(self, endpoint: str, bind_all: bool = False, hwm: int = SEND_HWM, skeleton_every_s: float = 2.0,
                 ctx: zmq.Context | None = None) -> None:
        super().__init__()
        self.endpoint = check_bind_endpoint(endpoint, bind_all)
        self._own_ctx = ctx is None
        self.ctx = ctx or zmq.Context()
        self.sock: zmq.Socket | None = None
        self.hwm = hwm
        self.skeleton_every_s = skeleton_every_s
        self._avatars: dict[str, float] = {}  # avatar -> last skeleton send (runtime clock)
        self.subscriptions = 0

    async def start(self) -> None:
        s = self.ctx.socket(zmq.XPUB)
        s.setsockopt(zmq.LINGER, 0)
        s.setsockopt(zmq.SNDHWM, self.hwm)
        s.setsockopt(zmq.XPUB_VERBOSE, 1)  # report repeated subscriptions too (a second late joiner)
        if self.endpoint.startswith("tcp://["):  # an IPv6 literal: ZeroMQ says "No such device" without this
            s.setsockopt(zmq.IPV6, 1)
        try:
            s.bind(self.endpoint)
        except zmq.ZMQError as e:
            s.close(linger=0)
            raise OSError(f"ZeroMQ PUB {self.endpoint}: {e}") from None
        self.sock = s
        self.endpoint = s.getsockopt_string(zmq.LAST_ENDPOINT)  # resolves tcp://...:* to the port

    def _poll_subscriptions(self) -> bool:
        """Drain subscription events; True when someone subscribed to skeletons (or everything)."""
        want = False
        while True:
            try:
                ev = self.sock.recv(zmq.NOBLOCK)
            except zmq.Again:
                return want
            if ev[:1] == b"\x01":
                self.subscriptions += 1
                topic = ev[1:]
                if SKELETON_PREFIX.startswith(topic) or topic.startswith(SKELETON_PREFIX):
                    want = True

    def _send(self, parts: list[bytes]) -> None:
        try:
            self.sock.send_multipart(parts, zmq.NOBLOCK)
        except zmq.Again:
            self.counters.drop("hwm")

    def send(self, frames: list[OutFrame]) -> None:
        if self.sock is None:
            return
        t = now()
        resend_all = self._poll_subscriptions()
        for f in frames:
            last = self._avatars.get(f.avatar)
            if resend_all or last is None or t - last >= self.skeleton_every_s:
                self._avatars[f.avatar] = t
                self._send(encode_skeleton(f.avatar))
        for f in frames:
            self._send(encode_pose(f.avatar, f.seq, f.t_src, f.t_pub, f.fps, f.style, f.strength, f.stale,
                                   f.rot, f.root_pos, f.contacts))
            self.counters.frames += 1

    def avatar_removed(self, avatar: str) -> None:
        self._avatars.pop(avatar, None)

    def close(self) -> None:
        self._close_socket()

    def describe(self) -> str:
        return f"ZeroMQ PUB {self.endpoint} (topics pose.v1.<avatar>, skeleton.v1.<avatar>)"


class ZmqSubSource(_OwnedSocket, Source):
    """Frames of the project's pose schema from a ZeroMQ PUB (an engine or another tool).

    `endpoint` is connected to (the publisher binds). One avatar per source: `avatar` picks
    one; without it the first avatar seen is followed and others are counted as "foreign".
    Each frame is stamped with its arrival time on the runtime clock.

    Memory guard: ZeroMQ refuses a message over MAX_RECV_BYTES by dropping the connection,
    and a SUB that connected does not reconnect after that by itself (one 1 MiB message cut
    the input off for good, silently). A monitor task sees the disconnect, counts it
    ("disconnect": the oversized message, or a publisher that went away) and connects again.

    Budget (issue 19, 6: 300k garbage messages in 4.4 s left another avatar at 0 frames, since
    this reader drained the socket for as long as it had messages): at most `rate` messages per
    second are parsed (`burst` at once; a `Budget`), the newest first. Per wake-up it takes what
    its ZeroMQ queue holds (at most RECV_HWM messages; the rest waits in TCP and the publisher's
    queue, and a PUB drops at its own send HWM, unseen here), parses the newest it has tokens
    for and counts the older ones as dropped ("budget"); with the bucket empty it sleeps until
    PACE_CHUNK tokens are back. A flood then costs this loop at most ~RECV_HWM receives per
    PACE_CHUNK / rate seconds plus `rate` parses per second (measured ~30 us a receive, ~60 us
    a parse: ~12 % of a core), in slices of PARSE_YIELD parses.
    """

    kind = "zmq"

    def __init__(self, endpoint: str, avatar: str | None = None, max_bytes: int = MAX_MESSAGE_BYTES,
                 ctx: zmq.asyncio.Context | None = None, rate: float = PARSE_RATE_HZ, burst: int = PARSE_BURST) -> None:
        super().__init__()
        self.endpoint = endpoint
        self.avatar = avatar
        self.max_bytes = max_bytes
        self._own_ctx = ctx is None
        self.ctx = ctx or zmq.asyncio.Context()
        self.sock = None
        self._stopped = False
        self.last_error = ""
        self.reconnects = 0
        self._monitor = None
        self._watch_task = None
        self.budget = Budget(rate, burst)

    async def start(self) -> None:
        s = self.ctx.socket(zmq.SUB)
        s.setsockopt(zmq.LINGER, 0)
        s.setsockopt(zmq.RCVHWM, RECV_HWM)
        s.setsockopt(zmq.MAXMSGSIZE, MAX_RECV_BYTES)  # memory guard (see the class docstring)
        if self.endpoint.startswith("tcp://["):
            s.setsockopt(zmq.IPV6, 1)
        s.setsockopt(zmq.SUBSCRIBE, b"pose.")  # other versions too, so they are counted, not invisible
        self._monitor = s.get_monitor_socket(zmq.EVENT_DISCONNECTED)
        s.connect(self.endpoint)
        self.sock = s
        self._watch_task = asyncio.get_running_loop().create_task(self._watch())

    async def _watch(self) -> None:
        """Reconnect after ZeroMQ dropped the connection (an oversized message, a peer gone)."""
        try:
            while self.sock is not None and not self._stopped:
                await self._monitor.recv_multipart()  # [event id + value, endpoint]
                if self.sock is None or self._stopped:
                    return
                self.counters.drop("disconnect")
                self.last_error = f"connection to {self.endpoint} dropped (a message over {MAX_RECV_BYTES} " \
                                  f"bytes, or the publisher went away); reconnecting"
                try:
                    self.sock.disconnect(self.endpoint)
                except zmq.ZMQError:
                    pass
                self.sock.connect(self.endpoint)
                self.reconnects += 1
        except (zmq.ZMQError, asyncio.CancelledError):
            return

    def _accept(self, parts: list[bytes]):
        self.counters.received += 1
        try:
            msg = decode_pose(parts, self.max_bytes)
        except SchemaError as e:
            self.counters.drop(e.reason)
            self.last_error = str(e)
            return None
        if self.avatar is None:
            self.avatar = msg.avatar
        elif msg.avatar != self.avatar:
            self.counters.drop("foreign")
            return None
        self.fps_hint = msg.fps
        return msg

    async def recv(self) -> PoseFrames:
        import numpy as np

        while True:
            if self._stopped or self.sock is None:
                raise SourceClosed(self.describe())
            if self.budget.wait_s(1) > 0:  # over budget: wait for a chunk, not for every token
                await asyncio.sleep(self.budget.wait_s(PACE_CHUNK))
                continue
            try:
                raw = [await self.sock.recv_multipart()]
                # what else is already waiting (at most RECV_HWM: ZeroMQ holds no more), newest last
                while len(raw) < RECV_HWM and self.sock is not None:
                    try:
                        raw.append(self.sock.recv_multipart(zmq.NOBLOCK).result())
                    except zmq.Again:
                        break
            except (zmq.ZMQError, AttributeError):
                raise SourceClosed(self.describe()) from None
            t = now()
            k = max(1, self.budget.take(len(raw)))
            if k < len(raw):  # newest wins: the older messages beyond the budget are not parsed
                self.counters.received += len(raw) - k
                self.counters.drop("budget", len(raw) - k)
            msgs = []
            for i, parts in enumerate(raw[len(raw) - k:]):
                m = self._accept(parts)
                if m is not None:
                    msgs.append(m)
                if i % PARSE_YIELD == PARSE_YIELD - 1:  # a long batch lets the other tasks in between
                    await asyncio.sleep(0)
            if not msgs:
                continue
            self.counters.frames += len(msgs)
            # frames that arrived together are spread back by the sender's frame interval so the
            # timeline stays increasing (the stylizer resamples jittery timestamps anyway)
            dt = 1.0 / max(msgs[-1].fps, 1.0)
            ts = t - dt * np.arange(len(msgs) - 1, -1, -1)
            return PoseFrames(ts, np.stack([m.rot for m in msgs]), np.stack([m.root_pos for m in msgs]))

    def stop(self) -> None:
        self._stopped = True
        if self._watch_task is not None:
            self._watch_task.cancel()
            self._watch_task = None
        if self._monitor is not None and self.sock is not None:
            try:
                self.sock.disable_monitor()
            except zmq.ZMQError:
                pass
            self._monitor.close(linger=0)
            self._monitor = None
        self._close_socket()

    def describe(self) -> str:
        return f"zmq SUB {self.endpoint}" + (f" avatar {self.avatar}" if self.avatar else "")
