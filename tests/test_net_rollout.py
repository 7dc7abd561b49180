"""Rollout fine-tuning (model/net/rollout.py): the chain it trains is exactly the chain the
runtime streams window by window (runtime/engine.py's WindowEngine, both paths), its
acceleration term measures what it says, and `umsd distill --rollout --init` fine-tunes a
distilled student, resumes exactly and exports."""
import argparse

import numpy as np
import pytest
import torch

from umsd_live.model.net import distill
from umsd_live.model.net.config import UMSDConfig
from umsd_live.model.net.denoiser import UMSDNet
from umsd_live.model.net.diffusion import default_timesteps
from umsd_live.model.net.losses import MODEL_FPS, joint_acceleration, joint_velocity
from umsd_live.model.net.rollout import sample_chain
from umsd_live.runtime.engine import frame_noise

from test_net_distill import _distill, teacher  # noqa: F401 (the tiny real-data teacher fixture)
from test_stream_engine import _stream_features

from floats import assert_close_ulps, same_bits

torch.set_num_threads(1)


@pytest.mark.parametrize("K,hop,la", [(1, 1, 0), (2, 1, 1), (2, 4, 2), (4, 2, 0)])
def test_rollout_is_the_streamed_chain(K, hop, la):
    torch.manual_seed(0)
    net = UMSDNet(UMSDConfig(d_model=16, d_state=4, n_heads=2, d_time=8)).eval()
    T, D = 23, 88
    content = torch.randn(T, D)
    style = torch.randn(1, 17, 63)
    ts = default_timesteps(K, net.config.diffusion_steps)
    with torch.no_grad():
        cache = net.encode_style(style)
        got = sample_chain(net, frame_noise(5, 0, T, D)[None], content[None], cache, ts, hop, la)[0]
    for fast in (False, True):  # the runtime, window by window, on its eager and its fast path
        want = _stream_features(net, content, cache, ts, hop, la, 5, sizes=[1, 3, 7, 2], fast=fast)
        assert got.shape == want.shape == (T, D)
        assert (got - want).abs().max().item() < 1e-5


def test_rollout_gradients_pass_through_the_first_step():
    """Training the chain, not each step alone: the loss on the final x0 reaches the parameters
    through step 1's prediction too (detaching it changes the gradient)."""
    from umsd_live.model.net.diffusion import DDIMScheduler, NoiseSchedule

    torch.manual_seed(1)
    net = UMSDNet(UMSDConfig(d_model=16, d_state=4, n_heads=2, d_time=8)).train()
    batch = {"z": torch.randn(2, 12, 88), "content": torch.randn(2, 12, 88), "style": torch.randn(2, 9, 63),
             "style_mask": torch.ones(2, 9, dtype=torch.bool)}
    ts = default_timesteps(2, 1000)

    def grads(detach_first: bool):
        net.zero_grad()
        if detach_first:  # the same chain by hand, step 1's x0 cut from the graph
            sched = DDIMScheduler(NoiseSchedule(1000, net.config.schedule))
            sched.set_timesteps(timesteps=ts)
            cache = net.encode_style(batch["style"], batch["style_mask"])
            x = batch["z"]
            x0 = net(x, torch.full((2,), ts[0]), batch["content"], cache, hop=1, lookahead=1).detach()
            x = sched.step(x0, 0, x).prev_sample
            x0 = net(x, torch.full((2,), ts[1]), batch["content"], cache, hop=1, lookahead=1)
        else:
            cache = net.encode_style(batch["style"], batch["style_mask"])
            x0 = sample_chain(net, batch["z"], batch["content"], cache, ts, 1, 1)
        x0.abs().mean().backward()
        return torch.cat([p.grad.flatten() for p in net.parameters()])

    g_full, g_cut = grads(False), grads(True)
    assert torch.isfinite(g_full).all()
    assert (g_full - g_cut).abs().max().item() > 1e-6


def test_velocity_and_acceleration_units():
    # a joint moving as p(t) = 50 t^2 cm (t in s): velocity 100 t cm/s = t m/s, acceleration 1 m/s^2
    t = np.arange(10) / MODEL_FPS
    p = torch.tensor(50.0 * t ** 2, dtype=torch.float64).view(1, 10, 1, 1).expand(1, 10, 2, 3)
    acc = joint_acceleration(p)
    assert acc.shape == (1, 8, 2, 3)
    assert torch.allclose(acc, torch.ones_like(acc), atol=1e-9)
    vel = joint_velocity(p)  # forward differences: v at the midpoints (k + 0.5) / fps
    assert torch.allclose(vel[0, :, 0, 0], torch.tensor((np.arange(9) + 0.5) / MODEL_FPS), atol=1e-9)


def test_rollout_finetune_resumes_exactly_and_exports(teacher, tmp_path, monkeypatch):  # noqa: F811
    monkeypatch.setenv("UMSD_CACHE", str(tmp_path / "cache"))
    assert _distill(teacher, tmp_path / "base", "--train-steps", "2") == 0
    init = str(tmp_path / "base" / "last.pt")
    pool = str(tmp_path / "base" / "pool.pt")
    common = ("--init", init, "--pool-from", pool, "--rollout", "--acc-weight", "0.05", "--train-steps", "3")
    assert _distill(teacher, tmp_path / "a", *common) == 0
    assert _distill(teacher, tmp_path / "b", *common, "--stop-at", "2") == 0
    assert _distill(teacher, tmp_path / "b", *common, "--resume", "--export", str(tmp_path / "s.pt")) == 0
    a = torch.load(tmp_path / "a" / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "b" / "last.pt", weights_only=True)
    base = torch.load(init, weights_only=True)["model"]
    assert a["step"] == b["step"] == 3
    moved = 0
    # same batches and ops after the resume: identical on one CPU; 64 float32 ulps of each
    # tensor's size leave room for MKL's alignment-dependent gemm in the last steps, while a wrong
    # resume (another batch, a lost Adam moment) moves weights by about the learning rate
    for k, v in a["model"].items():
        assert_close_ulps(v, b["model"][k], 64, what=k)
        moved += not same_bits(v, base[k])  # a tensor training did not touch keeps the init's bits
    assert moved > 0  # it trained from the init, and changed it
    from umsd_live.model.net.checkpoint import load_checkpoint_obj
    obj = load_checkpoint_obj(tmp_path / "s.pt")[3]
    assert obj["distill"]["rollout"] is True and obj["distill"]["acc_weight"] == 0.05


def test_rollout_loss_terms_add_up(teacher):  # noqa: F811
    from umsd_live.model.net.checkpoint import load_checkpoint
    from umsd_live.model.net.rollout import rollout_loss

    net, cfg, norm = load_checkpoint(teacher / "teacher.pt")
    torch.manual_seed(2)
    batch = {"z": torch.randn(3, 30, 88), "content": torch.randn(3, 30, 88), "style": torch.randn(3, 20, 63),
             "style_mask": torch.ones(3, 20, dtype=torch.bool)}
    batch["x0"] = batch["content"] * 0.5
    rng = np.random.default_rng(0)
    loss, terms = rollout_loss(net, norm, batch, distill.student_plan(cfg.diffusion_steps), rng, 0.05)
    want = terms["feat"] + terms["pos"] + terms["vel"] + 0.05 * terms["acc"]
    assert abs(loss.item() - want) < 1e-5 * max(1.0, want)
    assert terms["K"] in (1, 2, 4) and terms["hop"] in (1, 2, 4, 8) and terms["lookahead"] in (0, 1, 2, 4)
    assert min(terms["feat"], terms["pos"], terms["vel"], terms["acc"]) > 0
