"""VMC/OSC drivers: the UDP sender to a Marionette, the receiver for mocap apps, OSC control.

The receivers are a plain asyncio datagram protocol around the bounded parser in
adapters/vmc_codec.py (`parse_packet`; python-osc's parser loops for good on a bundle element
of size -4). One bad datagram is dropped whole and counted by its reason; the receiver never
logs per datagram (the server reports the counters, rate-limited). asyncio reads whole
datagrams; anything over `max_datagram` is dropped as "oversize".

Canonical <-> VRM/Unity conversion is model/retarget/vrm.py (the VRM T-pose rest with
identity local rotations, Unity's left-handed coordinates); this file only moves bytes.
"""
from __future__ import annotations

import asyncio
import ipaddress
import math
import socket
from typing import Awaitable, Callable

import numpy as np

from umsd_live.model.motion.frames import PoseFrames

from .base import Counters, OutFrame, QueueSource, Sink, check_bind_host, now
from .control import ControlCommand, ControlError, command_from_osc
from .vmc_codec import MAX_OSC_DATAGRAM, OscError, VmcAssembler, encode_vmc_frame, parse_packet


def _vrm():
    """model.retarget.vrm (issue 6), imported when first needed so the rest runs without it."""
    try:
        from umsd_live.model.retarget import vrm
    except ImportError as e:
        raise RuntimeError("VMC needs model/retarget/vrm.py (canonical <-> VRM T-pose retargeting), "
                           f"which is not installed: {e}") from None
    return vrm


class OscPacketProtocol(asyncio.DatagramProtocol):
    """UDP datagrams -> `on_message(address, args)` per message, then `on_packet_end()`.

    Malformed datagrams are counted in `counters.reasons` (oversize, alignment, truncated,
    bad_size, depth, too_many, type_tag, trailing, address, bad_string) and go no further."""

    def __init__(self, on_message: Callable[[str, tuple], None], on_packet_end: Callable[[], None] | None = None,
                 counters: Counters | None = None, max_datagram: int = MAX_OSC_DATAGRAM) -> None:
        self.on_message, self.on_packet_end = on_message, on_packet_end
        self.counters = counters or Counters()
        self.max_datagram = max_datagram

    def datagram_received(self, data: bytes, addr) -> None:
        self.counters.received += 1
        try:
            msgs = parse_packet(data, self.max_datagram)
        except OscError as e:
            self.counters.drop(e.reason)
            return
        for m in msgs:
            try:
                self.on_message(m.address, m.args)
            except Exception:  # a handler bug must not kill the receiver; count it
                self.counters.drop("handler_error")
        if self.on_packet_end is not None:
            self.on_packet_end()

    def error_received(self, exc: Exception) -> None:  # ICMP errors on a UDP socket: not fatal
        self.counters.drop("socket_error")


async def _serve_udp(host: str, port: int, protocol: OscPacketProtocol):
    transport, _ = await asyncio.get_running_loop().create_datagram_endpoint(lambda: protocol,
                                                                             local_addr=(host, port))
    sock = transport.get_extra_info("socket")
    if sock is not None:  # room for bursts (a mocap app sends ~2-4 datagrams per frame); capped by the OS
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    return transport


class VmcReceiverSource(QueueSource):
    """Pose frames from a VMC Performer (mocap app / tracker) sending Unity bone names.

    Work per datagram is bounded: of the frames one datagram completes (a real sender
    completes at most one; a datagram of 256 repeated Hips bones completes 255), only the
    newest is retargeted, the others are counted ("superseded"); and the sender's rest offsets
    (its skeleton, whose retarget rig costs ~100 ms to build) are taken up at most once per
    REST_EVERY_S, so bone positions that change every frame cannot force a rebuild per frame.
    """

    kind = "vmc"
    REST_EVERY_S = 1.0

    def __init__(self, host: str = "127.0.0.1", port: int = 39539, bind_all: bool = False) -> None:
        super().__init__()
        self.host, self.port = check_bind_host(host, bind_all, "VMC receiver"), port
        self.assembler = VmcAssembler(self.counters)
        self.protocol = OscPacketProtocol(self._on_message, self._on_packet_end, counters=self.counters)
        self.vrm = _vrm()
        self.rest = np.asarray(self.vrm.vrm_rest_offsets(), np.float32)
        self.transport = None
        self._pending = None  # the newest frame the current datagram completed
        self._rest_used: np.ndarray | None = None  # the rest offsets the retargeter uses now
        self._rest_at = -math.inf

    async def start(self) -> None:
        self.transport = await _serve_udp(self.host, self.port, self.protocol)
        self.port = self.transport.get_extra_info("sockname")[1]

    def _on_message(self, address: str, args: tuple) -> None:
        f = self.assembler.feed(address, args)
        if f is not None:
            if self._pending is not None:
                self.counters.drop("superseded")
            self._pending = f

    def _rest_of(self, f) -> np.ndarray:
        # VMC bone positions are the sender's rest offsets: they tell the retargeter its T-pose
        # bone directions and leg length; bones it never sent keep the reference VRM's
        rest = self.rest.copy()
        known = f.known.copy()
        known[0] = False  # Hips' local position is its current height, not a rest offset
        rest[known] = f.bone_pos[known]
        if self._rest_used is None or not np.array_equal(rest, self._rest_used):
            t = now()
            if t - self._rest_at < self.REST_EVERY_S:
                self.counters.ignore("rest_change_deferred")
                return self._rest_used
            self._rest_used, self._rest_at = rest, t
        return self._rest_used

    def _on_packet_end(self) -> None:
        f, self._pending = self._pending, None
        if f is None:
            return
        hips_p, hips_q = f.hips_world()
        rot = f.bone_rot.copy()
        rot[0] = hips_q
        pose = self.vrm.VrmPose(rot=rot[None].astype(np.float32), root_pos=hips_p[None].astype(np.float32),
                                rest_offsets=self._rest_of(f).astype(np.float32))
        crot, croot = self.vrm.vrm_to_canonical(pose)
        crot, croot = np.asarray(crot, np.float32), np.asarray(croot, np.float32)
        if not (np.isfinite(crot).all() and np.isfinite(croot).all()):
            self.counters.drop("nan")
            return
        self.push(PoseFrames(np.array([now()]), crot.reshape(1, -1, 4), croot.reshape(1, 3)))

    def stop(self) -> None:
        if self.transport is not None:
            self.transport.close()
            self.transport = None
        self._close_queue()

    def describe(self) -> str:
        return f"VMC receiver udp://{self.host}:{self.port}"


class OscControlServer:
    """Control commands over OSC (see adapters/control.py for the addresses)."""

    def __init__(self, host: str, port: int, on_command: Callable[[ControlCommand], Awaitable[dict]],
                 bind_all: bool = False) -> None:
        self.host, self.port = check_bind_host(host, bind_all, "OSC control"), port
        self.on_command = on_command
        self.counters = Counters()
        self.protocol = OscPacketProtocol(self._on_message, counters=self.counters)
        self.transport = None
        self.last_error = ""
        self._tasks: set[asyncio.Task] = set()

    async def start(self) -> None:
        self.transport = await _serve_udp(self.host, self.port, self.protocol)
        self.port = self.transport.get_extra_info("sockname")[1]

    def _on_message(self, address: str, args: tuple) -> None:
        try:
            cmd = command_from_osc(address, list(args))
        except ControlError as e:
            self.counters.drop("invalid")
            self.last_error = str(e)
            return
        task = asyncio.get_running_loop().create_task(self._run(cmd))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _run(self, cmd: ControlCommand) -> None:
        res = await self.on_command(cmd)
        if res.get("ok"):
            self.counters.frames += 1
        else:
            self.counters.drop("rejected")
            self.last_error = res.get("error", "")

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
            self.transport = None
        for t in list(self._tasks):
            t.cancel()

    def describe(self) -> str:
        return f"OSC control udp://{self.host}:{self.port} (/umsd/style, /umsd/strength, /umsd/blend, /umsd/avatar/*)"


class VmcSenderSink(Sink):
    """Drives one avatar of a VMC Marionette (VSeeFace, Warudo, VNyan, VirtualMotionCapture).

    Per tick the newest frame of the chosen avatar is retargeted to the VRM T-pose rest and
    sent (Marionettes apply the latest pose; older frames of the same tick add nothing).
    Root/Pos carries the ground-plane travel; the Hips bone carries height and rotation.
    """

    kind = "vmc"

    def __init__(self, host: str = "127.0.0.1", port: int = 39539, avatar: str | None = None,
                 bundle: bool = True, t0: float | None = None) -> None:
        super().__init__()
        self.host, self.port, self.avatar, self.bundle = host, port, avatar, bundle
        self.vrm = _vrm()
        self.rest = np.asarray(self.vrm.vrm_rest_offsets(), np.float64)  # (J, 3) m
        self.sock: socket.socket | None = None
        self.t0 = now() if t0 is None else t0
        self.datagrams = 0

    async def start(self) -> None:
        info = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)[0]
        self.sock = socket.socket(info[0], socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self._addr = info[4]
        self._connected = False
        if ipaddress.ip_address(self._addr[0]).is_loopback:
            # a loopback Marionette: the socket lives on loopback too (unbound, the first sendto
            # bound it to 0.0.0.0, every interface)
            self.sock.bind(("::1", 0) if info[0] == socket.AF_INET6 else ("127.0.0.1", 0))
        else:  # another machine: connected, so the kernel picks the route's own address
            try:
                self.sock.connect(self._addr)
                self._connected = True
            except OSError:  # no route yet (network down at start): send unconnected, counted as "udp"
                pass

    def send(self, frames: list[OutFrame]) -> None:
        if self.sock is None:
            return
        if self.avatar is None and frames:
            self.avatar = frames[0].avatar
        mine = [f for f in frames if f.avatar == self.avatar]
        if not mine:
            return
        f = mine[-1]
        pose = self.vrm.canonical_to_vrm(f.rot[None].astype(np.float32), f.root_pos[None].astype(np.float32))
        rot = np.asarray(pose.rot, np.float64)[0]  # (J, 4) xyzw Unity local
        hips = np.asarray(pose.root_pos, np.float64)[0]  # (3,) m Unity
        if not (np.isfinite(rot).all() and np.isfinite(hips).all()):  # never a non-finite float on the wire
            self.counters.drop("nonfinite")
            return
        bone_pos = self.rest.copy()
        bone_pos[0] = (0.0, hips[1], 0.0)
        root_pos = (hips[0], 0.0, hips[2])
        for dg in encode_vmc_frame(f.t - self.t0, root_pos, (0.0, 0.0, 0.0, 1.0), bone_pos, rot, self.bundle):
            try:
                if self._connected:
                    self.sock.send(dg)
                else:
                    self.sock.sendto(dg, self._addr)
                self.datagrams += 1
            except ConnectionRefusedError:  # a connected socket hears the receiver is not there (yet)
                self.counters.drop("no_receiver")
            except (BlockingIOError, OSError):
                self.counters.drop("udp")
        self.counters.frames += 1

    def avatar_removed(self, avatar: str) -> None:
        if avatar == self.avatar:
            self.avatar = None

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def describe(self) -> str:
        return f"VMC/OSC udp://{self.host}:{self.port} ({'bundles' if self.bundle else 'one message per datagram'}" \
               f", avatar {self.avatar or 'first'})"
