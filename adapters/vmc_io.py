"""VMC/OSC drivers: the UDP sender to a Marionette, the receiver for mocap apps, OSC control.

Thin drivers around the sans-I/O codec in adapters/vmc_codec.py: the sender hands each frame
to `encode_canonical_frame` and sends the datagrams; the receiver hands each datagram to a
`VmcDecoder` and queues the canonical frame it returns; OSC control parses with the same
bounded `parse_packet` (python-osc's parser loops for good on a bundle element of size -4).
One bad datagram is dropped whole and counted by its reason; the receivers never log per
datagram (the server reports the counters, rate-limited). asyncio reads whole datagrams;
anything over `max_datagram` is dropped as "oversize". This file only moves bytes.
"""
from __future__ import annotations

import asyncio
import ipaddress
import socket
from typing import Awaitable, Callable

from .base import Counters, OutFrame, QueueSource, Sink, check_bind_host, now
from .control import ControlCommand, ControlError, command_from_osc
from .vmc_codec import (MAX_OSC_DATAGRAM, OscError, VmcDecoder, VmcError, encode_canonical_frame, load_vrm,
                        parse_packet)


class _DatagramProtocol(asyncio.DatagramProtocol):
    """UDP datagrams -> `on_datagram(bytes)`; ICMP errors on a UDP socket are counted, never fatal."""

    def __init__(self, on_datagram: Callable[[bytes], None], counters: Counters) -> None:
        self.on_datagram, self.counters = on_datagram, counters

    def datagram_received(self, data: bytes, addr) -> None:
        self.on_datagram(data)

    def error_received(self, exc: Exception) -> None:
        self.counters.drop("socket_error")


class OscPacketProtocol(_DatagramProtocol):
    """UDP datagrams -> `on_message(address, args)` per message.

    Malformed datagrams are counted in `counters.reasons` (oversize, alignment, truncated,
    bad_size, depth, too_many, type_tag, trailing, address, bad_string) and go no further."""

    def __init__(self, on_message: Callable[[str, tuple], None], counters: Counters | None = None,
                 max_datagram: int = MAX_OSC_DATAGRAM) -> None:
        super().__init__(self._datagram, counters or Counters())
        self.on_message, self.max_datagram = on_message, max_datagram

    def _datagram(self, data: bytes) -> None:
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


async def _serve_udp(host: str, port: int, protocol: asyncio.DatagramProtocol):
    transport, _ = await asyncio.get_running_loop().create_datagram_endpoint(lambda: protocol,
                                                                             local_addr=(host, port))
    sock = transport.get_extra_info("socket")
    if sock is not None:  # room for bursts (a mocap app sends ~2-4 datagrams per frame); capped by the OS
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    return transport


class VmcReceiverSource(QueueSource):
    """Pose frames from a VMC Performer (mocap app / tracker) sending Unity bone names.

    Each datagram goes to a VmcDecoder (adapters/vmc_codec.py), stamped with its arrival on the
    runtime clock; the decoder bounds the work per datagram (only the newest frame it completes
    is retargeted; the sender's rest offsets are taken up at most once per REST_EVERY_S).
    """

    kind = "vmc"

    def __init__(self, host: str = "127.0.0.1", port: int = 39539, bind_all: bool = False) -> None:
        super().__init__()
        self.host, self.port = check_bind_host(host, bind_all, "VMC receiver"), port
        self.decoder = VmcDecoder(self.counters)
        self.protocol = _DatagramProtocol(self._on_datagram, self.counters)
        self.transport = None

    async def start(self) -> None:
        self.transport = await _serve_udp(self.host, self.port, self.protocol)
        self.port = self.transport.get_extra_info("sockname")[1]

    def _on_datagram(self, data: bytes) -> None:
        frames = self.decoder.receive_datagram(data, now())
        if frames is not None:
            self.push(frames)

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
        self.rest = load_vrm().vrm_rest_offsets()  # (J, 3) m, Unity: the bone positions sent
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
        try:
            dgs = encode_canonical_frame(f.t - self.t0, f.rot, f.root_pos, self.rest, self.bundle)
        except VmcError as e:  # never a non-finite float on the wire
            self.counters.drop(e.reason)
            return
        for dg in dgs:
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
