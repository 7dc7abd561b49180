"""One config dataclass for the UMSD network, its diffusion and its training (saved in every checkpoint).

Glossary for model/net: B batch, T frames, S style frames, J joints, D model width, E SSM
inner width, N SSM state size, K sampling steps, W training window, H hop, L lookahead.
"""
from __future__ import annotations

import dataclasses
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from umsd_live.model.motion.features import D_MOTION, D_STYLE

CONFIG_VERSION = 2  # 2: inner residuals in UMSD attention


@dataclass
class UMSDConfig:
    # network
    d_motion: int = D_MOTION  # denoised variable: 21 heading-free quats + root track (88)
    d_style: int = D_STYLE  # style input: root-relative joint positions (63)
    d_model: int = 96
    d_state: int = 16
    d_conv: int = 4
    expand: int = 1
    dt_rank: int = 0  # 0 -> ceil(d_model / 16)
    n_msm: int = 3  # MSM iterations (eq. 7)
    n_heads: int = 4
    d_time: int = 64
    ff_mult: int = 2
    norm: str = "layer"  # "layer" (per frame, streamable) | "instance" (paper, over time, offline)
    chunk: int = 16  # chunked scan length (<= 16, see ssm.py)
    # diffusion
    diffusion_steps: int = 1000
    schedule: str = "cosine"
    # residual parameterisation (denoiser.py): the diffused variable is z0 = (x0 - content) / residual_scale
    # in the normalised feature space, the network still returns x0_hat = content + residual_scale * z0_hat.
    # False (absent in checkpoints before it) = the paper's x0 itself, as every committed checkpoint.
    residual: bool = False
    residual_scale: float = 1.0
    # training
    window: int = 60  # W frames at 30 fps (2 s)
    batch_size: int = 32
    lr: float = 4e-4
    weight_decay: float = 0.01
    warmup: int = 200
    steps: int = 6000
    grad_clip: float = 1.0
    hops: tuple[int, ...] = (8, 16, 30)
    lookaheads: tuple[int, ...] = (0, 4, 8)
    p_offline: float = 0.25  # share of batches run offline (hop=None, bidirectional over W)
    # pair kinds per batch (model.motion.sampler): the paper's dcc/dsc, plus transfer pairs
    p_dcc: float = 0.5
    p_dsc: float = 0.5
    p_xfer: float = 0.0
    xfer_align: str = "linear"  # transfer pair targets: "linear" time warp or "dtw" (model/motion/pairs.py)
    w_dcc: float = 1.0
    w_dsc: float = 1.0
    w_xfer: float = 1.0
    w_pos: float = 1.0
    w_vel: float = 1.0
    w_foot: float = 1.0
    ckpt_every_s: float = 180.0
    log_every: int = 10
    version: int = CONFIG_VERSION
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        self.hops = tuple(int(h) for h in self.hops)
        self.lookaheads = tuple(int(v) for v in self.lookaheads)
        if self.norm not in ("layer", "instance"):
            raise ValueError(f"config norm must be 'layer' or 'instance', got {self.norm!r}")
        if self.schedule not in ("cosine", "linear"):
            raise ValueError(f"config schedule must be 'cosine' or 'linear', got {self.schedule!r}")
        if self.xfer_align not in ("linear", "dtw"):
            raise ValueError(f"config xfer_align must be 'linear' or 'dtw', got {self.xfer_align!r}")
        if not self.residual_scale > 0:
            raise ValueError(f"config residual_scale must be > 0, got {self.residual_scale}")
        self.residual = bool(self.residual)
        if self.d_model % self.n_heads:
            raise ValueError(f"d_model {self.d_model} not divisible by n_heads {self.n_heads}")
        if self.dt_rank <= 0:
            self.dt_rank = -(-self.d_model // 16)

    # --- network-defining keys: a checkpoint must match these to load into a model
    ARCH_KEYS = ("d_motion", "d_style", "d_model", "d_state", "d_conv", "expand", "dt_rank", "n_msm",
                 "n_heads", "d_time", "ff_mult", "norm", "chunk", "diffusion_steps", "schedule", "version")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["hops"], d["lookaheads"] = list(self.hops), list(self.lookaheads)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "UMSDConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown config keys: {', '.join(unknown)}")
        return cls(**d)

    @classmethod
    def load(cls, path: str | Path) -> "UMSDConfig":
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"config file not found: {path}")
        text = path.read_text()
        try:
            d = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
        except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"{path}: cannot parse config: {e}") from None
        try:
            return cls.from_dict(d)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{path}: {e}") from None
