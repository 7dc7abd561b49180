"""The VRM preview and the show controls, in headless Chromium against a real `umsd live`.

tests/browser/vrm_test.mjs drives the page; the pose frames it reports are taken off the real
WebSocket (playwright's frame events), so the checks here compare what the server sent with
what the page put on the avatar's bones: canonical_to_vrm (the VMC output's retargeting) of
the sent frame against the page's skinned bones, for the VRM 1.0 and the VRM 0.x mannequin and
for a .vrm loaded through the file input. The page's recording is loaded back with bvhio, the
project's own reader and three.js's BVHLoader (in the page).
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from umsd_live.model.motion.bvh import read_bvh
from umsd_live.model.motion.skeleton import UNITY_NAMES
from umsd_live.model.retarget.vrm import canonical_to_vrm

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = Path("/usr/bin/chromium")
PLAYWRIGHT = REPO / "node_modules" / "playwright-core"
NODE = shutil.which("node")
SCRIPT = REPO / "tests" / "browser" / "vrm_test.mjs"
AVATARS = REPO / "web_viewer" / "avatars"
BONES = [n[0].lower() + n[1:] for n in UNITY_NAMES]

missing = [what for what, ok in (("/usr/bin/chromium (apt-get install chromium)", CHROMIUM.exists()),
                                 ("node_modules/playwright-core (npm ci at the repo root)", PLAYWRIGHT.exists()),
                                 ("node", NODE is not None)) if not ok]
pytestmark = pytest.mark.skipif(bool(missing), reason="browser test needs " + ", ".join(missing))


def free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(port: int, log: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1")
    # admission control would refuse the page's second avatar on a machine busy with other work
    # (the test adds one demo walk); this test is about the page, not about the load budget
    cfg = log.with_suffix(".toml")
    cfg.write_text("max_load = 10.0\n")
    p = subprocess.Popen([sys.executable, "-m", "umsd_live.runtime.cli", "live", "--config", str(cfg), "--http-port", str(port),
                          "--zmq-pub", f"tcp://127.0.0.1:{free_port()}", "--vmc-out", f"127.0.0.1:{free_port(socket.SOCK_DGRAM)}",
                          "--osc-control-port", "0", "--stats-every", "0", "--duration", "120"],
                         cwd=REPO, env=env, stdout=open(log, "w"), stderr=subprocess.STDOUT)
    t_end = time.monotonic() + 120
    while "running" not in log.read_text():
        if p.poll() is not None or time.monotonic() > t_end:
            raise AssertionError("umsd live did not start:\n" + log.read_text())
        time.sleep(0.05)
    return p


def quat_err(a: np.ndarray, b: np.ndarray) -> float:
    """Largest per-joint distance between unit quaternions (J, 4), sign-free (q and -q are one rotation)."""
    return float(np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1)).max())


def page_to_unity(rb: dict) -> tuple[np.ndarray, np.ndarray]:
    """A page read-back -> the skinned (raw) bones' rotations in Unity axes (x, y, z, w), (21, 4),
    and the normalised hips position (m, glTF VRM 1.0 frame)."""
    q = np.array([rb["raw"][b] for b in BONES], np.float64)  # three.js (x, y, z, w), the file's frame
    hips = np.array(rb["hips"], np.float64)
    if rb["version"] == "0":  # a VRM 0.x file faces -Z: turn half about Y back
        q = q * [-1, 1, -1, 1]
        hips = hips * [-1, 1, -1]
    return q * [1, -1, -1, 1], hips  # glTF (right-handed) -> Unity, as rh_to_unity_quat


def expected(rot: list, root: list):
    pose = canonical_to_vrm(np.array(rot, np.float64).reshape(1, 21, 4), np.array(root, np.float64).reshape(1, 3))
    # (w, x, y, z) -> the page's (x, y, z, w); Unity m -> glTF 1.0 m
    return pose.rot[0][:, [1, 2, 3, 0]].astype(np.float64), pose.root_pos[0] * [-1, 1, 1]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("vrm")
    port = free_port()
    vrm_copy = tmp / "my_avatar.vrm"
    shutil.copy(AVATARS / "mannequin.vrm", vrm_copy)
    shots = Path(os.environ.get("UMSD_SCREENSHOTS", tmp))
    shots.mkdir(parents=True, exist_ok=True)
    server = start_server(port, tmp / "live.log")
    try:
        out = subprocess.run([NODE, str(SCRIPT), f"http://127.0.0.1:{port}/", str(vrm_copy), str(tmp), str(shots)],
                             cwd=REPO, capture_output=True, text=True, timeout=240)
        phases: dict[str, list] = {}
        for line in out.stdout.splitlines():
            if line.startswith("{"):
                m = json.loads(line)
                phases.setdefault(m["phase"], []).append(m)
        # the download route, by hand: a finished recording by name, nothing else
        rec = phases["recording"][0]["rec"] if "recording" in phases else None
        http = {}
        for key, path in (("ok", rec["url"] if rec else "/recordings/x.bvh"), ("traversal", "/recordings/../index.html"),
                          ("encoded", "/recordings/..%2f..%2fetc%2fpasswd"), ("abs", "/recordings//etc/passwd"),
                          ("unknown", "/recordings/a0_19990101-000000.bvh")):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=5) as r:
                    http[key] = (r.status, r.headers.get("Content-Disposition"), r.read())
            except urllib.error.HTTPError as e:
                http[key] = (e.code, None, b"")
    finally:
        server.terminate()
        server.wait(20)
    return {"phases": phases, "stdout": out.stdout[-3000:], "stderr": out.stderr[-3000:], "http": http, "tmp": tmp,
            "shots": shots, "log": (tmp / "live.log").read_text()}


def test_the_page_ran_every_phase_without_errors(run):
    ph = run["phases"]
    assert "fail" not in ph, (ph.get("fail"), run["stderr"])
    assert ph["done"][0]["ok"], run["stdout"]
    err = ph["errors"][0]
    assert err["page_errors"] == [] and err["console_errors"] == []


def test_bones_match_the_stream_for_both_vrm_versions_and_the_file_input(run):
    rbs = run["phases"]["readback"]
    seen = set()
    for rb in rbs:
        st = rb["styled"]
        assert rb["frame"] is not None and rb["frame"]["seq"] == st["seq"], rb["label"]
        q_page, hips_page = page_to_unity(st)
        q_exp, hips_exp = expected(rb["frame"]["rot"], rb["frame"]["root"])
        err = quat_err(q_page, q_exp)
        if rb["in_place"]:  # "in place" takes the ground-plane travel off: the height stays
            hips_exp = hips_exp * [0, 1, 0]
        print(f"{rb['label']}: VRM {st['version']} ({st['name']}), seq {st['seq']}: max bone rotation error {err:.2e}, "
              f"hips {np.abs(hips_page - hips_exp).max():.2e} m")
        assert err < 1e-3, rb["label"]
        assert np.abs(hips_page - hips_exp).max() < 1e-3  # metres (the sent root is rounded to 0.001 cm)
        seen.add((st["version"], st["name"]))
        # the skinned avatar's joints stand where the styled skeleton's do (same bone lengths)
        if rb["mode"] == "avatar":
            sticks = np.array(rb["sticks"]["styled"])
            world = np.array([st["world"][b] for b in BONES])
            assert np.abs(world - sticks).max() < 0.5, rb["label"]  # cm
        if rb["input"] is not None:  # two avatars: the input one follows in_rot
            qi, _ = page_to_unity(rb["input"])
            qi_exp, _ = expected(rb["frame"]["in_rot"], rb["frame"]["in_root"])
            assert quat_err(qi, qi_exp) < 1e-3
    assert {("1", "mannequin.vrm"), ("0", "mannequin_vrm0.vrm"), ("1", "my_avatar.vrm"), ("0", "dropped.vrm")} <= seen
    assert run["phases"]["vrm_file"][0]["vrm"] == {"name": "my_avatar.vrm", "version": "1", "bones": 21, "error": None}


def test_sticks_remain_a_view(run):
    v = run["phases"]["views"][0]["views"]
    assert v["sticks"] == {"inputSticks": True, "styledSticks": True, "styledAvatar": False, "inputAvatar": False}
    assert v["avatar"] == {"inputSticks": True, "styledSticks": False, "styledAvatar": True, "inputAvatar": False}
    assert v["avatars"] == {"inputSticks": False, "styledSticks": False, "styledAvatar": True, "inputAvatar": True}


def test_contact_dots_lie_under_the_avatars_feet(run):
    c = run["phases"]["contacts"][0]
    feet = np.array([c["world"][b] for b in ("leftFoot", "leftToes", "rightFoot", "rightToes")])  # cm
    for dot in c["dots"]:
        d = np.hypot(feet[:, 0] - dot[0], feet[:, 2] - dot[2]).min()  # on the floor plane
        assert d < 1.0, (dot, feet)


def test_renders_no_faster_than_frames_arrive(run):
    rc = run["phases"]["render_cap"][0]
    print(rc)
    assert rc["frames"] > 10  # 3 s of the stream (a software-rendered page on a busy machine takes fewer than 60/s)
    assert rc["renders"] <= rc["frames"] + 2


def test_recording_from_the_page_loads_in_bvhio_the_project_reader_and_threejs(run):
    bvhio = pytest.importorskip("bvhio")
    r = run["phases"]["recording"][0]
    assert r["shown"].startswith("recording ") and r["name"] in r["shown"]
    assert r["rec"]["file"] == r["name"] == r["suggested"] and r["link_text"] == "download"
    assert r["rec"]["frames"] >= 30  # about 2 s at up to 60 fps
    saved = Path(r["saved"])
    text = saved.read_text()
    mo = read_bvh(saved)
    # written at the avatar's frame rate as the server measures it (the demo's 60 fps, less on a busy machine)
    assert mo.num_frames == r["rec"]["frames"] and 30.0 < mo.fps < 61.0
    root = bvhio.readAsHierarchy(str(saved))
    assert len(root.layout()) == 21 and len(root.Keyframes) == r["rec"]["frames"]
    assert r["bvh"]["error"] is None and r["bvh"]["bones"] >= 21
    assert r["bvh"]["duration"] == pytest.approx((r["rec"]["frames"] - 1) / mo.fps, abs=0.01)
    assert run["http"]["ok"][0] == 200 and run["http"]["ok"][2].decode() == text
    assert run["http"]["ok"][1] == f'attachment; filename="{r["name"]}"'


def test_download_route_serves_no_other_path(run):
    for key in ("traversal", "encoded", "abs", "unknown"):
        assert run["http"][key][0] == 404, key


def test_blend_add_remove_and_outputs_from_the_page(run):
    b = run["phases"]["blend"][0]
    assert b["style"] == "old*0.70+proud*0.30" and b["ack"]["w"] == pytest.approx(0.3)
    a = run["phases"]["avatars"][0]
    assert a["before"] == 1 and a["added"] == "a1" and a["after"] == ["a0"]
    assert "ZeroMQ PUB tcp://127.0.0.1:" in a["outputs_text"] and "VMC/OSC udp://127.0.0.1:" in a["outputs_text"]


def test_bad_record_messages_get_one_line_errors(run):
    errs = run["phases"]["bad_controls"][0]["errors"]
    assert len(errs) == 5 and all("\n" not in e for e in errs)
    assert "avatar names are" in errs[0] and "'on' must be true or false" in errs[1]
    assert "no avatar 'nobody'" in errs[2] and "not recording" in errs[3] and "unknown field(s) path" in errs[4]


def test_screenshots_of_two_styles(run):
    a, b = (run["shots"] / f"viewer_vrm_{s}.png" for s in ("old", "proud"))
    assert a.stat().st_size > 20_000 and b.stat().st_size > 20_000 and a.read_bytes() != b.read_bytes()
