"""Checkpoints: weights_only round trip, float16 export, clear errors for corrupt / foreign / other-config files."""
import json

import pytest
import torch

from umsd_live.model.net.checkpoint import (CheckpointError, default_checkpoint_path, export_half, load_checkpoint,
                                  read_checkpoint, save_checkpoint)
from umsd_live.model.net.config import UMSDConfig
from umsd_live.model.net.denoiser import UMSDNet

from floats import assert_close_ulps, assert_same_bits

torch.set_num_threads(1)
STATS = {"motion_mean": [0.0] * 88, "motion_std": [1.0] * 88, "style_mean": [0.0] * 63, "style_std": [1.0] * 63}


def _tiny(**kw):
    return UMSDConfig(d_model=16, d_state=4, n_heads=2, d_time=8, **kw)


def _io():
    g = torch.Generator().manual_seed(0)
    return (torch.randn(1, 12, 88, generator=g), torch.tensor([400]), torch.randn(1, 12, 88, generator=g),
            torch.randn(1, 7, 63, generator=g))


def test_round_trip_weights_only_and_fp16_export(tmp_path):
    c = _tiny()
    torch.manual_seed(0)
    m = UMSDNet(c).eval()
    p = save_checkpoint(tmp_path / "a.pt", m, c, STATS, 17, optimizer=torch.optim.AdamW(m.parameters()).state_dict())
    obj = torch.load(p, weights_only=True)  # plain tensors and python values only
    assert obj["step"] == 17 and obj["config"]["d_model"] == 16
    m2, c2, st = load_checkpoint(p)
    x, t, co, s = _io()
    with torch.no_grad():
        for k, v in m.state_dict().items():  # copied bits: the file stores the tensors themselves
            assert_same_bits(v, m2.state_dict()[k], k)
        # the same weights and ops: identical on one CPU; 64 float32 ulps of the output's size
        # (the widest reduction here, d_model 16 x 4) leave room for MKL's alignment-dependent gemm
        assert_close_ulps(m(x, t, co, s, hop=4, lookahead=2), m2(x, t, co, s, hop=4, lookahead=2), 64)
        info = export_half(p, tmp_path / "h.pt")
        assert info["step"] == 17 and info["bytes"] < p.stat().st_size
        h = torch.load(tmp_path / "h.pt", weights_only=True)
        assert all(v.dtype == torch.float16 for v in h["model"].values() if v.is_floating_point())
        m3, _, _ = load_checkpoint(tmp_path / "h.pt")
        assert next(m3.parameters()).dtype == torch.float32
        err = (m3(x, t, co, s) - m(x, t, co, s)).abs().max().item()
        assert 0 < err < 5e-2  # float16 rounding, not garbage
    assert c2 == c and st.motion_std.shape == (88,)


def test_corrupt_truncated_and_foreign_files(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="bad.pt.*not a readable checkpoint"):
        load_checkpoint(bad)
    c = _tiny()
    p = save_checkpoint(tmp_path / "ok.pt", UMSDNet(c), c, STATS, 1)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    with pytest.raises(CheckpointError, match="cut.pt"):
        load_checkpoint(cut)
    torch.save({"weights": torch.zeros(3)}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not a UMSD checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "missing.pt")


def test_other_config_and_version_name_the_keys(tmp_path):
    c = _tiny()
    p = save_checkpoint(tmp_path / "a.pt", UMSDNet(c), c, STATS, 1)
    with pytest.raises(CheckpointError, match=r"d_model: 16 != 32.*norm: 'layer' != 'instance'"):
        load_checkpoint(p, expect=_tiny(norm="instance").__class__(d_model=32, d_state=4, n_heads=2, d_time=8, norm="instance"))
    obj = read_checkpoint(p)
    obj["model"]["head.weight"] = torch.zeros(5, 16)  # weights that do not fit their config
    del obj["model"]["head.bias"]
    torch.save(obj, tmp_path / "b.pt")
    with pytest.raises(CheckpointError, match=r"missing keys: head.bias.*shape mismatches: head.weight \(5, 16\)"):
        load_checkpoint(tmp_path / "b.pt")
    obj = read_checkpoint(p)
    obj["config"]["n_experts"] = 4  # a config key from another code version
    torch.save(obj, tmp_path / "c.pt")
    with pytest.raises(CheckpointError, match="unknown config keys: n_experts"):
        load_checkpoint(tmp_path / "c.pt")
    obj = read_checkpoint(p)
    obj["format_version"] = 99
    torch.save(obj, tmp_path / "d.pt")
    with pytest.raises(CheckpointError, match="format version 99"):
        load_checkpoint(tmp_path / "d.pt")


def test_default_checkpoint_path(monkeypatch, tmp_path):
    monkeypatch.delenv("UMSD_CHECKPOINT", raising=False)
    p = default_checkpoint_path()
    assert p.parts[-3:] == ("model", "checkpoints", "default.pt")
    monkeypatch.setenv("UMSD_CHECKPOINT", str(tmp_path / "x.pt"))
    assert default_checkpoint_path() == tmp_path / "x.pt"


def test_committed_default_loads_without_flags(monkeypatch):
    monkeypatch.delenv("UMSD_CHECKPOINT", raising=False)
    p = default_checkpoint_path()
    if not p.is_file():
        pytest.skip("model/checkpoints/default.pt not trained yet")
    assert p.stat().st_size < 30 * 2 ** 20
    m, c, st = load_checkpoint()
    x, t, co, s = _io()
    with torch.no_grad():
        y = m(x, t, co, s, hop=8, lookahead=4)
    assert y.shape == (1, 12, 88) and torch.isfinite(y).all()
    meta = p.with_suffix(".json")
    if meta.is_file():
        assert json.loads(meta.read_text())["config"]["d_model"] == c.d_model


def test_student_config_saved_and_older_extras_converted(tmp_path):
    from umsd_live.model.net.checkpoint import student_config_of
    from umsd_live.model.net.diffusion import StudentConfig

    c = _tiny()
    m = UMSDNet(c).eval()
    sc = StudentConfig.default((1, 2, 4), c.diffusion_steps, c.schedule)
    obj = torch.load(save_checkpoint(tmp_path / "s.pt", m, c, STATS, 3, student=sc), weights_only=True)
    assert obj["student"] == sc.to_dict() and student_config_of(obj) == sc
    old = torch.load(save_checkpoint(tmp_path / "o.pt", m, c, STATS, 3,
                                     student_timesteps={str(k): sc.timesteps_for(k) for k in sc.ks}), weights_only=True)
    assert student_config_of(old) == sc  # an older student's untyped extras, converted on load
    assert student_config_of(torch.load(save_checkpoint(tmp_path / "t.pt", m, c, STATS, 3), weights_only=True)) is None
    with pytest.raises(CheckpointError, match="student"):
        student_config_of({**obj, "student": {"timesteps": [[5, 9]], "diffusion_steps": 1000, "schedule": "cosine"}})


def test_committed_student_loads_with_its_sampling_config():
    """model/checkpoints/student.pt predates StudentConfig: its student_timesteps extras convert."""
    from umsd_live.model.net.checkpoint import student_config_of

    p = default_checkpoint_path().with_name("student.pt")
    if not p.is_file():
        pytest.skip("no committed student checkpoint")
    sc = student_config_of(read_checkpoint(p), p)
    assert sc.ks == (1, 2, 4) and sc.timesteps_for(4) == [999, 749, 500, 250] and sc.diffusion_steps == 1000
