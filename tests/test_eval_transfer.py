"""`umsd transfer` on real BVH files with a tiny randomly initialised checkpoint: the output
opens in bvhio, keeps the content's path, handles other rigs / rates / short clips, and
bad input is a clear error (exit 2, message naming the file)."""
from dataclasses import replace

import bvhio
import numpy as np
import pytest
import torch

from umsd_live.model.eval.transfer import (MIN_STYLE_FRAMES, ModelTransfer, apply_root, load_model, pad_frames,
                                           sample_features)
from umsd_live.model.motion.bvh import read_bvh, write_bvh
from umsd_live.model.motion.features import D_ROT, encode, style_positions
from umsd_live.model.motion.reader import read_canonical
from umsd_live.model.net.checkpoint import save_checkpoint
from umsd_live.model.net.config import UMSDConfig
from umsd_live.model.net.denoiser import UMSDNet
from umsd_live.runtime.cli import main

from floats import assert_same_bits

torch.set_num_threads(1)
WALK = "dataset-2_walk_normal_008.bvh"  # validation walk, 255 frames
OLD = "dataset-1_bye_old_001.bvh"  # validation "old" clip of another content


@pytest.fixture(scope="module")
def tiny_ckpt(tmp_path_factory, motion_dataset):
    cfg = UMSDConfig(d_model=16, d_state=4, n_heads=2, d_time=8, n_msm=1, window=60)
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_checkpoint(path, UMSDNet(cfg), cfg, motion_dataset.stats.to_dict(), 0)
    return path


def _bvhio_frames(path):
    root = bvhio.readAsHierarchy(str(path))
    names = [j.Name for j, _, _ in root.layout()]
    hips = []
    n = len(root.Keyframes)
    for f in range(n):
        root.loadPose(f)
        hips.append(list(root.PositionWorld))
    return names, n, np.array(hips)


def test_transfer_cli_bvh_opens_in_bvhio_and_keeps_the_path(tiny_ckpt, bandai_d1, bandai_d2, tmp_path, capsys):
    out, png = tmp_path / "o.bvh", tmp_path / "o.png"
    rc = main(["transfer", "--content", str(bandai_d2 / WALK), "--style", str(bandai_d1 / OLD), "--out", str(out),
               "--sampling-steps", "2", "--checkpoint", str(tiny_ckpt), "--png", str(png)])
    assert rc == 0, capsys.readouterr().err
    said = capsys.readouterr().out
    assert "255 frames at 30 fps" in said and "the offline teacher, 2 DDIM steps" in said  # a teacher checkpoint
    names, n, hips = _bvhio_frames(out)
    assert n == 255 and len(names) == 21 and names[0] == "Hips"
    content = read_canonical(bandai_d2 / WALK)
    # the content's ground path, to float32 integration error over 8.5 s
    np.testing.assert_allclose(hips[:, [0, 2]], content.root_pos[:, [0, 2]], atol=0.05)
    ours = read_bvh(out)
    assert ours.frame_time == pytest.approx(1 / 30, rel=1e-5)
    assert png.stat().st_size > 20_000


def test_root_modes_differ_only_in_root(tiny_ckpt, motion_dataset):
    model, cfg, stats = load_model(tiny_ckpt)
    i, j = motion_dataset.indices("val")[:2]
    c = motion_dataset.features[i].vector()[:80]
    s = motion_dataset.clip_tensors(j)[1].numpy()[:50]
    fn = ModelTransfer(model, stats, steps=2, seed=3, root="content")
    a = fn(c, s, motion_dataset.clips[i], motion_dataset.clips[j])
    b = fn.with_root("model")(c, s, motion_dataset.clips[i], motion_dataset.clips[j])  # no second sampling
    assert len(fn.raw) == 1
    # copied bits: apply_root copies columns of the one shared sample (or of the content)
    assert_same_bits(a[:, :D_ROT], b[:, :D_ROT])
    assert_same_bits(a[:, D_ROT:D_ROT + 3], c[:, D_ROT:D_ROT + 3])  # content's velocity, yaw rate
    assert_same_bits(a[:, D_ROT + 3], b[:, D_ROT + 3])  # the model's Hips height in both
    assert not np.allclose(b[:, D_ROT:D_ROT + 3], c[:, D_ROT:D_ROT + 3])
    q = a[:, :D_ROT].reshape(len(a), -1, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="root mode"):
        apply_root(a, c, "sideways")


def test_short_clips_are_padded_as_documented(tiny_ckpt, motion_dataset):
    model, cfg, stats = load_model(tiny_ckpt)
    i, j = motion_dataset.indices("val")[:2]
    c = motion_dataset.features[i].vector()[:7]  # shorter than the 60-frame window
    s = motion_dataset.clip_tensors(j)[1].numpy()
    out = sample_features(model, stats, c, s[:1], steps=2, seed=0)  # a one-frame style clip
    assert out.shape == (7, 88) and np.isfinite(out).all()
    padded = sample_features(model, stats, pad_frames(c, cfg.window), np.repeat(s[:1], MIN_STYLE_FRAMES, 0), 2, 0)
    np.testing.assert_allclose(out, padded[:7], atol=1e-5)  # = last frame repeated, output cut back


def test_other_rig_and_rate_round_trip(tiny_ckpt, other_skeletons, bandai_d1, tmp_path, capsys):
    """A 19-joint 100 fps capture: retargeted in, model at 30 fps, written back at 100 fps."""
    src = other_skeletons / "mt19_walk_angry.bvh"
    out = tmp_path / "mt.bvh"
    rc = main(["transfer", "--content", str(src), "--style", str(bandai_d1 / OLD), "--out", str(out),
               "--sampling-steps", "1", "--checkpoint", str(tiny_ckpt)])
    assert rc == 0, capsys.readouterr().err
    n_src = read_bvh(src).num_frames
    m = read_bvh(out)
    assert m.fps == pytest.approx(100.0, rel=1e-4)
    assert n_src - 4 <= m.num_frames <= n_src  # 100 -> 30 -> 100 Hz keeps the span
    assert m.skeleton.names == read_bvh(bandai_d1 / OLD).skeleton.names[1:]  # canonical rig (no joint_Root)


def _write_clip(path, src, frames):
    m = read_bvh(src)
    write_bvh(path, replace(m, rotations=m.rotations[frames], positions=m.positions[frames]))


def test_cli_short_content_and_one_frame_style(tiny_ckpt, bandai_d1, bandai_d2, tmp_path, capsys):
    c, s, out = tmp_path / "c.bvh", tmp_path / "s.bvh", tmp_path / "o.bvh"
    _write_clip(c, bandai_d2 / WALK, slice(0, 10))
    _write_clip(s, bandai_d1 / OLD, slice(40, 41))
    assert main(["transfer", "--content", str(c), "--style", str(s), "--out", str(out), "--sampling-steps", "2",
                 "--checkpoint", str(tiny_ckpt)]) == 0, capsys.readouterr().err
    assert read_bvh(out).num_frames == 10


BAD_RIG = """HIERARCHY
ROOT Base
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Arm
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 0 0 0 0 0 0 0 0
0 0 0 0 0 0 10 0 0
"""


def test_bad_inputs_are_clear_errors(tiny_ckpt, bandai_d1, bandai_d2, tmp_path, capsys):
    walk, old, out = str(bandai_d2 / WALK), str(bandai_d1 / OLD), str(tmp_path / "o.bvh")
    rig = tmp_path / "crane.bvh"
    rig.write_text(BAD_RIG)
    assert main(["transfer", "--content", str(rig), "--style", old, "--out", out,
                 "--checkpoint", str(tiny_ckpt)]) == 2
    err = capsys.readouterr().err
    assert "crane.bvh" in err and "canonical skeleton" in err and "Traceback" not in err
    broken = tmp_path / "broken.pt"
    broken.write_bytes(tiny_ckpt.read_bytes()[:5000])  # truncated
    assert main(["transfer", "--content", walk, "--style", old, "--out", out, "--checkpoint", str(broken)]) == 2
    err = capsys.readouterr().err
    assert "broken.pt" in err and "not a readable checkpoint" in err
    assert main(["transfer", "--content", str(tmp_path / "nope.bvh"), "--style", old, "--out", out,
                 "--checkpoint", str(tiny_ckpt)]) == 2
    assert "not found" in capsys.readouterr().err
    garbled = tmp_path / "garbled.bvh"
    garbled.write_text(BAD_RIG.replace("0 0 0 0 0 0 10 0 0", "0 0 zero 0 0 0 10 0 0"))
    assert main(["transfer", "--content", walk, "--style", str(garbled), "--out", out,
                 "--checkpoint", str(tiny_ckpt)]) == 2
    assert "garbled.bvh:" in capsys.readouterr().err
    assert not (tmp_path / "o.bvh").exists()


def test_features_path_matches_dataset(motion_dataset, bandai_d2):
    """transfer reads a file exactly as the dataset did (the model sees the same numbers)."""
    i = next(k for k, c in enumerate(motion_dataset.clips) if c.path.endswith(WALK))
    f = encode(read_canonical(bandai_d2 / WALK))
    np.testing.assert_allclose(f.vector(), motion_dataset.features[i].vector(), atol=1e-5)
    sp = style_positions(f).reshape(len(f.rot), -1)
    np.testing.assert_allclose(sp, motion_dataset.clip_tensors(i)[1].numpy(), atol=1e-4)
