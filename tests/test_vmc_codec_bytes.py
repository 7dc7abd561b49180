"""The VMC codec as canonical frame <-> datagrams, without sockets (STYLE.md 7: bytes in, bytes out).

The datagrams fed in are packed here by hand with struct (OSC 1.0: NUL-padded strings, big-endian
float32, `#bundle` elements prefixed by their int32 size), not by the codec's own encoder, so
the decoder is checked against the wire format itself.
"""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from umsd_live.adapters.demo import DemoWalk
from umsd_live.adapters.vmc_codec import (VmcDecoder, VmcError, encode_canonical_frame, from_wire, load_vrm,
                                          parse_packet, to_wire)
from umsd_live.model.motion import quat_np as qn
from umsd_live.model.motion.skeleton import NUM_JOINTS, UNITY_NAMES

from floats import assert_same_bits

vrm = load_vrm()
REST = vrm.vrm_rest_offsets()  # (J, 3) m, Unity


def _s(text: str) -> bytes:
    b = text.encode() + b"\0"
    return b + b"\0" * (-len(b) % 4)


def _msg(address: str, *args) -> bytes:
    tags = "," + "".join("s" if isinstance(a, str) else "f" for a in args)
    body = b"".join(_s(a) if isinstance(a, str) else struct.pack(">f", a) for a in args)
    return _s(address) + _s(tags) + body


def _bundle(*msgs: bytes) -> bytes:
    return b"#bundle\0" + struct.pack(">Q", 1) + b"".join(struct.pack(">i", len(m)) + m for m in msgs)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (rad) between rotations (..., 4), either sign: 2 atan2(|v|, |w|) of conj(a) b, in
    float64 (arccos of a float32 dot product cannot resolve less than ~5e-4 rad)."""
    d = qn.mul(qn.conj(np.asarray(a, np.float64)), np.asarray(b, np.float64))
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))


def test_bytes_in_frame_out():
    """A T-posed avatar, its root 1 m right / 2 m ahead and turned 90 deg about Unity's Y, by hand."""
    s = math.sqrt(0.5)
    root_q = (0.0, s, 0.0, s)  # wire order (x, y, z, w)
    bones = [_msg("/VMC/Ext/Bone/Pos", name, *map(float, REST[j]), 0.0, 0.0, 0.0, 1.0)
             for j, name in enumerate(UNITY_NAMES)]
    first = _bundle(_msg("/VMC/Ext/Root/Pos", "root", 1.0, 0.0, 2.0, *root_q), *bones[:11])
    second = _bundle(*bones[11:], _msg("/VMC/Ext/T", 7.25))
    assert len(first) <= 1500 and len(second) <= 1500
    dec = VmcDecoder()
    assert dec.receive_datagram(first, t=100.0) is None  # no /VMC/Ext/T yet: the frame is not complete
    fr = dec.receive_datagram(second, t=100.5)
    assert fr is not None and len(fr) == 1 and fr.t[0] == 100.5  # stamped with the arrival time given
    # what the frame must be: Hips world = root o Hips local (a yaw leaves the Hips height alone),
    # retargeted from the VRM T-pose by model/retarget/vrm.py
    hips = np.array([1.0, REST[0, 1], 2.0], np.float32)
    rot = np.tile(np.array([0, 0, 0, 1], np.float32), (NUM_JOINTS, 1))
    rot[0] = root_q
    want_rot, want_root = vrm.vrm_to_canonical(vrm.VrmPose(from_wire(rot)[None], hips[None], REST))
    assert float(_angle(fr.rot[0], want_rot[0]).max()) < 1e-5
    np.testing.assert_allclose(fr.root_pos[0], want_root[0], atol=1e-4)  # cm
    assert fr.rot.dtype == np.float32 and fr.root_pos.dtype == np.float32
    assert dec.counters.received == 2 and dec.counters.frames == 1 and dec.counters.dropped == 0


def test_frame_in_bytes_out():
    rot, root = DemoWalk().pose(0.4)  # (J, 4) canonical local (w, x, y, z), (3,) cm
    dgs = encode_canonical_frame(3.5, rot, root)
    assert len(dgs) == 2 and all(len(d) <= 1500 for d in dgs)
    msgs = [m for d in dgs for m in parse_packet(d)]
    assert [m.address for m in msgs] == (["/VMC/Ext/Root/Pos"] + ["/VMC/Ext/Bone/Pos"] * NUM_JOINTS
                                         + ["/VMC/Ext/OK", "/VMC/Ext/T"])
    assert msgs[-1].args == (3.5,) and msgs[-2].args == (1,) and msgs[-2].types == "i"
    assert all(m.types == "s" + "f" * 7 for m in msgs[:-2])  # every number float32
    bones = msgs[1:1 + NUM_JOINTS]
    assert [m.args[0] for m in bones] == list(UNITY_NAMES)
    want = vrm.canonical_to_vrm(rot[None], root[None])  # Unity local rotations (w, x, y, z); Hips (m)
    hips = np.asarray(want.root_pos[0], np.float64)
    np.testing.assert_allclose(msgs[0].args[1:4], (hips[0], 0.0, hips[2]), atol=1e-6)  # ground-plane travel
    np.testing.assert_allclose(msgs[0].args[4:8], (0.0, 0.0, 0.0, 1.0))
    np.testing.assert_allclose(bones[0].args[1:4], (0.0, hips[1], 0.0), atol=1e-6)  # the Hips height
    np.testing.assert_allclose([m.args[1:4] for m in bones[1:]], REST[1:], atol=1e-6)  # rest offsets, never zeros
    np.testing.assert_allclose([m.args[4:8] for m in bones], to_wire(want.rot[0]), atol=1e-6)  # (x, y, z, w)
    one_each = encode_canonical_frame(3.5, rot, root, bundle=False)
    assert len(one_each) == NUM_JOINTS + 3 and b"".join(one_each).count(b"#bundle") == 0


def test_round_trip_within_float32_tolerance():
    walk, dec = DemoWalk(), VmcDecoder()
    for k in range(12):
        rot, root = walk.pose(k / 30)
        fr = None
        for dg in encode_canonical_frame(k / 30, rot, root):
            fr = dec.receive_datagram(dg, t=float(k)) or fr
        assert fr is not None and fr.t[0] == float(k)
        assert float(_angle(fr.rot[0], rot).max()) < 1e-5, k  # rad (measured 1e-7: float32 on the wire)
        np.testing.assert_allclose(fr.root_pos[0], root, atol=1e-3)  # cm (measured 2e-6)
    assert dec.counters.frames == 12 and dec.counters.dropped == 0


def test_bad_bytes_and_non_finite_frames_are_refused_by_reason():
    dec = VmcDecoder()
    assert dec.receive_datagram(b"#bundle\0" + b"\0" * 7, t=0.0) is None  # 15 bytes: not a multiple of 4
    assert dec.receive_datagram(_msg("/VMC/Ext/Bone/Pos", "Hips", 0.0, 1.0, 0.0, 0.0, 0.0, 0.0), t=0.0) is None
    assert dec.counters.reasons == {"alignment": 1, "arity": 1}
    rot, root = DemoWalk().pose(0.0)
    rot = rot.copy()
    rot[3, 0] = np.nan
    with pytest.raises(VmcError) as e:
        encode_canonical_frame(0.0, rot, root)
    assert e.value.reason == "nonfinite"


def test_wire_order_conversions_and_the_shared_product():
    g = np.random.default_rng(0)
    q = qn.normalize(g.normal(size=(5, 4)))
    assert_same_bits(from_wire(to_wire(q)), q, "reordering copies")
    assert_same_bits(to_wire(np.array([1.0, 2.0, 3.0, 4.0])), np.array([2.0, 3.0, 4.0, 1.0]), "wire order")
    # a 90 deg turn about Y twice is 180 deg about Y, through quat_np in (w, x, y, z)
    s = math.sqrt(0.5)
    turn = from_wire(np.array([0.0, s, 0.0, s]))
    np.testing.assert_allclose(np.abs(to_wire(qn.mul(turn, turn))), [0, 1, 0, 0], atol=1e-12)
