"""Codecs bytes in / bytes out: ZeroMQ pose schema, VMC/OSC, control messages; the demo walk."""
from __future__ import annotations

import json
import math
import struct

import msgpack
import numpy as np
import pytest
import torch
from pythonosc.osc_packet import OscPacket

from umsd_live.adapters.control import ControlError, command_from_dict, command_from_osc, parse_json_command
from umsd_live.adapters.demo import DemoWalk
from umsd_live.adapters.pose_schema import (ROT_BYTES, SchemaError, decode_pose, decode_skeleton, encode_pose,
                                  encode_skeleton)
from umsd_live.adapters.vmc_codec import VmcAssembler, encode_vmc_frame, vmc_messages
from umsd_live.model.motion.frames import PoseFrames
from umsd_live.model.motion.quat import quat_angle
from umsd_live.model.motion.skeleton import FOOT_JOINTS, JOINTS, OFFSETS, PARENTS, UNITY_NAMES, Motion, heading_angle
from umsd_live.runtime.passthrough import PassThroughStylizer

from floats import assert_same_bits


def _pose(seed=0):
    g = np.random.default_rng(seed)
    q = g.normal(size=(21, 4)).astype(np.float32)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return q, g.normal(size=3).astype(np.float32) * 50


def osc_type_tags(dgram: bytes) -> str:
    """The OSC type-tag string of one message datagram (address, padded, then ',tags')."""
    end = dgram.index(b"\0")
    start = (end + 4) & ~3
    tags_end = dgram.index(b"\0", start)
    return dgram[start:tags_end].decode()


# -- ZeroMQ pose schema ------------------------------------------------------------------
def test_pose_roundtrip_bytes_and_fields():
    rot, root = _pose()
    parts = encode_pose("a0", 7, 100.5, 100.501, 60.0, "old", 0.8, False, rot, root)
    assert parts[0] == b"pose.v1.a0"
    d = msgpack.unpackb(parts[1])
    assert set(d) == {"v", "seq", "t_src", "t_pub", "fps", "avatar", "style", "strength", "stale", "root_pos", "rot"}
    assert len(d["rot"]) == ROT_BYTES == 336 and d["rot"] == rot.astype("<f4").tobytes()
    m = decode_pose(parts)
    assert (m.avatar, m.seq, m.style, m.stale) == ("a0", 7, "old", False)
    np.testing.assert_allclose(m.rot, rot, atol=1e-6)
    assert_same_bits(m.root_pos, root)  # copied bits: float32 -> '<f4' bytes -> float32
    assert m.t_pub - m.t_src == pytest.approx(0.001)


def _payload(**over):
    rot, root = _pose(1)
    d = {"v": 1, "seq": 1, "t_src": 1.0, "t_pub": 1.0, "fps": 60.0, "avatar": "a0", "style": "", "strength": 1.0,
         "stale": False, "root_pos": root.tobytes(), "rot": rot.tobytes()}
    d.update(over)
    return [b"pose.v1.a0", msgpack.packb(d)]


@pytest.mark.parametrize("parts,reason", [
    ([b"pose.v1.a0"], "frames"),
    ([b"pose.v1.a0", b"x", b"y"], "frames"),
    ([b"pose.v1.a0", _payload()[1][:-7]], "msgpack"),  # truncated
    ([b"pose.v1.a0", b"\xc1\xc1\xc1"], "msgpack"),
    ([b"pose.v1.a0", msgpack.packb([1, 2, 3])], "schema"),
    (_payload(v=2), "version"),
    ([b"pose.v2.a0", _payload()[1]], "version"),
    ([b"other.v1.a0", _payload()[1]], "topic"),
    ([b"pose.v1.b9", _payload()[1]], "topic"),  # topic/avatar mismatch
    (_payload(rot=np.full((21, 4), np.nan, np.float32).tobytes()), "nan"),
    (_payload(t_src=float("nan")), "nan"),
    (_payload(rot=b"\0" * 10), "schema"),
    (_payload(seq="1"), "schema"),
    (_payload(stale=1), "schema"),
    (_payload(fps=0.0), "range"),
    (_payload(rot=np.zeros((21, 4), np.float32).tobytes()), "range"),  # zero quaternions
    (_payload(root_pos=np.array([1e9, 0, 0], np.float32).tobytes()), "range"),
    ([b"pose.v1.a0", b"\0" * 20000], "size"),
])
def test_pose_decoder_rejects_with_reason(parts, reason):
    with pytest.raises(SchemaError) as e:
        decode_pose(parts)
    assert e.value.reason == reason


def test_skeleton_message_carries_rig():
    s = decode_skeleton(encode_skeleton("a3"))
    assert s.avatar == "a3" and s.joints == JOINTS and s.parents == PARENTS
    np.testing.assert_allclose(s.offsets, OFFSETS, atol=1e-4)
    d = msgpack.unpackb(encode_skeleton("a3")[1])
    assert d["unity_names"] == UNITY_NAMES and d["units"] == "cm"


# -- VMC / OSC ------------------------------------------------------------------------------
def _unity_frame(seed=2):
    g = np.random.default_rng(seed)
    q = g.normal(size=(21, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    pos = g.normal(size=(21, 3)) * 0.1
    return (0.5, 0.0, -0.25), (0.0, 0.0, 0.0, 1.0), pos, q


@pytest.mark.parametrize("bundle", [True, False])
def test_vmc_datagrams_sizes_types_and_order(bundle):
    rp, rq, bp, bq = _unity_frame()
    dgs = encode_vmc_frame(12.5, rp, rq, bp, bq, bundle=bundle)
    assert all(len(d) <= 1500 for d in dgs)
    assert len(dgs) == (2 if bundle else 24)
    msgs = [tm.message for d in dgs for tm in OscPacket(d).messages]
    addrs = [m.address for m in msgs]
    assert addrs.count("/VMC/Ext/T") == 1 and addrs[-1] == "/VMC/Ext/T"
    assert addrs.count("/VMC/Ext/OK") == 1 and addrs.count("/VMC/Ext/Root/Pos") == 1
    bones = [m for m in msgs if m.address == "/VMC/Ext/Bone/Pos"]
    assert [m.params[0] for m in bones] == UNITY_NAMES
    for m in bones + [m for m in msgs if m.address in ("/VMC/Ext/Root/Pos", "/VMC/Ext/T")]:
        tags = osc_type_tags(m.dgram)
        assert set(tags[1:].lstrip("s")) == {"f"}, (m.address, tags)  # every number float32
    for j, m in enumerate(bones):
        np.testing.assert_allclose(m.params[1:4], bp[j], atol=1e-6)
        np.testing.assert_allclose(m.params[4:8], bq[j], atol=1e-6)


def test_vmc_int_inputs_still_typed_float():
    bp = np.zeros((21, 3), np.int64)  # ints (and numpy ints) must still go out as 'f'
    bq = np.tile(np.array([0, 0, 0, 1], np.int64), (21, 1))
    for m in vmc_messages(1, (0, 0, 0), (0, 0, 0, 1), bp, bq):
        if m.address != "/VMC/Ext/OK":
            assert "i" not in osc_type_tags(m.dgram)


def test_vmc_assembler_roundtrip_and_frame_boundaries():
    rp, rq, bp, bq = _unity_frame(3)
    asm = VmcAssembler()
    frames = []
    for d in encode_vmc_frame(3.0, rp, rq, bp, bq) * 2:  # the same frame twice
        for tm in OscPacket(d).messages:
            f = asm.feed(tm.message.address, list(tm.message.params))
            if f is not None:
                frames.append(f)
    assert len(frames) == 2 and frames[0].t == pytest.approx(3.0) and frames[0].updated == 21
    np.testing.assert_allclose(frames[0].bone_rot, bq, atol=1e-6)
    np.testing.assert_allclose(frames[0].bone_pos, bp, atol=1e-6)
    np.testing.assert_allclose(frames[0].root_pos, rp, atol=1e-6)
    # a sender without /VMC/Ext/T: a repeated bone closes the previous frame
    asm2 = VmcAssembler()
    out = [asm2.feed("/VMC/Ext/Bone/Pos", ["Hips", 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]) for _ in range(3)]
    assert out[0] is None and out[1] is not None and out[2] is not None


def test_vmc_assembler_counts_bad_messages_and_folds_upper_chest():
    asm = VmcAssembler()
    bad = [["Hips", 0.0, 1.0], ["Hips", "x", 0, 0, 0, 0, 0, 1], ["Hips", math.nan, 0, 0, 0, 0, 0, 1],
           [3, 0, 0, 0, 0, 0, 0, 1], ["Hips", 0, 0, 0, 0, 0, 0, 0]]  # last: zero quaternion
    for args in bad:
        assert asm.feed("/VMC/Ext/Bone/Pos", args) is None
    asm.feed("/bogus", [1])
    assert asm.counters.dropped == len(bad) + 1
    s = math.sqrt(0.5)
    asm.feed("/VMC/Ext/Bone/Pos", ["Chest", 0, 0, 0, 0.0, s, 0.0, s])  # 90 deg about Y
    asm.feed("/VMC/Ext/Bone/Pos", ["UpperChest", 0, 0, 0, 0.0, s, 0.0, s])
    asm.feed("/VMC/Ext/Bone/Pos", ["LeftThumbProximal", 0, 0, 0, 0, 0, 0, 1])  # ignored, not an error
    f = asm.feed("/VMC/Ext/T", [1.0])
    np.testing.assert_allclose(np.abs(f.bone_rot[2]), [0, 1, 0, 0], atol=1e-6)  # 180 deg about Y
    assert asm.counters.dropped == len(bad) + 1


# -- control messages -------------------------------------------------------------------------
def test_control_json_valid():
    c = parse_json_command('{"op":"style","avatar":"a0","style":"old","crossfade":1.5}')
    assert (c.op, c.avatar, c.style, c.crossfade) == ("style", "a0", "old", 1.5)
    c = parse_json_command(json.dumps({"op": "blend", "a": "old", "b": "proud", "w": 0.25}))
    assert (c.avatar, c.a, c.b, c.w) == ("*", "old", "proud", 0.25)
    assert parse_json_command('{"op":"add_avatar","spec":"demo","name":"x1"}').name == "x1"


@pytest.mark.parametrize("text", [
    "not json", "[1,2]", '{"op":"explode"}', '{"op":"strength","value":NaN}', '{"op":"strength","value":3.5}',
    '{"op":"strength","value":"1"}', '{"op":"strength","value":true}', '{"op":"style","style":""}',
    '{"op":"style","style":"a\\u0000b"}', '{"op":"style","style":"' + "x" * 300 + '"}',
    '{"op":"remove_avatar","avatar":"*"}', '{"op":"remove_avatar","avatar":"../etc"}',
    '{"op":"style","style":"old","extra":1}', '{"op":"blend","a":"x","b":"y","w":-0.1}',
    '{"op":"style","style":"old","crossfade":1e9}', "[" * 3000 + "]" * 1000, "x" * 5000,
])
def test_control_json_rejected(text):
    with pytest.raises(ControlError):
        parse_json_command(text)


def test_control_osc():
    assert command_from_osc("/umsd/strength", ["a0", 1]).value == 1.0
    assert command_from_osc("/umsd/style", ["*", "old", 0.2]).crossfade == pytest.approx(0.2)
    assert command_from_osc("/umsd/avatar/add", ["bvh:/x.bvh", "b"]).spec == "bvh:/x.bvh"
    for addr, args in [("/umsd/strength", ["a0"]), ("/umsd/strength", ["a0", "x"]), ("/umsd/nope", []),
                       ("/umsd/blend", ["a0", "a", "b", 2.0]), ("/umsd/style", [1, "old"])]:
        with pytest.raises(ControlError):
            command_from_osc(addr, args)
    with pytest.raises(ControlError):
        command_from_dict({"op": "strength", "value": float("inf")})


# -- the demo walk, the pass-through ------------------------------------------------------------
def test_demo_walk_is_a_plausible_walk():
    w = DemoWalk()
    fps = 60
    fr = [w.pose(k / fps) for k in range(4 * fps)]
    rot = np.stack([f[0] for f in fr]).astype(np.float64)
    root = np.stack([f[1] for f in fr]).astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(rot, axis=-1), 1.0, atol=1e-5)
    P = Motion(rot, root, fps).positions()
    feet = P[:, FOOT_JOINTS, 1].min(axis=1)  # lowest foot joint per frame
    assert -3.0 < feet.min() and np.median(feet) < 8.0  # touches the ground, never sinks far
    assert 120 < P[:, 4, 1].mean() < 170  # head at standing height
    speed = np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=1).mean() * fps
    assert 70 < speed < 130  # about 1 m/s
    step = quat_angle(torch.from_numpy(rot[1:]), torch.from_numpy(rot[:-1])).max().item()
    assert step < math.radians(6)  # smooth: no joint turns more than 6 degrees per 1/60 s
    yaw = heading_angle(torch.from_numpy(rot[:, 0]))
    assert abs(float(yaw[fps]) - 0.4) < 0.15  # turning on its 2.5 m circle (0.4 rad/s)
    # left and right legs alternate (opposite phase)
    lz = P[:, JOINTS.index("Foot_L"), 2] - root[:, 2]
    rz = P[:, JOINTS.index("Foot_R"), 2] - root[:, 2]
    assert np.corrcoef(lz, rz)[0, 1] < -0.5


def test_passthrough_interface():
    st = PassThroughStylizer(styles=("neutral", "old"))
    s = st.init_state()
    rot, root = _pose(4)
    fr = PoseFrames(np.array([0.0]), rot[None], root[None])
    out, s2 = st.step(fr, s)
    assert out is fr and s2.frames == 1 and s.frames == 0  # state is returned, not mutated
    s3 = st.set_strength(st.blend(st.set_style(s2, "old", 0.5), "neutral", "old", 0.3), 0.4)
    assert (s3.style, s3.blend, s3.strength) == ("old", ("neutral", "old", 0.3), 0.4)
    with pytest.raises(KeyError):
        st.set_style(s, "giant", 0.5)
    assert [o.frames for _, o in st.step_many([(fr, s), (fr, s2)])] == [1, 2]
    assert struct.calcsize("<f") == 4
