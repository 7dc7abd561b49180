"""The built-in mannequin (web_viewer/tools/make_mannequin.py): the committed .vrm files are what
the script writes, valid glTF 2.0 binaries whose VRM humanoid is the canonical skeleton at the
VRM T-pose the VMC output is retargeted to (1.0 facing +Z, 0.x facing -Z)."""
from __future__ import annotations

import importlib.util
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from umsd_live.model.motion.skeleton import PARENTS, UNITY_NAMES
from umsd_live.model.retarget.vrm import vrm_rest_offsets

REPO = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("make_mannequin", REPO / "web_viewer" / "tools" / "make_mannequin.py")
mm = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mm)


def glb(data: bytes) -> tuple[dict, bytes]:
    magic, version, length = struct.unpack_from("<4sII", data)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    n, kind = struct.unpack_from("<I4s", data, 12)
    assert kind == b"JSON" and n % 4 == 0
    js = json.loads(data[20:20 + n])
    m, kind2 = struct.unpack_from("<I4s", data, 20 + n)
    assert kind2 == b"BIN\0" and 28 + n + m == len(data)
    return js, data[28 + n:]


def accessor(js: dict, blob: bytes, i: int) -> np.ndarray:
    a = js["accessors"][i]
    v = js["bufferViews"][a["bufferView"]]
    dtype = {5126: "<f4", 5121: "<u1", 5123: "<u2"}[a["componentType"]]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[a["type"]]
    arr = np.frombuffer(blob, dtype, a["count"] * width, v["byteOffset"])
    return arr.reshape(a["count"], width)


@pytest.mark.parametrize("name,version", [("mannequin.vrm", "1.0"), ("mannequin_vrm0.vrm", "0.0")])
def test_committed_mannequin_is_the_scripts_output_and_a_vrm_humanoid(name, version):
    data = (REPO / "web_viewer" / "avatars" / name).read_bytes()
    assert data == mm.build(version)  # regenerate with the script after changing it
    assert len(data) < 400_000
    js, blob = glb(data)
    flip = np.array([-1.0, 1.0, 1.0]) if version == "1.0" else np.array([1.0, 1.0, -1.0])  # Unity -> file frame
    off = np.array([n["translation"] for n in js["nodes"][:21]])
    assert np.abs(off - vrm_rest_offsets() * flip).max() < 1e-6  # metres
    assert all("rotation" not in n for n in js["nodes"][:21])  # identity: the VRM T-pose rest
    assert [n["name"] for n in js["nodes"][:21]] == UNITY_NAMES
    for j, p in enumerate(PARENTS):
        if p >= 0:
            assert j in js["nodes"][p]["children"]
    if version == "1.0":
        bones = js["extensions"]["VRMC_vrm"]["humanoid"]["humanBones"]
        assert {b: v["node"] for b, v in bones.items()} == {n[0].lower() + n[1:]: j for j, n in enumerate(UNITY_NAMES)}
        assert js["extensions"]["VRMC_vrm"]["specVersion"] == "1.0"
    else:
        bones = js["extensions"]["VRM"]["humanoid"]["humanBones"]
        assert {b["bone"]: b["node"] for b in bones} == {n[0].lower() + n[1:]: j for j, n in enumerate(UNITY_NAMES)}
    prim = js["meshes"][0]["primitives"][0]
    pos = accessor(js, blob, prim["attributes"]["POSITION"])
    w = accessor(js, blob, prim["attributes"]["WEIGHTS_0"])
    jt = accessor(js, blob, prim["attributes"]["JOINTS_0"])
    idx = accessor(js, blob, prim["indices"])
    assert np.allclose(w.sum(1), 1.0, atol=1e-6) and jt.max() == 20 and set(jt[:, 0]) == set(range(21))
    assert idx.max() < len(pos)
    a = js["accessors"][prim["attributes"]["POSITION"]]
    assert np.allclose(a["min"], pos.min(0), atol=1e-6) and np.allclose(a["max"], pos.max(0), atol=1e-6)
    height = pos[:, 1].max() - pos[:, 1].min()
    assert 1.55 < height < 1.80  # metres: a person of the canonical skeleton's size standing on y = 0
    assert -0.01 < pos[:, 1].min() < 0.03
    # faces +Z (1.0) or -Z (0.x): the toes point forward
    assert (off[UNITY_NAMES.index("LeftToes"), 2] > 0.05) == (version == "1.0")
    assert (off[UNITY_NAMES.index("LeftToes"), 2] < -0.05) == (version == "0.0")
