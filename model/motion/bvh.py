"""BVH reader and writer for any hierarchy and any Euler channel order.

A parsed file is a `BvhMotion`: the skeleton (names, parents, offsets, channel lists, End
Sites) plus per-frame local rotations as unit quaternions (T, J, 4) and local translations
(T, J, 3). Joints without position channels get their OFFSET as translation, so forward
kinematics never needs to know which joints carried positions.

Every error is a `BvhError` naming the file, the line and what was expected, so that a data
check can list the file as skipped instead of dying.

Numbers from the file are checked against physical ranges before anything is sized by them
(a `Frame Time: 1e6` clip asked a 30 fps resampler for 11 GiB; `1e-300` made a replay source
with no bound on its rate): a frame time of MIN/MAX_FRAME_TIME, at most MAX_FRAMES frames,
MAX_DURATION_S seconds, MAX_JOINTS joints, MAX_BVH_BYTES bytes, positions within MAX_POSITION.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import torch

from .quat import euler_to_quat, quat_continuous, quat_to_euler

MIN_FRAME_TIME, MAX_FRAME_TIME = 1e-3, 1.0  # 1000 fps .. 1 fps
MAX_FRAMES = 1_000_000  # 4.6 h at 60 fps
MAX_DURATION_S = 4 * 3600.0
MAX_JOINTS = 512
MAX_BVH_BYTES = 256 * 1024 * 1024
MAX_POSITION = 1e6  # |OFFSET| and position channels, in the file's unit: 1 km in mm (10 km in cm NaN'd the model)

_POS = ("Xposition", "Yposition", "Zposition")
_ROT = ("Xrotation", "Yrotation", "Zrotation")


class BvhError(ValueError):
    """A malformed BVH: `path:line: message`."""

    def __init__(self, path: str, line: int | None, message: str):
        self.path, self.line, self.message = path, line, message
        where = f"{path}:{line}" if line is not None else path
        super().__init__(f"{where}: {message}")


@dataclass
class BvhSkeleton:
    names: list[str]
    parents: list[int]  # -1 for the root; parents[j] < j always (file order)
    offsets: np.ndarray  # (J, 3) float64
    channels: list[list[str]]  # per joint, as written in the file
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)  # joint -> (3,) offset

    @property
    def num_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def rot_order(self, j: int) -> str:
        """Euler order of joint j's rotation channels, e.g. "ZXY" ("" when it has none)."""
        return "".join(c[0] for c in self.channels[j] if c in _ROT)

    def children(self, j: int) -> list[int]:
        return [c for c, p in enumerate(self.parents) if p == j]


@dataclass
class BvhMotion:
    skeleton: BvhSkeleton
    rotations: np.ndarray  # (T, J, 4) local unit quaternions (w, x, y, z), float64
    positions: np.ndarray  # (T, J, 3) local translations, float64
    frame_time: float
    path: str = ""

    @property
    def num_frames(self) -> int:
        return self.rotations.shape[0]

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time


def _num(tok: str, path: str, line: int, what: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise BvhError(path, line, f"expected a number for {what}, got {tok!r}") from None
    if not np.isfinite(v):
        raise BvhError(path, line, f"{what} is {tok} (NaN/inf not allowed)")
    return v


def parse_bvh(text: str, path: str = "<string>") -> BvhMotion:
    """Parse BVH text. Handles CRLF, tabs, `0` vs `0.0`, End Sites, any channel order."""
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    end_sites: dict[int, np.ndarray] = {}
    stack: list[int] = []  # open joints; -2 marks an open End Site
    pending: int | None = None  # joint declared, waiting for '{'
    i = 0
    n = len(lines)
    while i < n and not lines[i].strip():
        i += 1
    if i >= n or lines[i].split()[0] != "HIERARCHY":
        raise BvhError(path, i + 1 if i < n else None, "expected 'HIERARCHY' at the start")
    i += 1
    motion_line = None
    while i < n:
        toks = lines[i].split()
        ln = i + 1
        i += 1
        if not toks:
            continue
        kw = toks[0]
        if kw in ("ROOT", "JOINT"):
            if kw == "ROOT" and names:
                raise BvhError(path, ln, "only one ROOT is supported")
            if kw == "JOINT" and not stack:
                raise BvhError(path, ln, "JOINT outside any parent joint")
            if len(toks) < 2:
                raise BvhError(path, ln, f"expected a joint name after {kw}")
            parent = stack[-1] if stack else -1
            if parent == -2:
                raise BvhError(path, ln, "JOINT inside an End Site")
            if len(names) >= MAX_JOINTS:
                raise BvhError(path, ln, f"more than {MAX_JOINTS} joints")
            names.append(" ".join(toks[1:]))
            parents.append(parent)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            pending = len(names) - 1
        elif kw == "End":
            if not stack or stack[-1] < 0:
                raise BvhError(path, ln, "End Site outside a joint")
            pending = -2
            end_sites[stack[-1]] = np.zeros(3)
        elif kw == "{":
            if pending is None:
                raise BvhError(path, ln, "unexpected '{'")
            stack.append(pending)
            pending = None
        elif kw == "}":
            if not stack:
                raise BvhError(path, ln, "unbalanced '}'")
            stack.pop()
        elif kw == "OFFSET":
            if len(toks) != 4:
                raise BvhError(path, ln, f"OFFSET expects 3 numbers, got {len(toks) - 1}")
            vals = [_num(t, path, ln, "OFFSET") for t in toks[1:]]
            if max(abs(v) for v in vals) > MAX_POSITION:
                raise BvhError(path, ln, f"OFFSET {max(abs(v) for v in vals):g} beyond {MAX_POSITION:g}")
            if not stack:
                raise BvhError(path, ln, "OFFSET outside a joint")
            if stack[-1] == -2:
                end_sites[stack[-2]] = np.array(vals)
            else:
                offsets[stack[-1]] = vals
        elif kw == "CHANNELS":
            if not stack or stack[-1] < 0:
                raise BvhError(path, ln, "CHANNELS outside a joint")
            try:
                count = int(toks[1])
            except (IndexError, ValueError):
                raise BvhError(path, ln, "CHANNELS expects a count then channel names") from None
            chans = toks[2:]
            if len(chans) != count:
                raise BvhError(path, ln, f"CHANNELS declares {count} channels, lists {len(chans)}")
            for c in chans:
                if c not in _POS and c not in _ROT:
                    raise BvhError(path, ln, f"unknown channel {c!r}; expected one of "
                                   f"{', '.join(_POS + _ROT)}")
            rot = [c for c in chans if c in _ROT]
            if len(rot) not in (0, 3) or len(set(rot)) != len(rot):
                raise BvhError(path, ln, f"expected 0 or 3 distinct rotation channels, got {rot}")
            channels[stack[-1]] = chans
        elif kw == "MOTION":
            if stack:
                raise BvhError(path, ln, f"MOTION before the hierarchy closed ({len(stack)} open '{{')")
            motion_line = ln
            break
        else:
            raise BvhError(path, ln, f"unexpected token {kw!r} in HIERARCHY")
    if not names:
        raise BvhError(path, None, "no ROOT joint found")
    if motion_line is None:
        raise BvhError(path, n, "missing MOTION section (file truncated or not a BVH)")
    skel = BvhSkeleton(names, parents, np.array(offsets, dtype=np.float64), channels, end_sites)

    # --- MOTION header
    def header(key: str) -> tuple[str, int]:
        nonlocal i
        while i < n and not lines[i].strip():
            i += 1
        if i >= n:
            raise BvhError(path, n, f"expected '{key}' after MOTION, file ends")
        s = lines[i].strip()
        # whitespace-insensitive ("Frame\tTime:" from tab-separated exporters)
        want, toks = key.split(), s.split()
        if toks[:len(want)] != want:
            raise BvhError(path, i + 1, f"expected '{key}', got {s[:40]!r}")
        i += 1
        return " ".join(toks[len(want):]), i

    val, ln = header("Frames:")
    try:
        frames = int(val)
    except ValueError:
        raise BvhError(path, ln, f"expected an integer frame count, got {val!r}") from None
    if frames < 1:
        raise BvhError(path, ln, f"expected at least 1 frame, got {frames}")
    if frames > MAX_FRAMES:
        raise BvhError(path, ln, f"Frames: {frames} is more than {MAX_FRAMES}")
    val, ln = header("Frame Time:")
    frame_time = _num(val, path, ln, "Frame Time")
    if frame_time <= 0:
        raise BvhError(path, ln, f"Frame Time must be > 0, got {val}")
    if not MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME:
        raise BvhError(path, ln, f"Frame Time {val} s outside [{MIN_FRAME_TIME:g}, {MAX_FRAME_TIME:g}] "
                       f"({1 / MAX_FRAME_TIME:g}-{1 / MIN_FRAME_TIME:g} fps)")
    if frames * frame_time > MAX_DURATION_S:
        raise BvhError(path, ln, f"{frames} frames x {frame_time:g} s = {frames * frame_time:.0f} s, "
                       f"more than {MAX_DURATION_S:.0f} s")

    nch = sum(len(c) for c in channels)
    rows: list[list[str]] = []
    first = i
    for k in range(i, n):
        toks = lines[k].split()
        if not toks:
            continue
        if len(toks) != nch:
            raise BvhError(path, k + 1, f"frame {len(rows)} has {len(toks)} values, expected {nch}")
        rows.append(toks)
        if len(rows) > frames:
            raise BvhError(path, k + 1, f"more frame lines than the declared Frames: {frames}")
    if len(rows) < frames:
        raise BvhError(path, n, f"file truncated: Frames: {frames} declared, {len(rows)} frame lines found")
    try:
        data = np.array(rows, dtype=np.float64) if nch else np.zeros((frames, 0))
    except ValueError:
        for r, toks in enumerate(rows):
            for t in toks:
                try:
                    float(t)
                except ValueError:
                    raise BvhError(path, _line_of(lines, first, r),
                                   f"frame {r}: expected a number, got {t!r}") from None
        raise
    bad = ~np.isfinite(data)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise BvhError(path, _line_of(lines, first, int(r)),
                       f"frame {r} value {c} is {data[r, c]} (NaN/inf not allowed)")
    pos_cols = [k for k, c in enumerate(c for chans in channels for c in chans) if c in _POS]
    if pos_cols:
        far = np.abs(data[:, pos_cols]) > MAX_POSITION
        if far.any():
            r = int(np.argwhere(far)[0][0])
            raise BvhError(path, _line_of(lines, first, r), f"frame {r}: a position beyond {MAX_POSITION:g}")
    rot, pos = channels_to_local(skel, data)
    return BvhMotion(skel, rot, pos, frame_time, path)


def _line_of(lines: list[str], first: int, row: int) -> int:
    seen = -1
    for k in range(first, len(lines)):
        if lines[k].split():
            seen += 1
            if seen == row:
                return k + 1
    return len(lines)


def channels_to_local(skel: BvhSkeleton, data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Raw channel values (T, C) -> local rotations (T, J, 4) and translations (T, J, 3)."""
    T = data.shape[0]
    J = skel.num_joints
    rot = np.zeros((T, J, 4))
    rot[..., 0] = 1.0
    pos = np.broadcast_to(skel.offsets, (T, J, 3)).copy()
    col = 0
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}  # order -> joints, angle columns
    for j, chans in enumerate(skel.channels):
        for ci, c in enumerate(chans):
            if c in _POS:
                pos[:, j, _POS.index(c)] = data[:, col + ci]
        order = skel.rot_order(j)
        if order:
            js, cols = by_order.setdefault(order, ([], []))
            js.append(j)
            cols.append([col + ci for ci, c in enumerate(chans) if c in _ROT])
        col += len(chans)
    # one euler_to_quat call per Euler order (not per joint): the per-call overhead of small
    # torch ops dominated the cold load of the dataset
    for order, (js, cols) in by_order.items():
        ang = data[:, np.array(cols)]  # (T, Jo, 3)
        rot[:, js] = euler_to_quat(torch.from_numpy(ang), order).numpy()
    rot = quat_continuous(torch.from_numpy(rot), dim=0).numpy()
    return rot, pos


def local_to_channels(skel: BvhSkeleton, rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Inverse of `channels_to_local`: (T, J, 4), (T, J, 3) -> raw channel values (T, C)."""
    T = rot.shape[0]
    cols = []
    for j, chans in enumerate(skel.channels):
        order = skel.rot_order(j)
        eul = quat_to_euler(torch.from_numpy(np.ascontiguousarray(rot[:, j], dtype=np.float64)),
                            order).numpy() if order else None
        k = 0
        for c in chans:
            if c in _POS:
                cols.append(pos[:, j, _POS.index(c)])
            else:
                cols.append(eul[:, k])
                k += 1
    return np.stack(cols, -1) if cols else np.zeros((T, 0))


def read_bvh(path: str | os.PathLike) -> BvhMotion:
    path = os.fspath(path)
    try:
        if os.path.getsize(path) > MAX_BVH_BYTES:
            raise BvhError(path, None, f"{os.path.getsize(path)} bytes, more than {MAX_BVH_BYTES}")
        with open(path, "r", encoding="utf-8", errors="replace") as f:
            text = f.read(MAX_BVH_BYTES + 1)
    except OSError as e:
        raise BvhError(path, None, f"cannot read: {e.strerror}") from None
    return parse_bvh(text, path)


def _fmt(v: float) -> str:
    s = f"{v:.10g}"
    return "0" if s == "-0" else s


def format_bvh(m: BvhMotion) -> str:
    skel = m.skeleton
    out = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "  " * depth
        kw = "ROOT" if skel.parents[j] < 0 else "JOINT"
        out.append(f"{ind}{kw} {skel.names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}  OFFSET " + " ".join(_fmt(v) for v in skel.offsets[j]))
        chans = skel.channels[j]
        out.append(f"{ind}  CHANNELS {len(chans)}" + "".join(" " + c for c in chans))
        for c in skel.children(j):
            emit(c, depth + 1)
        if j in skel.end_sites:
            out.append(f"{ind}  End Site")
            out.append(f"{ind}  {{")
            out.append(f"{ind}    OFFSET " + " ".join(_fmt(v) for v in skel.end_sites[j]))
            out.append(f"{ind}  }}")
        out.append(f"{ind}}}")

    emit(0, 0)
    data = local_to_channels(skel, m.rotations, m.positions)
    out.append("MOTION")
    out.append(f"Frames: {data.shape[0]}")
    out.append(f"Frame Time: {_fmt(m.frame_time)}")
    for row in data:
        out.append(" ".join(_fmt(v) for v in row))
    return "\n".join(out) + "\n"


def write_bvh(path: str | os.PathLike, m: BvhMotion) -> None:
    with open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(format_bvh(m))
