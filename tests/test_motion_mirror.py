"""The left-right mirror (model/motion/mirror.py) on real clips: every joint lands where the
reflection of its partner is, twice is the identity, the feet swap their contacts, and the
mirrored dataset-1 takes join the data as takes of their own dataset."""
import numpy as np
import pytest
import torch

from umsd_live.model.motion.features import decode
from umsd_live.model.motion.fk import forward_kinematics
from umsd_live.model.motion.mirror import E, PARTNER, mirror_motion, mirror_rotations, mirrored_content, with_mirrored
from umsd_live.model.motion.pairs import candidate_pairs
from umsd_live.model.motion.skeleton import JOINTS, OFFSETS, PARENTS

from conftest import TINY_TEACHER, link_walk_clips

M = np.array([-1.0, 1.0, 1.0])


def _clip(ds, name):
    return next(i for i, c in enumerate(ds.clips) if c.path.endswith(name))


def _fk(mo):
    return forward_kinematics(torch.from_numpy(mo.rot), torch.from_numpy(OFFSETS), PARENTS,
                              torch.from_numpy(mo.root_pos))[0].numpy()


@pytest.mark.parametrize("name", ["dataset-2_wave-left-hand_normal_001.bvh", "dataset-1_walk_old_001.bvh",
                                  "dataset-1_run_angry_001.bvh"])
def test_every_joint_lands_on_its_partners_reflection(motion_dataset, name):
    mo = decode(motion_dataset.features[_clip(motion_dataset, name)])
    mm = mirror_motion(mo)
    p, pm = _fk(mo), _fk(mm)  # (T, J, 3) cm
    # the skeleton's two sides differ by up to 0.04 cm in their rest offsets
    assert np.abs(pm - p[:, PARTNER] * M).max() < 0.1
    assert np.abs(pm[:, JOINTS.index("Hand_R")] - p[:, JOINTS.index("Hand_L")] * M).max() < 0.1
    back = mirror_motion(mm)
    assert np.abs(np.abs((back.rot * mo.rot).sum(-1)) - 1.0).max() < 1e-6  # the same rotations (up to sign)
    np.testing.assert_allclose(back.root_pos, mo.root_pos, atol=1e-9)
    assert np.allclose(np.linalg.norm(mm.rot, axis=-1), 1.0)


def test_the_half_turns_keep_each_joint_near_the_datas_own_rotations(motion_dataset):
    """E's twist choice: mirrored rotations sit near the data's mean rotation of each joint (the
    other half turn about a bone would put them 157-180 degrees away)."""
    ds = motion_dataset
    rot = np.concatenate([ds.features[i].rot for i in ds.indices("train")[::7]])  # (F, J, 4)
    ref = rot * np.sign((rot * rot[:1]).sum(-1, keepdims=True) + 1e-12)
    mean = ref.mean(0) / np.linalg.norm(ref.mean(0), axis=-1, keepdims=True)  # (J, 4)
    ang = np.degrees(2 * np.arccos(np.clip(np.abs((mirror_rotations(rot) * mean).sum(-1)), 0, 1))).mean(0)
    assert ang.max() < 60.0, dict(zip(JOINTS, ang.round(1)))
    assert E.shape == (len(JOINTS), 4) and np.allclose(np.abs(E).sum(-1), 1.0)  # half turns about one axis


def test_a_mirrored_walk_plants_the_other_foot(motion_dataset):
    ds = motion_dataset
    m = with_mirrored(ds)
    i = _clip(ds, "dataset-1_walk_old_001.bvh")
    j = next(k for k, c in enumerate(m.clips) if c.path == ds.clips[i].path + "#mirror")
    a, b = ds.contacts[i], m.contacts[j]  # (T, 4): Foot_L, Toes_L, Foot_R, Toes_R
    assert a[:, 0].mean() > 0.2 and a[:, 2].mean() > 0.2
    assert (b == a[:, [2, 3, 0, 1]]).mean() > 0.95
    # style input (root-relative, heading-free positions): the partner's, reflected
    sa = ds.style_pos[ds.offsets[i]:ds.offsets[i + 1]].reshape(-1, len(JOINTS), 3)
    sb = m.style_pos[m.offsets[j]:m.offsets[j + 1]].reshape(-1, len(JOINTS), 3)
    assert np.abs(sb - sa[:, PARTNER] * M).max() < 0.1


def test_mirrored_takes_join_the_training_split_as_their_own_dataset(motion_dataset):
    ds = motion_dataset
    m = with_mirrored(ds)
    src = [i for i in ds.indices("train") if ds.clips[i].dataset == "dataset-1"]
    new = m.clips[len(ds.clips):]
    assert len(new) == len(src) and all(c.dataset == "dataset-1-mirror" and c.split == "train" for c in new)
    assert (m.motion[:ds.offsets[-1]] == ds.motion).all() and m.clips[:len(ds.clips)] == ds.clips  # copied bits
    by_path = {ds.clips[i].path + "#mirror": ds.clips[i] for i in src}
    for c in new:
        o = by_path[c.path]
        assert (c.style, c.take, c.num_frames) == (o.style, o.take, o.num_frames)
        assert c.content == {"walk-left": "walk-right", "walk-right": "walk-left"}.get(o.content, o.content)
    assert mirrored_content("raise-up-left-hand", ds.contents) == "raise-up-right-hand"
    assert mirrored_content("walk", ds.contents) == "walk" and mirrored_content("nod-left", ["nod-left"]) is None
    # time-aligned pairs never join a recorded take to a mirrored one
    for a, b in candidate_pairs(m, "train"):
        assert (m.clips[a].dataset == "dataset-1-mirror") == (m.clips[b].dataset == "dataset-1-mirror")
    assert sum(m.clips[a].dataset == "dataset-1-mirror" for a, _ in candidate_pairs(m, "train")) > 100


D1_WALKS = [f"dataset-1_walk_{s}_001.bvh" for s in ("normal", "old", "proud", "angry", "sad")] + [
    f"dataset-2_walk_{s}_008.bvh" for s in ("normal", "elderly")]  # the teacher's validation batch


def test_distill_paired_mirror_draws_mirrored_takes_and_exports_recorded_ones(tmp_path, monkeypatch):
    import argparse


    from umsd_live.model.motion.dataset import load_dataset
    from umsd_live.model.net import distill, train

    monkeypatch.setenv("UMSD_CACHE", str(tmp_path / "cache"))
    torch.set_num_threads(1)
    data = link_walk_clips(tmp_path / "data", D1_WALKS)
    (tmp_path / "tiny.toml").write_text(TINY_TEACHER)
    p = argparse.ArgumentParser()
    train.add_arguments(p)
    assert train.run(p.parse_args(["--config", str(tmp_path / "tiny.toml"), "--out", str(tmp_path / "t"),
                                   "--data", str(data), "--threads", "1", "--no-progress",
                                   "--export", str(tmp_path / "teacher.pt")])) == 0
    p = argparse.ArgumentParser()
    distill.add_arguments(p)
    assert distill.run(p.parse_args(["--teacher", str(tmp_path / "teacher.pt"), "--out", str(tmp_path / "s"),
                                     "--data", str(data), "--window", "30", "--batch-size", "3", "--threads", "1",
                                     "--pool", "48", "--paired-share", "1", "--paired-dcc", "0", "--paired-mirror",
                                     "--train-steps", "1", "--export", str(tmp_path / "s.pt")])) == 0
    ds = load_dataset(data, progress=False)
    m = with_mirrored(ds)
    assert len(m.clips) > len(ds.clips)
    pool = torch.load(tmp_path / "s" / "paired_pool.pt", weights_only=True)
    obj = torch.load(tmp_path / "s.pt", weights_only=True)
    mean, std = (np.asarray(obj["stats"][k], np.float32) for k in ("motion_mean", "motion_std"))
    first = pool["content"][:, 0].numpy() * std + mean  # (N, 88) each row's first content frame
    owner = np.repeat(np.arange(len(m.clips)), np.diff(m.offsets))
    kinds = []
    for f in first:
        hit = np.flatnonzero(np.abs(m.motion - f).max(1) < 1e-3)
        assert hit.size  # every content window is a recorded or a mirrored take
        kinds.append(m.clips[owner[hit[0]]].dataset)
    assert {"dataset-1", "dataset-1-mirror"} <= set(kinds)
    assert obj["distill"]["paired_mirror"] is True
    for s, clip in obj["style_bank"].items():  # the bank holds recorded clips only
        sp = clip.float().numpy()[0]
        hit = np.flatnonzero(np.abs(m.style_pos - sp).max(1) < 0.25)  # fp16 cm: 0.125 steps above 128
        assert hit.size and all(m.clips[owner[k]].dataset == "dataset-1" for k in hit), s
