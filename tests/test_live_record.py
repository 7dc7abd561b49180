"""`--record PATH`: a path ending in .bvh is the file (one avatar) or the file with the avatar's
name inserted (several); any other path is a folder with two files per avatar; a path that
cannot be written is a one-line error before the server starts (exit code 2)."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from umsd_live.adapters.base import OutFrame
from umsd_live.adapters.demo import DemoWalk
from umsd_live.adapters.replay import BvhRecorderSink, record_folder
from umsd_live.model.motion.reader import read_canonical

REPO = Path(__file__).resolve().parents[1]
FPS = 60.0


def _frames(avatar: str, n: int, shift: float = 0.0) -> list[OutFrame]:
    """n published frames of one avatar: styled = the demo walk at t, input = at t + 0.5 s
    (so the two files of a folder recording differ); every 7th one held (stale)."""
    walk, out = DemoWalk(), []
    for k in range(n):
        t = shift + k / FPS
        rot, root = walk.pose(t)
        irot, iroot = walk.pose(t + 0.5)
        out.append(OutFrame(avatar, k, t, t, t, FPS, "old", 1.0, k % 7 == 6, rot, root, irot, iroot))
    return out


def _assert_motion(path: Path, frames: list[OutFrame], styled: bool = True) -> None:
    """The file holds the live (not held) frames' poses, up to the BVH text's precision."""
    live = [f for f in frames if not f.stale]
    m = read_canonical(str(path))
    assert m.num_frames == len(live) and m.fps == pytest.approx(FPS, rel=1e-6)
    rot = np.stack([f.rot if styled else f.in_rot for f in live])
    root = np.stack([f.root_pos if styled else f.in_root_pos for f in live])
    dots = np.abs((m.rot * rot).sum(-1))  # the same rotations, up to the quaternion's sign
    assert dots.min() > 1 - 1e-6
    np.testing.assert_allclose(m.root_pos, root, atol=1e-3)  # cm, written with 6 decimals


def test_a_bvh_path_is_the_file_for_one_avatar(tmp_path):
    target = tmp_path / "takes" / "C.bvh"  # a missing parent folder is created at start
    sink = BvhRecorderSink(str(target), avatars=1)
    assert (tmp_path / "takes").is_dir() and not target.exists()
    assert sink.paths("a0") == {"styled": str(target)}
    frames = _frames("a0", 40)
    sink.send(frames)
    sink.close()
    assert sorted(p.name for p in (tmp_path / "takes").iterdir()) == ["C.bvh"]  # no folder, no input file
    assert target.is_file() and sink.written == [(str(target), 35)]  # 40 less 5 held
    _assert_motion(target, frames)
    assert "[a0] " + str(target) in sink.describe()


def test_a_bvh_path_with_several_avatars_inserts_their_names(tmp_path):
    sink = BvhRecorderSink(str(tmp_path / "out.bvh"), avatars=2)
    a, b = _frames("a0", 30), _frames("dancer", 20, shift=3.0)
    for k in range(30):  # interleaved, as the server publishes them
        sink.send([a[k]] + ([b[k]] if k < 20 else []))
    sink.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out_a0.bvh", "out_dancer.bvh"]
    _assert_motion(tmp_path / "out_a0.bvh", a)
    _assert_motion(tmp_path / "out_dancer.bvh", b)


def test_an_avatar_added_later_writes_beside_the_first(tmp_path):
    target = tmp_path / "C.BVH"  # the ending in any case
    sink = BvhRecorderSink(str(target), avatars=1)
    assert sink.paths("a0") == {"styled": str(target)}  # named at start, as `umsd live` prints it
    sink.send(_frames("a1", 10))  # joined over the control channel
    sink.send(_frames("a0", 10))
    sink.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["C.BVH", "C_a1.BVH"]


def test_a_folder_gets_styled_and_input_per_avatar(tmp_path):
    folder = tmp_path / "rec"
    sink = BvhRecorderSink(str(folder), avatars=1)
    frames = _frames("a0", 25)
    sink.send(frames)
    sink.close()
    assert sorted(p.name for p in folder.iterdir()) == ["a0_input.bvh", "a0_styled.bvh"]
    _assert_motion(folder / "a0_styled.bvh", frames)
    _assert_motion(folder / "a0_input.bvh", frames, styled=False)


def test_nothing_published_writes_nothing(tmp_path):
    sink = BvhRecorderSink(str(tmp_path / "C.bvh"))
    sink.send([f for f in _frames("a0", 30) if f.stale])  # held frames only: not recorded
    sink.close()
    assert sink.written == [] and not (tmp_path / "C.bvh").exists()


def test_unwritable_targets_are_one_line_errors(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    for target in (blocker / "C.bvh", blocker / "rec"):  # a folder cannot be made under a file
        with pytest.raises(ValueError) as e:
            record_folder(str(target))
        msg = str(e.value)
        assert msg.startswith(f"--record {target}: cannot write in ") and "\n" not in msg, msg
    (tmp_path / "C.bvh").mkdir()  # what the old `--record C.bvh` left behind
    with pytest.raises(ValueError, match="is a folder; a path ending in .bvh names the file"):
        BvhRecorderSink(str(tmp_path / "C.bvh"))


def _live(args: list[str], cwd: Path, timeout: float = 90) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "umsd_live.runtime.cli", "live", "--passthrough", "--http-port", "0",
                           "--osc-control-port", "0", "--zmq-pub", "off", "--vmc-out", "off", "--stats-every", "0",
                           *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def test_cli_unwritable_record_path_exits_2_before_the_server_starts(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    t0 = time.monotonic()
    r = _live(["--record", str(blocker / "C.bvh"), "--duration", "30"], tmp_path)
    assert r.returncode == 2, r
    assert r.stderr.strip().count("\n") == 0 and f"--record {blocker / 'C.bvh'}: cannot write" in r.stderr, r.stderr
    assert r.stdout == ""  # no stylizer loaded, nothing bound, nothing running
    assert time.monotonic() - t0 < 30


def test_cli_prints_the_paths_at_start_and_at_exit(tmp_path):
    r = _live(["--record", "C.bvh", "--duration", "1.5"], tmp_path)  # relative: in the working folder
    assert r.returncode == 0, r.stdout + r.stderr
    target = tmp_path / "C.bvh"
    assert target.is_file() and not (tmp_path / "C.bvh").is_dir()
    start = r.stdout.index("running")
    assert f"output BVH recording, written on exit: [a0] {target}" in r.stdout[:start], r.stdout
    n = read_canonical(str(target)).num_frames
    assert n >= 1.5 * 60 * 0.5 and f"  recorded {target} ({n} frames)" in r.stdout[start:], r.stdout

    r = _live(["--record", "two.bvh", "--input", "demo", "--input", "demo", "--duration", "1"], tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    for name in ("a0", "a1"):
        p = tmp_path / f"two_{name}.bvh"
        assert p.is_file() and f"[{name}] {p}" in r.stdout and f"  recorded {p} (" in r.stdout, r.stdout
    assert not (tmp_path / "two.bvh").exists()
