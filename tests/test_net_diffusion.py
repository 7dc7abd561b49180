"""Noise schedule and the DDPM / DDIM samplers behind one interface."""
import pytest
import torch

from umsd_live.model.net.diffusion import DDIMScheduler, DDPMScheduler, NoiseSchedule, make_alpha_bar, make_scheduler

from floats import assert_close_ulps, assert_same_bits


@pytest.mark.parametrize("kind", ["cosine", "linear"])
def test_alpha_bar_decreasing_in_unit_interval(kind):
    ab = make_alpha_bar(1000, kind)
    assert ab.shape == (1000,) and ab.dtype == torch.float64
    assert (ab[1:] < ab[:-1]).all() and ab[0] < 1 and ab[0] > 0.99 and ab[-1] > 0
    assert ab[-1] < 1e-3  # the last step is (almost) pure noise


def test_cosine_keeps_signal_longer_than_linear():
    cos, lin = make_alpha_bar(1000, "cosine"), make_alpha_bar(1000, "linear")
    assert cos[500] > 2 * lin[500]  # why cosine: mid-range steps keep signal to learn from


def test_q_sample_statistics():
    s = NoiseSchedule()
    x0 = torch.full((20000, 1), 2.0)
    t = torch.full((20000,), 300)
    xt = s.q_sample(x0, t, torch.randn(20000, 1, generator=torch.Generator().manual_seed(0)))
    ab = s.alpha_bar[300].item()
    assert abs(xt.mean().item() - 2 * ab ** 0.5) < 0.03
    assert abs(xt.var().item() - (1 - ab)) < 0.03


@pytest.mark.parametrize("kind", ["ddpm", "ddim"])
@pytest.mark.parametrize("n", [1, 4, 50])
def test_oracle_x0_is_recovered(kind, n):
    """With a perfect x0 predictor every sampler must land exactly on x0."""
    sched = make_scheduler(kind, NoiseSchedule()).set_timesteps(n)
    g = torch.Generator().manual_seed(0)
    x0 = torch.randn(3, 7, 5, generator=g)
    x = torch.randn(3, 7, 5, generator=g)
    for i, t in enumerate(sched.timesteps):
        out = sched.step(x0, i, x, torch.randn(x.shape, generator=g))
        x = out.prev_sample
        assert_same_bits(out.pred_x0, x0)  # copied bits: the step hands the model's x0 on
    assert (x - x0).abs().max() < 1e-6
    assert len(sched.timesteps) == n and sched.timesteps[0] == 999 and (n == 1 or sched.timesteps[-1] == 0)


def test_ddpm_full_chain_matches_ho_posterior():
    s = NoiseSchedule()
    sched = DDPMScheduler(s).set_timesteps(1000)
    ab = s.alpha_bar.float()
    i = 1000 - 1 - 500  # index of t = 500
    assert int(sched.timesteps[i]) == 500
    x0, xt, z = torch.ones(4), torch.zeros(4), torch.zeros(4)
    beta = 1 - ab[500] / ab[499]
    mean = ab[499].sqrt() * beta / (1 - ab[500]) * x0
    assert torch.allclose(sched.step(x0, i, xt, z).prev_sample, mean, atol=1e-6)
    # the noise enters with the posterior std sqrt(beta~_t)
    var = beta * (1 - ab[499]) / (1 - ab[500])
    got = sched.step(x0, i, xt, torch.ones(4)).prev_sample - mean
    assert torch.allclose(got, var.sqrt().expand(4), atol=1e-6)


def test_ddim_eta0_deterministic_and_eta1_matches_ddpm_std():
    s = NoiseSchedule()
    x0, xt = torch.randn(6), torch.randn(6)
    d0 = DDIMScheduler(s).set_timesteps(10)
    a = d0.step(x0, 3, xt, torch.randn(6)).prev_sample
    b = d0.step(x0, 3, xt, None).prev_sample
    assert_close_ulps(a, b, 4)  # a handful of elementwise ops on the same inputs; noise would add O(1)
    d1 = DDIMScheduler(s, eta=1.0).set_timesteps(10)
    p = DDPMScheduler(s).set_timesteps(10)
    n1, n2 = torch.zeros(6), torch.ones(6)
    sd_ddim = d1.step(x0, 3, xt, n2).prev_sample - d1.step(x0, 3, xt, n1).prev_sample
    sd_ddpm = p.step(x0, 3, xt, n2).prev_sample - p.step(x0, 3, xt, n1).prev_sample
    assert torch.allclose(sd_ddim, sd_ddpm, atol=1e-6)


def test_explicit_few_step_list_and_bad_lists():
    sched = DDIMScheduler(NoiseSchedule()).set_timesteps(timesteps=[999, 600, 200])
    assert sched.timesteps.tolist() == [999, 600, 200]
    for bad in ([], [10, 20], [1000], [5, 5]):
        with pytest.raises(ValueError, match="timesteps"):
            sched.set_timesteps(timesteps=bad)
    with pytest.raises(ValueError, match="num_inference_steps"):
        sched.set_timesteps(0)
    with pytest.raises(ValueError, match="noise"):
        DDPMScheduler(NoiseSchedule()).set_timesteps(4).step(torch.zeros(2), 0, torch.zeros(2), None)
    with pytest.raises(ValueError, match="sampler"):
        make_scheduler("euler", NoiseSchedule())


@pytest.mark.parametrize("ts", [[999], [999, 499], [999, 749, 499, 249]])
def test_ddim_step_coefficients_equal_step(ts):
    sched = DDIMScheduler(NoiseSchedule(1000, "cosine")).set_timesteps(timesteps=ts)
    g = torch.Generator().manual_seed(0)
    x0, x = torch.randn(3, 5, 88, generator=g), torch.randn(3, 5, 88, generator=g)
    for i in range(len(ts)):
        c0, c1 = sched.step_coefficients(i)
        ref = sched.step(x0, i, x).prev_sample
        assert (c0 * x0 + c1 * x - ref).abs().max().item() < 1e-5
    assert sched.step_coefficients(len(ts) - 1) == (1.0, 0.0)
    with pytest.raises(ValueError, match="eta = 0"):
        DDIMScheduler(NoiseSchedule(1000, "cosine"), eta=1.0).set_timesteps(2).step_coefficients(0)


@pytest.mark.parametrize("ts", [[999], [999, 499], [999, 749, 499, 249]])
def test_sample_loop_with_fused_steps_is_the_ddim_chain(ts):
    """The one K-step loop: with `fused_step` and `fused_coefficients` it runs the DDIM chain of
    `sched.step`, hands each step index its own carried state and returns the K new ones."""
    from umsd_live.model.net.diffusion import fused_step, sample_loop

    sched = DDIMScheduler(NoiseSchedule(1000, "cosine")).set_timesteps(timesteps=ts)
    g = torch.Generator().manual_seed(0)
    target, z = torch.randn(2, 5, 88, generator=g), torch.randn(2, 5, 88, generator=g)
    pred = lambda x, t: 0.5 * x + target * (t / 1000)  # noqa: E731 - a stand-in network depending on x and t
    seen = []

    def denoise(k, t, x, st):
        seen.append((k, t, st))
        return pred(x, t), st + 1

    coefs = sched.fused_coefficients()
    assert coefs == [sched.step_coefficients(k) for k in range(len(ts))]
    x, x0, new = sample_loop(denoise, lambda x0, k, x: fused_step(x0, x, coefs[k]), z, ts, [10 * k for k in range(len(ts))])
    assert seen == [(k, t, 10 * k) for k, t in enumerate(ts)] and new == [10 * k + 1 for k in range(len(ts))]
    ref = z
    for k, t in enumerate(ts):  # the same chain written out with the scheduler's own step
        ref_x0 = pred(ref, t)
        ref = sched.step(ref_x0, k, ref).prev_sample
    assert_same_bits(x, x0)  # the last step (c_x = 0) hands x0 on as it is
    assert (x - ref).abs().max().item() < 1e-5
    with pytest.raises(ValueError, match="states"):
        sample_loop(denoise, lambda x0, k, x: x0, z, ts, [0] * (len(ts) + 1))


def test_student_config_round_trip_and_legacy_extras():
    from umsd_live.model.net.diffusion import StudentConfig, default_timesteps

    sc = StudentConfig.default((4, 1, 2), 1000, "cosine")
    assert sc.ks == (1, 2, 4) and sc.timesteps_for(2) == default_timesteps(2) == [999, 500] and sc.timesteps_for(3) is None
    assert StudentConfig.from_dict(sc.to_dict()) == sc
    legacy = {"1": [999], "2": [999, 500], "4": [999, 749, 500, 250]}  # the committed student's extras
    assert StudentConfig.from_legacy(legacy) == sc
    for bad in ({"2": [999]}, {"1": [999], "2": [500, 999]}):
        with pytest.raises(ValueError):
            StudentConfig.from_legacy(bad)
    with pytest.raises(ValueError, match="schedule"):
        StudentConfig(((999,),), 1000, "quadratic")
