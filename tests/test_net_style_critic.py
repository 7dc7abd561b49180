"""The style critic of `umsd distill --style-weight` (model/net/style_critic.py) on real clips:
it learns to tell the walks' two styles apart, is frozen, leaves unlabelled rows out, passes
gradients to the student's output, and the distillation run that uses it logs and records it."""
import argparse

import numpy as np
import pytest
import torch

from umsd_live.model.motion.dataset import load_dataset
from umsd_live.model.motion.sampler import WindowSampler
from umsd_live.model.net import distill
from umsd_live.model.net.checkpoint import load_checkpoint
from umsd_live.model.net.style_critic import (CriticConfig, critic_loss, load_critic, save_critic, style_weights,
                                              train_critic)

from test_net_distill import _distill, teacher  # noqa: F401  (the module's tiny teacher fixture)

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def trained(teacher):  # noqa: F811
    _, _, norm = load_checkpoint(teacher / "teacher.pt")
    ds = load_dataset(teacher / "data", progress=False)
    cfg = CriticConfig(n_styles=len(ds.styles), width=32, steps=150, batch=16)
    net, report = train_critic(ds, norm, 30, cfg, progress=False)
    return ds, norm, net, report


def test_the_critic_tells_old_from_normal_walks_and_is_frozen(trained, tmp_path):
    ds, norm, net, report = trained
    b = WindowSampler(ds, "train", 30, seed=3).sample(64)
    keep = b.mask.all(1)
    with torch.no_grad():
        pred = net(norm.norm_motion(b.motion[keep])).argmax(-1)
    acc = float((pred == b.style_label[keep]).float().mean())
    print(f"critic accuracy on training windows: {acc:.2f}, validation: {report['val']}")
    assert acc > 0.8  # two styles: chance is 0.5
    assert set(pred.tolist()) <= {ds.styles.index("old"), ds.styles.index("normal")}
    assert not any(p.requires_grad for p in net.parameters()) and not net.training
    save_critic(tmp_path / "c.pt", net, report)
    again = load_critic(tmp_path / "c.pt")
    x = norm.norm_motion(b.motion[:4])
    torch.testing.assert_close(again(x), net(x), rtol=1e-5, atol=1e-5)  # the same weights back
    w = style_weights(ds)
    assert w[ds.styles.index("old")] > 0 and w[ds.styles.index("normal")] > 0
    assert int((w > 0).sum()) == 2  # styles without a training clip weigh nothing


def test_critic_loss_skips_unlabelled_rows_and_reaches_the_output(trained):
    ds, norm, net, _ = trained
    b = WindowSampler(ds, "train", 30, seed=4).sample(6)
    x = norm.norm_motion(b.motion).clone().requires_grad_(True)
    lab = b.style_label.clone()
    lab[:3] = -1  # teacher rows: no label
    loss = critic_loss(net, x, lab)
    loss.backward()
    assert torch.isfinite(loss) and loss > 0
    assert x.grad[:3].abs().sum() == 0 and x.grad[3:].abs().sum() > 0
    torch.testing.assert_close(loss, torch.nn.functional.cross_entropy(net(x[3:]), lab[3:]))
    none = critic_loss(net, x, torch.full((6,), -1))
    assert float(none.detach()) == 0.0


def test_distill_with_a_style_weight_logs_and_records_it(teacher, tmp_path):  # noqa: F811
    import json

    out = tmp_path / "s"
    assert _distill(teacher, out, "--train-steps", "10", "--paired-share", "1", "--style-weight", "0.5",
                    "--critic-steps", "20", "--export", str(tmp_path / "s.pt")) == 0
    assert (out / "critic.pt").is_file()  # trained into --out, reused on --resume
    rows = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    assert rows and all(r["style"] > 0 for r in rows)
    obj = torch.load(tmp_path / "s.pt", weights_only=True)
    assert obj["distill"]["style_weight"] == 0.5
    with pytest.raises(ValueError, match="style-weight"):
        _distill(teacher, tmp_path / "t", "--train-steps", "2", "--style-weight", "0.5")  # teacher rows only
    with pytest.raises(ValueError, match="style-weight"):
        _distill(teacher, tmp_path / "n", "--train-steps", "2", "--paired-share", "1", "--style-weight", "-1")
    with pytest.raises(ValueError, match="no such file"):
        _distill(teacher, tmp_path / "c", "--train-steps", "2", "--paired-share", "1", "--style-weight", "0.5",
                 "--critic", str(tmp_path / "missing.pt"))


def _content_clips(ds, norm, free) -> list[int]:
    """The clip each free row's content window came from, found by its first frame in the data."""
    out = []
    for r in norm.denorm_motion(free["content"][:, 0]).numpy():  # (N, 88) raw first frames
        frame = int(np.abs(ds.motion - r).max(1).argmin())
        assert np.abs(ds.motion[frame] - r).max() < 1e-3  # a frame of the data, not a near miss
        out.append(int(np.searchsorted(ds.offsets, frame, side="right")) - 1)
    return out


def test_free_rows_pair_any_content_with_another_style_and_train(teacher, tmp_path):  # noqa: F811
    """--free-share: unpaired rows hold the content as x0 (copied bits), a target style other than
    the content's, flagged FREE; merged pools keep the flags; a run with them trains and exports."""
    import json

    from umsd_live.model.net.paired_pool import FREE, LABEL, build_free_rows, merge_pools

    _, _, norm = load_checkpoint(teacher / "teacher.pt")
    ds = load_dataset(teacher / "data", progress=False)
    free = build_free_rows(norm, ds, 12, 30, 0)
    assert free["x0"].shape == (12, 30, 88) and free[FREE].all() and (free["x0"] == free["content"]).all()
    assert set(free[LABEL].tolist()) == {ds.styles.index("old"), ds.styles.index("normal")}
    assert all(torch.isfinite(v.float()).all() for v in free.values())
    # the content's clip is never of the target style
    for clip, label in zip(_content_clips(ds, norm, free), free[LABEL].tolist()):
        assert ds.styles.index(ds.clips[clip].style) != label
    merged = merge_pools({k: v[:3] for k, v in free.items() if k not in (FREE, LABEL)}, free)
    assert merged[FREE].tolist() == [False] * 3 + [True] * 12 and merged[LABEL][:3].tolist() == [-1] * 3
    out = tmp_path / "f"
    assert _distill(teacher, out, "--train-steps", "10", "--paired-share", "1", "--style-weight", "0.5",
                    "--critic-steps", "20", "--free-share", "0.5", "--export", str(tmp_path / "f.pt")) == 0
    assert torch.load(out / "free_pool.pt", weights_only=True)[FREE].all()
    rows = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    assert rows and all(r["style"] > 0 and r["feat"] > 0 for r in rows)
    assert torch.load(tmp_path / "f.pt", weights_only=True)["distill"]["free_share"] == 0.5
    for bad, why in ((("--free-share", "0.5"), "needs --style-weight"), (("--free-share", "1"), "free-share")):
        with pytest.raises(ValueError, match=why):
            _distill(teacher, tmp_path / "x", "--train-steps", "2", "--paired-share", "1", *bad)


def test_free_rows_take_a_dataset_1_only_style_on_dataset_1_contents(teacher, tmp_path):  # noqa: F811
    """same_dataset: `proud` has takes in dataset-1 only, so its unpaired rows get dataset-1
    contents; `old` and `normal` (both datasets) get contents of either."""
    from conftest import WALK_FILES, link_walk_clips
    from umsd_live.model.net.paired_pool import LABEL, build_free_rows

    d1 = ["dataset-1_walk_normal_001.bvh", "dataset-1_walk_proud_001.bvh", "dataset-1_run_proud_001.bvh",
          "dataset-1_run_normal_001.bvh"]
    link_walk_clips(tmp_path / "data", list(WALK_FILES) + d1)
    _, _, norm = load_checkpoint(teacher / "teacher.pt")
    ds = load_dataset(tmp_path / "data", progress=False)

    def content_datasets(free) -> dict[str, set]:
        out: dict[str, set] = {}
        for clip, label in zip(_content_clips(ds, norm, free), free[LABEL].tolist()):
            out.setdefault(ds.styles[label], set()).add(ds.clips[clip].dataset)
        return out

    same = content_datasets(build_free_rows(norm, ds, 60, 30, 0))
    assert same["proud"] == {"dataset-1"} and same["normal"] == {"dataset-1", "dataset-2"}
    mixed = content_datasets(build_free_rows(norm, ds, 60, 30, 0, same_dataset=False))
    assert mixed["proud"] == {"dataset-1", "dataset-2"}


def test_an_upper_body_critic_ignores_the_legs_and_the_root_track():
    """body="upper" (`--critic-body upper`): the logits depend on the 13 upper joints' rotations
    only, so the critic asks for nothing that grounding replaces (legs, root path)."""
    from umsd_live.model.net.style_critic import UPPER, StyleCritic

    torch.manual_seed(0)
    net = StyleCritic(CriticConfig(n_styles=3, width=16, body="upper")).eval()
    x = torch.randn(2, 30, 88, requires_grad=True)
    y = x.detach().clone()
    y[..., UPPER:] += torch.randn(2, 30, 88 - UPPER)  # other legs and root track
    torch.testing.assert_close(net(x), net(y))
    net(x).sum().backward()
    assert x.grad[..., UPPER:].abs().sum() == 0 and x.grad[..., :UPPER].abs().sum() > 0
    full = StyleCritic(CriticConfig(n_styles=3, width=16)).eval()
    assert not torch.allclose(full(x), full(y))
    with pytest.raises(ValueError, match="'full' or 'upper'"):
        CriticConfig(n_styles=3, body="legs")
