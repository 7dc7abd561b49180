"""Write the viewer's built-in mannequin: a small skinned VRM avatar on the canonical skeleton.

    .venv/bin/python web_viewer/tools/make_mannequin.py      # -> web_viewer/avatars/*.vrm

Two files, the same body: `mannequin.vrm` (VRM 1.0: glTF 2.0 binary with the `VRMC_vrm`
extension) and `mannequin_vrm0.vrm` (VRM 0.x: the `VRM` extension; the tests load both).
The bones are the 21 of the canonical skeleton, at the VRM T-pose of its bone lengths
(`model/retarget/vrm.py` vrm_rest_offsets: the same rest the VMC output is retargeted to),
so the viewer drives it with exactly the rotations VMC sends. Every bone's node has the
identity rotation (a VRM rest), and the mesh is one ellipsoid per bone, weighted 1 to it.

Coordinates. glTF is right-handed, Y up, metres. VRM 1.0 faces +Z (left at +X): glTF =
Unity with X flipped. VRM 0.x (UniVRM 0.x) faces -Z (left at -X): glTF = Unity with Z flipped.
Pure numpy + the standard library (json, struct); the output is deterministic.
"""
from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))  # run from a checkout without installing

from umsd_live.model.motion.skeleton import PARENTS, UNITY_NAMES  # noqa: E402
from umsd_live.model.retarget.vrm import vrm_rest_offsets  # noqa: E402

OUT = HERE.parent / "avatars"
LICENSE = "CC0-1.0"
RINGS, SEGS = 7, 12  # ellipsoid tessellation

# colours: the body, its left side (bluish), its right side (orange), the nose
SKIN = (0.80, 0.78, 0.74)
LEFT, RIGHT = (0.55, 0.68, 0.86), (0.90, 0.66, 0.45)
NOSE = (0.85, 0.45, 0.40)


def vrm_name(unity: str) -> str:
    """Unity HumanBodyBones name -> VRM humanoid bone name (lowerCamelCase)."""
    return unity[0].lower() + unity[1:]


def rest_world() -> np.ndarray:
    """(21, 3) joint world positions at rest, metres, VRM 1.0 glTF frame (faces +Z, left +X)."""
    off = vrm_rest_offsets().astype(np.float64) * np.array([-1.0, 1.0, 1.0])  # Unity -> glTF 1.0
    world = np.zeros_like(off)
    for j, p in enumerate(PARENTS):
        world[j] = off[j] if p < 0 else world[p] + off[j]
    return world


def parts(world: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray, float, float, tuple]]:
    """(bone, start, end, width, depth, colour) of each ellipsoid, metres."""
    J = {n: i for i, n in enumerate(UNITY_NAMES)}
    w = world
    out = []

    def seg(bone, a, b, rw, rd, col):
        out.append((J[bone], np.asarray(a, float), np.asarray(b, float), rw, rd, col))

    seg("Hips", (w[J["LeftUpperLeg"]] + w[J["RightUpperLeg"]]) / 2 + [0, -0.04, 0], w[J["Spine"]] + [0, 0.03, 0],
        0.15, 0.10, SKIN)
    seg("Spine", w[J["Spine"]], w[J["Chest"]] + [0, 0.04, 0], 0.13, 0.09, SKIN)
    seg("Chest", w[J["Chest"]], w[J["Neck"]], 0.16, 0.10, SKIN)
    seg("Neck", w[J["Neck"]], w[J["Head"]], 0.045, 0.045, SKIN)
    seg("Head", w[J["Head"]] + [0, -0.02, 0.01], w[J["Head"]] + [0, 0.20, 0.01], 0.085, 0.095, SKIN)
    seg("Head", w[J["Head"]] + [0, 0.085, 0.07], w[J["Head"]] + [0, 0.085, 0.125], 0.018, 0.022, NOSE)  # shows the facing
    for side, col, sx in (("Left", LEFT, 1.0), ("Right", RIGHT, -1.0)):
        n = lambda b: J[side + b]  # noqa: E731
        seg(side + "Shoulder", w[n("Shoulder")], w[n("UpperArm")], 0.045, 0.045, col)
        seg(side + "UpperArm", w[n("UpperArm")], w[n("LowerArm")], 0.045, 0.045, col)
        seg(side + "LowerArm", w[n("LowerArm")], w[n("Hand")], 0.038, 0.038, col)
        seg(side + "Hand", w[n("Hand")], w[n("Hand")] + [sx * 0.17, 0, 0], 0.02, 0.045, col)
        seg(side + "UpperLeg", w[n("UpperLeg")], w[n("LowerLeg")], 0.07, 0.07, col)
        seg(side + "LowerLeg", w[n("LowerLeg")], w[n("Foot")], 0.055, 0.055, col)
        seg(side + "Foot", w[n("Foot")] + [0, 0, -0.04], w[n("Toes")], 0.045, 0.04, col)
        seg(side + "Toes", w[n("Toes")], w[n("Toes")] + [0, -0.01, 0.07], 0.04, 0.025, col)
    return out


def ellipsoid(a: np.ndarray, b: np.ndarray, rw: float, rd: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ellipsoid spanning a -> b, radii rw (width) and rd (depth) across. -> positions (V, 3),
    normals (V, 3), triangle indices (F, 3) local to this part."""
    axis = b - a
    half = np.linalg.norm(axis) / 2
    ax = axis / (2 * half)
    hint = np.array([0.0, 0.0, 1.0]) if abs(ax[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    dep = hint - ax * (hint @ ax)
    dep /= np.linalg.norm(dep)
    wid = np.cross(dep, ax)
    M = np.stack([ax * half * 1.08, wid * rw, dep * rd], 1)  # (3, 3): unit sphere -> ellipsoid
    th = np.linspace(0, np.pi, RINGS + 1)
    ph = np.linspace(0, 2 * np.pi, SEGS + 1)
    t, p = np.meshgrid(th, ph, indexing="ij")
    unit = np.stack([np.cos(t), np.sin(t) * np.cos(p), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    pos = unit @ M.T + (a + b) / 2
    nrm = unit @ np.linalg.inv(M)  # inverse transpose
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    idx = []
    for r in range(RINGS):
        for s in range(SEGS):
            i0, i1 = r * (SEGS + 1) + s, (r + 1) * (SEGS + 1) + s
            if r > 0:
                idx.append((i0, i0 + 1, i1))
            if r < RINGS - 1:
                idx.append((i0 + 1, i1 + 1, i1))
    return pos, nrm, np.array(idx)


def body(world: np.ndarray):
    P, N, C, Jn, F = [], [], [], [], []
    base = 0
    for bone, a, b, rw, rd, col in parts(world):
        pos, nrm, idx = ellipsoid(a, b, rw, rd)
        P.append(pos), N.append(nrm), F.append(idx + base)
        C.append(np.tile(col, (len(pos), 1)))
        Jn.append(np.full(len(pos), bone))
        base += len(pos)
    idx = np.concatenate(F)
    # the winding above faces inwards for this frame's handedness: flip it once, here
    return (np.concatenate(P), np.concatenate(N), np.concatenate(C), np.concatenate(Jn), idx[:, ::-1].copy())


class _Bin:
    """glTF buffer builder: bufferViews and accessors over one 4-byte aligned blob."""

    def __init__(self):
        self.blob, self.views, self.accessors = bytearray(), [], []

    def add(self, arr: np.ndarray, comp: int, typ: str, target: int | None = None, minmax: bool = False) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        data = np.ascontiguousarray(arr).tobytes()
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.views.append(view)
        self.blob += data
        count = arr.shape[0] if typ != "SCALAR" else arr.size
        acc = {"bufferView": len(self.views) - 1, "componentType": comp, "count": int(count), "type": typ}
        if minmax:
            acc["min"] = [float(v) for v in arr.reshape(count, -1).min(0)]
            acc["max"] = [float(v) for v in arr.reshape(count, -1).max(0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def build(version: str) -> bytes:
    """The mannequin as .vrm bytes; version "1.0" or "0.0"."""
    world = rest_world()
    pos, nrm, col, joint, idx = body(world)
    flip = np.array([1.0, 1.0, 1.0]) if version == "1.0" else np.array([-1.0, 1.0, -1.0])  # 0.x faces -Z
    world, pos, nrm = world * flip, pos * flip, nrm * flip
    off = np.array([world[j] - (world[p] if p >= 0 else 0) for j, p in enumerate(PARENTS)])
    b = _Bin()
    a_pos = b.add(pos.astype("<f4"), 5126, "VEC3", 34962, minmax=True)
    a_nrm = b.add(nrm.astype("<f4"), 5126, "VEC3", 34962)
    a_col = b.add(col.astype("<f4"), 5126, "VEC3", 34962)
    j4 = np.zeros((len(joint), 4), "<u1")
    j4[:, 0] = joint
    a_jnt = b.add(j4, 5121, "VEC4", 34962)
    w4 = np.zeros((len(joint), 4), "<f4")
    w4[:, 0] = 1.0
    a_wgt = b.add(w4, 5126, "VEC4", 34962)
    a_idx = b.add(idx.reshape(-1).astype("<u2"), 5123, "SCALAR", 34963)
    ibm = np.tile(np.eye(4), (len(PARENTS), 1, 1))
    ibm[:, :3, 3] = -world  # the bind pose: pure translations (identity rotations, the VRM rest)
    a_ibm = b.add(ibm.transpose(0, 2, 1).astype("<f4").reshape(-1, 16), 5126, "MAT4")  # column-major

    nodes = []
    for j, name in enumerate(UNITY_NAMES):
        node = {"name": name, "translation": [round(float(v), 6) for v in off[j]]}
        kids = [k for k, p in enumerate(PARENTS) if p == j]
        if kids:
            node["children"] = kids
        nodes.append(node)
    body_node = len(nodes)
    nodes.append({"name": "Body", "mesh": 0, "skin": 0})
    gltf = {
        "asset": {"version": "2.0", "generator": "umsd-live web_viewer/tools/make_mannequin.py",
                  "copyright": "UMSD Live mannequin, CC0-1.0 (public domain dedication)"},
        "scene": 0, "scenes": [{"name": "Mannequin", "nodes": [0, body_node]}], "nodes": nodes,
        "meshes": [{"name": "Body", "primitives": [{
            "attributes": {"POSITION": a_pos, "NORMAL": a_nrm, "COLOR_0": a_col, "JOINTS_0": a_jnt, "WEIGHTS_0": a_wgt},
            "indices": a_idx, "material": 0}]}],
        "skins": [{"name": "Mannequin", "joints": list(range(len(PARENTS))), "inverseBindMatrices": a_ibm,
                   "skeleton": 0}],
        "materials": [{"name": "Body", "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1],
                                                                "metallicFactor": 0.0, "roughnessFactor": 0.8}}],
        "buffers": [{"byteLength": 0}], "bufferViews": b.views, "accessors": b.accessors,
    }
    if version == "1.0":
        gltf["extensionsUsed"] = ["VRMC_vrm"]
        gltf["extensions"] = {"VRMC_vrm": {
            "specVersion": "1.0",
            "meta": {"name": "UMSD mannequin", "version": "1", "authors": ["UMSD Live"],
                     "licenseUrl": "https://vrm.dev/licenses/1.0/",  # VRM 1.0 fixes this; CC0 below
                     "otherLicenseUrl": "https://creativecommons.org/publicdomain/zero/1.0/",
                     "avatarPermission": "everyone", "commercialUsage": "corporation",
                     "allowExcessivelyViolentUsage": True, "allowExcessivelySexualUsage": False,
                     "allowPoliticalOrReligiousUsage": True, "allowAntisocialOrHateUsage": False,
                     "creditNotation": "unnecessary", "allowRedistribution": True, "modification": "allowModificationRedistribution"},
            "humanoid": {"humanBones": {vrm_name(n): {"node": j} for j, n in enumerate(UNITY_NAMES)}},
        }}
    else:
        gltf["extensionsUsed"] = ["VRM"]
        gltf["extensions"] = {"VRM": {
            "exporterVersion": "umsd-live make_mannequin", "specVersion": "0.0",
            "meta": {"title": "UMSD mannequin (VRM 0.x)", "version": "1", "author": "UMSD Live",
                     "contactInformation": "", "reference": "", "allowedUserName": "Everyone",
                     "violentUssageName": "Allow", "sexualUssageName": "Disallow", "commercialUssageName": "Allow",
                     "otherPermissionUrl": "", "licenseName": "CC0", "otherLicenseUrl": "https://creativecommons.org/publicdomain/zero/1.0/"},
            "humanoid": {"humanBones": [{"bone": vrm_name(n), "node": j, "useDefaultValues": True}
                                        for j, n in enumerate(UNITY_NAMES)],
                         "armStretch": 0.05, "legStretch": 0.05, "upperArmTwist": 0.5, "lowerArmTwist": 0.5,
                         "upperLegTwist": 0.5, "lowerLegTwist": 0.5, "feetSpacing": 0, "hasTranslationDoF": False},
            "firstPerson": {"firstPersonBone": UNITY_NAMES.index("Head"), "firstPersonBoneOffset": {"x": 0, "y": 0.06, "z": 0},
                            "meshAnnotations": [], "lookAtTypeName": "Bone"},
            "blendShapeMaster": {"blendShapeGroups": []},
            "secondaryAnimation": {"boneGroups": [], "colliderGroups": []},
            "materialProperties": [{"name": "Body", "shader": "VRM_USE_GLTFSHADER", "renderQueue": 2000,
                                    "floatProperties": {}, "vectorProperties": {}, "textureProperties": {},
                                    "keywordMap": {}, "tagMap": {}}],
        }}
    while len(b.blob) % 4:
        b.blob.append(0)
    gltf["buffers"][0]["byteLength"] = len(b.blob)
    js = json.dumps(gltf, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + len(b.blob)
    return (struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(js), b"JSON") + js
            + struct.pack("<I4s", len(b.blob), b"BIN\0") + bytes(b.blob))


def main() -> None:
    OUT.mkdir(exist_ok=True)
    for name, version in (("mannequin.vrm", "1.0"), ("mannequin_vrm0.vrm", "0.0")):
        data = build(version)
        (OUT / name).write_bytes(data)
        print(f"{OUT / name}: VRM {version}, {len(data)} bytes")


if __name__ == "__main__":
    main()
