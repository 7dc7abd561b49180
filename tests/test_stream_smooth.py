"""The style-offset filter (Stylizer._smooth): the measured gains of the one-pole cascade are its
analytic ones, a constant offset passes unchanged, and q / -q on the input are one rotation."""
import numpy as np
import pytest

from umsd_live.model.motion import quat_np as qn
from umsd_live.model.motion.skeleton import NUM_JOINTS
from umsd_live.runtime.stream import StreamSettings, StreamState, Stylizer, student_checkpoint_path

from floats import assert_same_bits

pytestmark = pytest.mark.skipif(not student_checkpoint_path().is_file(), reason="no committed student checkpoint")
FPS = 30.0


@pytest.fixture(scope="module")
def stylizer():
    return Stylizer.from_checkpoint()


def _offsets(angle: np.ndarray) -> np.ndarray:
    """Rotations by angle (n,) radians about x, on every joint: (n, J, 4)."""
    q = np.zeros((len(angle), NUM_JOINTS, 4))
    q[..., 0] = np.cos(angle / 2)[:, None]
    q[..., 1] = np.sin(angle / 2)[:, None]
    return q


def _filter(sty, settings, off, frames_per_call=1):
    sty.settings = settings
    st = StreamState(engine=None)
    out = []
    for a in range(0, len(off), frames_per_call):
        o, _, st = sty._smooth(st, off[a:a + frames_per_call], np.zeros(len(off[a:a + frames_per_call])))
        out.append(o)
    return np.concatenate(out)


def _gain(tau: float, stages: int, f: float) -> float:
    """Analytic gain at f Hz of the cascade of `stages` one-pole stages."""
    a = 1.0 - np.exp(-1.0 / (FPS * tau)) if tau > 0 else 1.0
    return float(abs(a / (1.0 - (1.0 - a) * np.exp(-2j * np.pi * f / FPS))) ** stages)


def _measured_gain(sty, settings, f: float, n: int = 600) -> float:
    amp = np.radians(4.0)
    t = np.arange(n) / FPS
    out = _filter(sty, settings, _offsets(amp * np.sin(2 * np.pi * f * t)))
    assert np.allclose((out * out).sum(-1), 1.0)
    ang = 2 * np.arctan2(out[:, 0, 1], out[:, 0, 0])[120:]  # past the start-up transient
    # amplitude of the f component (least squares on sin / cos): the filter's gain at f
    basis = np.stack([np.sin(2 * np.pi * f * t[120:]), np.cos(2 * np.pi * f * t[120:])], 1)
    coef = np.linalg.lstsq(basis, ang, rcond=None)[0]
    return float(np.hypot(*coef)) / amp


@pytest.mark.parametrize("stages,tau", [(2, 0.055), (2, 0.05), (1, 0.1)])
@pytest.mark.parametrize("f", [1.0, 2.0, 5.0, 10.0])
def test_gain_is_the_cascades(stylizer, stages, tau, f):
    measured = _measured_gain(stylizer, StreamSettings(smooth_s=tau, smooth_stages=stages), f)
    assert measured == pytest.approx(_gain(tau, stages, f), rel=0.02), (measured, _gain(tau, stages, f))


def test_default_keeps_more_style_and_less_jitter_than_one_stage():
    d = StreamSettings()
    assert (d.smooth_stages, d.smooth_s) == (2, 0.055)  # 0.05 before the stage-6 student (its jerk)
    assert _gain(d.smooth_s, d.smooth_stages, 2.0) > _gain(0.1, 1, 2.0) + 0.04  # 0.69 vs 0.63
    assert _gain(d.smooth_s, d.smooth_stages, 15.0) < _gain(0.1, 1, 15.0) - 0.05  # 0.09 vs 0.17


def test_constant_offset_and_sign_flips_pass_unchanged(stylizer):
    off = _offsets(np.full(40, np.radians(20.0)))
    flipped = off.copy()
    flipped[1::2] *= -1  # the same rotations, every other one written as -q
    for fpc in (1, 3):  # one grid frame per call, or several
        out = _filter(stylizer, StreamSettings(), flipped, fpc)
        dots = np.abs((out * off).sum(-1))
        assert dots.min() > 1 - 1e-9


def test_off_is_the_identity(stylizer):
    off = qn.normalize(np.random.default_rng(0).normal(size=(10, NUM_JOINTS, 4)))
    out = _filter(stylizer, StreamSettings(smooth_s=0.0), off)
    assert_same_bits(out, off)  # copied bits: with smoothing off the filter hands its input on


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="smooth_stages"):
        Stylizer.from_checkpoint(settings=StreamSettings(smooth_stages=0))
    with pytest.raises(ValueError, match="smooth_s"):
        Stylizer.from_checkpoint(settings=StreamSettings(smooth_s=float("nan")))
