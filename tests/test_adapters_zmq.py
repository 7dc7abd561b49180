"""The ZeroMQ PUB sink over a real loopback socket: a burst of frames from one slow tick reaches
a healthy subscriber whole and in order (a send HWM smaller than the burst dropped its newest
frames silently: PUB semantics), and a subscriber that stops reading costs the server nothing."""
import asyncio
import time

import numpy as np
import zmq

from umsd_live.adapters.base import OutFrame
from umsd_live.adapters.pose_schema import decode_pose
from umsd_live.adapters.zmq_io import ZmqPubSink
from umsd_live.model.motion.skeleton import NUM_JOINTS


def frames(avatar: str, seqs) -> list[OutFrame]:
    rot = np.tile(np.array([1.0, 0.0, 0.0, 0.0], np.float32), (NUM_JOINTS, 1))
    root = np.array([0.0, 90.0, 0.0], np.float32)
    return [OutFrame(avatar, s, s / 60.0, 0.0, 0.0, 60.0, "old", 1.0, False, rot, root, rot, root) for s in seqs]


def started_sink() -> ZmqPubSink:
    sink = ZmqPubSink("tcp://127.0.0.1:*")
    asyncio.run(sink.start())
    return sink


def subscriber(ctx: zmq.Context, sink: ZmqPubSink) -> zmq.Socket:
    s = ctx.socket(zmq.SUB)
    s.setsockopt(zmq.LINGER, 0)
    s.setsockopt(zmq.SUBSCRIBE, b"pose.v1.")
    s.connect(sink.endpoint)
    deadline = time.monotonic() + 5.0
    while sink.subscriptions == 0:  # the XPUB sees the subscription: no slow-joiner loss below
        assert time.monotonic() < deadline, "no subscription arrived"
        sink._poll_subscriptions()
        time.sleep(0.01)
    return s


def test_a_burst_from_one_slow_tick_reaches_a_reading_subscriber_whole():
    sink = started_sink()
    ctx = zmq.Context()
    s = subscriber(ctx, sink)
    try:
        # a 2.5 s stall of 2 avatars at 60 fps, published in one tick: 300 pose messages
        sink.send([f for k in range(150) for f in frames("a0", [k]) + frames("a1", [k])])
        got: dict[str, list[int]] = {}
        while s.poll(1000):
            parts = s.recv_multipart()
            got.setdefault(parts[0].decode().rsplit(".", 1)[-1], []).append(decode_pose(parts).seq)
        assert got == {"a0": list(range(150)), "a1": list(range(150))}, {k: len(v) for k, v in got.items()}
        assert sink.counters.dropped == 0
    finally:
        s.close()
        sink.close()
        ctx.term()


def test_a_subscriber_that_stops_reading_never_blocks_the_server():
    sink = started_sink()
    ctx = zmq.Context()
    s = subscriber(ctx, sink)
    s.setsockopt(zmq.RCVHWM, 16)
    try:
        for k in range(200):  # 200 ticks of 100 frames, nobody reading: ZeroMQ drops, send returns
            sink.send(frames("a0", range(100 * k, 100 * k + 100)))
        assert sink.counters.frames == 20000
        # the subscriber is bounded: far fewer than were sent are queued for it
        n = 0
        while s.poll(200):
            s.recv_multipart()
            n += 1
        assert 0 < n < 20000, n
    finally:
        s.close()
        sink.close()
        ctx.term()
