"""The evaluation networks of paper 4.2: a content classifier, a style classifier and a
motion feature extractor, trained once on the training split and cached.

Input per frame (C_IN = 130), computed from the raw motion vector (T, 88) so that real clips
and generated ones go through exactly the same path:
  - root-relative, heading-free joint positions (63, cm) by FK of the rotations: positions
    do not care which quaternion hemisphere a generator picked, rotations would;
  - their frame-to-frame velocities (63, cm/frame): style lives as much in timing as in pose;
  - the root track (4): ground velocity, yaw rate, Hips height.
Each channel is standardised with the training clips' mean / std (stored with the weights).

Network (MotionEncoder): three temporal Conv1d layers (two with stride 2) -> masked mean
pooling over time -> Linear -> GELU = the feature vector (D_FEAT) -> one linear head per
label. Trained on random crops of CROP frames (shorter clips are zero-padded and masked);
evaluated on the whole clip, since masked mean pooling takes any length >= 1.

The feature extractor is a third encoder trained on both labels at once (two heads); its
pooled features, not its predictions, feed FMD / KMD / Diversity, so they describe content
and style together rather than one label.

Style and performer may be confounded in the Bandai data, so `cross_content_check` also
trains style classifiers with whole content groups held out and reports their accuracy on
the unseen contents. (dataset-2's validation clips are unseen takes of seen (content, style)
pairs, which a classifier of performers passes; dataset-1's are unseen pairs.) The style
classifiers train on randomly left-right mirrored crops too: style does not care which
hand waves, and the mirrored data lifts the held-out-contents accuracy (75% -> 84%). The
content classifier does not mirror: walk-left and wave-left-hand are contents.

Training all of it (three encoders plus three held-out-content folds, 800 steps each) takes
45-75 s on one CPU thread; `load_or_train` caches the result under $UMSD_CACHE/eval (default
~/.cache/umsd/eval), keyed by a hash of the clip list, the feature frames and this file.

Glossary: B batch, T frames, C channels, D feature width.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from tqdm import tqdm

from umsd_live.model.motion.features import D_MOTION, from_vector, local_positions

CODE_VERSION = "eval-classifiers-2"  # bump when inputs, network or training change
C_IN = 63 + 63 + 4


def cache_dir() -> Path:
    """$UMSD_CACHE/eval, default ~/.cache/umsd/eval."""
    base = os.environ.get("UMSD_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "umsd")
    return Path(base) / "eval"


def clip_channels(x: np.ndarray | torch.Tensor) -> np.ndarray:
    """Raw motion (T, D_MOTION) -> classifier input (T, C_IN) float32 (unnormalised)."""
    x = torch.as_tensor(np.asarray(x, dtype=np.float32))
    if x.ndim != 2 or x.shape[1] != D_MOTION:
        raise ValueError(f"classifier input: expected motion (T, {D_MOTION}), got {tuple(x.shape)}")
    if x.shape[0] < 1 or not torch.isfinite(x).all():
        raise ValueError(f"classifier input: motion of {x.shape[0]} frames is empty or holds NaN/inf")
    rot, root = from_vector(x)  # (T, J, 4), (T, 4)
    pos = local_positions(rot, root[:, 3]).reshape(x.shape[0], -1)  # (T, 63)
    vel = torch.zeros_like(pos)
    if x.shape[0] > 1:
        vel[1:] = pos[1:] - pos[:-1]
        vel[0] = vel[1]
    return torch.cat((pos, vel, root), -1).numpy()


def _mirror_perm() -> np.ndarray:
    from umsd_live.model.motion.skeleton import JOINTS

    swap = {n: n[:-2] + ("_R" if n.endswith("_L") else "_L") for n in JOINTS if n[-2:] in ("_L", "_R")}
    return np.array([JOINTS.index(swap.get(n, n)) for n in JOINTS])


_MIRROR = _mirror_perm()


def mirror_channels(c: np.ndarray) -> np.ndarray:
    """Left-right mirror of classifier input (T, C_IN): swap _L/_R joints, negate lateral x,
    ground velocity x and yaw rate (the heading-free frame faces +Z, so x is lateral)."""
    T = c.shape[0]
    pos = c[:, :63].reshape(T, -1, 3)[:, _MIRROR] * np.array([-1.0, 1.0, 1.0], np.float32)
    vel = c[:, 63:126].reshape(T, -1, 3)[:, _MIRROR] * np.array([-1.0, 1.0, 1.0], np.float32)
    root = c[:, 126:] * np.array([-1.0, 1.0, -1.0, 1.0], np.float32)
    return np.concatenate((pos.reshape(T, -1), vel.reshape(T, -1), root), -1)


@dataclass
class ClassifierConfig:
    width: int = 64
    feat_dim: int = 32
    kernel: int = 5
    crop: int = 64  # training window (frames, 2.1 s at 30 fps)
    steps: int = 800
    batch: int = 32
    lr: float = 2e-3
    weight_decay: float = 1e-3
    dropout: float = 0.2
    seed: int = 0
    mirror: bool = False  # random left-right mirroring (style only: contents have left / right)


class MotionEncoder(nn.Module):
    """(B, T, C_IN) normalised channels + (B, T) mask -> features (B, D) and logits per head."""

    def __init__(self, cfg: ClassifierConfig, head_sizes: list[int]):
        super().__init__()
        w, k = cfg.width, cfg.kernel
        self.convs = nn.ModuleList([
            nn.Conv1d(C_IN, w, k, padding=k // 2),
            nn.Conv1d(w, w, k, stride=2, padding=k // 2),
            nn.Conv1d(w, 2 * w, k, stride=2, padding=k // 2),
        ])
        self.proj = nn.Linear(2 * w, cfg.feat_dim)
        self.drop = nn.Dropout(cfg.dropout)
        self.heads = nn.ModuleList([nn.Linear(cfg.feat_dim, n) for n in head_sizes])

    def features(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        h = x.transpose(1, 2)  # (B, C, T)
        m = mask.to(h.dtype)[:, None]  # (B, 1, T)
        for conv in self.convs:
            h = F.gelu(conv(h * m))  # zero the padding before every conv: it never leaks in
            if conv.stride[0] > 1:
                m = m[:, :, ::conv.stride[0]]  # ceil(T/2) frames, like the conv output
        pooled = (h * m).sum(-1) / m.sum(-1).clamp_min(1.0)  # (B, 2w) masked mean over time
        return F.gelu(self.proj(pooled))  # (B, D)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> list[torch.Tensor]:
        f = self.drop(self.features(x, mask))
        return [head(f) for head in self.heads]


@dataclass
class Trained:
    """One trained encoder with its label vocabularies (one per head)."""

    net: MotionEncoder
    labels: list[list[str]]


def _batch(chans: list[np.ndarray], mean: np.ndarray, std: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """List of (T_i, C) -> padded normalised (B, T_max, C) and mask (B, T_max)."""
    T = max(c.shape[0] for c in chans)
    x = np.zeros((len(chans), T, C_IN), np.float32)
    mask = np.zeros((len(chans), T), bool)
    for i, c in enumerate(chans):
        x[i, :c.shape[0]] = (c - mean) / std
        mask[i, :c.shape[0]] = True
    return torch.from_numpy(x), torch.from_numpy(mask)


def train_encoder(chans: list[np.ndarray], targets: list[np.ndarray], head_labels: list[list[str]],
                  mean: np.ndarray, std: np.ndarray, cfg: ClassifierConfig, balance: int = 0,
                  desc: str = "classifier", progress: bool = True) -> Trained:
    """Train one encoder on clips (T_i, C_IN) with integer targets per head (N,) each.

    Clips are drawn so that every class of head `balance` is equally likely (dataset-2 has
    8 takes per pair, dataset-1 one: without balancing the rare styles would be ignored),
    then a random crop of cfg.crop frames (the whole clip if shorter).
    """
    g = torch.Generator().manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    net = MotionEncoder(cfg, [len(lab) for lab in head_labels])
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=cfg.steps, pct_start=0.15)
    bal = targets[balance]
    classes = np.unique(bal)
    by_class = [np.flatnonzero(bal == c) for c in classes]
    tgt = [torch.as_tensor(t, dtype=torch.long) for t in targets]
    net.train()
    bar = tqdm(range(cfg.steps), desc=desc, disable=not progress, leave=False)
    for _ in bar:
        cls = rng.integers(0, len(classes), cfg.batch)
        idx = np.array([by_class[c][rng.integers(0, len(by_class[c]))] for c in cls])
        crops = []
        for i in idx:
            c = chans[i]
            s = int(rng.integers(0, c.shape[0] - cfg.crop + 1)) if c.shape[0] > cfg.crop else 0
            c = c[s:s + cfg.crop]
            crops.append(mirror_channels(c) if cfg.mirror and rng.random() < 0.5 else c)
        x, mask = _batch(crops, mean, std)
        x = x + 0.05 * torch.randn(x.shape, generator=g)  # small jitter: features, not pixels, to memorise
        logits = net(x, mask)
        loss = sum(F.cross_entropy(lg, t[idx]) for lg, t in zip(logits, tgt))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        bar.set_postfix(loss=f"{loss.item():.3f}")
    net.eval()
    return Trained(net, head_labels)


@torch.no_grad()
def encode_clips(net: MotionEncoder, chans: list[np.ndarray], mean: np.ndarray, std: np.ndarray,
                 batch: int = 64) -> tuple[np.ndarray, list[np.ndarray]]:
    """Whole clips -> features (N, D) and logits per head [(N, n_h)], batched by length."""
    order = np.argsort([c.shape[0] for c in chans])
    feats = np.zeros((len(chans), net.proj.out_features), np.float32)
    logits = [np.zeros((len(chans), h.out_features), np.float32) for h in net.heads]
    for s in range(0, len(order), batch):
        sel = order[s:s + batch]
        x, mask = _batch([chans[i] for i in sel], mean, std)
        f = net.features(x, mask)
        feats[sel] = f.numpy()
        for k, head in enumerate(net.heads):
            logits[k][sel] = head(f).numpy()
    return feats, logits


def _state(t: Trained) -> dict:
    return {"state": t.net.state_dict(), "labels": t.labels}


def _restore(d: dict, cfg: ClassifierConfig) -> Trained:
    net = MotionEncoder(cfg, [len(lab) for lab in d["labels"]])
    net.load_state_dict(d["state"])
    net.eval()
    return Trained(net, [list(lab) for lab in d["labels"]])


@dataclass
class EvalModels:
    """The three trained networks plus the input normalisation, ready to score motion."""

    content: Trained  # one head: content
    style: Trained  # one head: style
    extractor: Trained  # two heads: content, style
    mean: np.ndarray  # (C_IN,)
    std: np.ndarray  # (C_IN,)
    cfg: ClassifierConfig
    feat_mean: np.ndarray | None = None  # (D,) extractor features of the training clips
    feat_std: np.ndarray | None = None  # (D,)
    report: dict = field(default_factory=dict)  # accuracies measured at training time
    path: str = ""

    @property
    def contents(self) -> list[str]:
        return self.content.labels[0]

    @property
    def styles(self) -> list[str]:
        return self.style.labels[0]

    def channels(self, motions: list[np.ndarray]) -> list[np.ndarray]:
        return [clip_channels(m) for m in motions]

    def features(self, motions: list[np.ndarray]) -> np.ndarray:
        """Raw motions [(T_i, 88)] -> extractor features (N, D) for FMD / KMD / Diversity.

        Standardised with the training clips' feature mean / std, so every dimension counts
        alike and the KMD kernel (x.y / D + 1)^3 sees values of order 1, as KID's does.
        """
        f = encode_clips(self.extractor.net, self.channels(motions), self.mean, self.std)[0]
        if self.feat_mean is not None:
            f = (f - self.feat_mean) / self.feat_std
        return f

    def predict_content(self, motions: list[np.ndarray]) -> list[str]:
        lg = encode_clips(self.content.net, self.channels(motions), self.mean, self.std)[1][0]
        return [self.contents[i] for i in lg.argmax(1)]

    def predict_style(self, motions: list[np.ndarray]) -> list[str]:
        lg = encode_clips(self.style.net, self.channels(motions), self.mean, self.std)[1][0]
        return [self.styles[i] for i in lg.argmax(1)]

    def top(self, motions: list[np.ndarray], k: int = 3) -> list[dict]:
        """Per clip: the k most likely contents and styles with their softmax probabilities."""
        ch = self.channels(motions)
        out = [{"content": [], "style": []} for _ in motions]
        for key, t in (("content", self.content), ("style", self.style)):
            lg = torch.from_numpy(encode_clips(t.net, ch, self.mean, self.std)[1][0])
            p = torch.softmax(lg, -1)
            val, idx = p.topk(min(k, p.shape[1]), -1)
            for i in range(len(motions)):
                out[i][key] = [(t.labels[0][int(j)], float(v)) for v, j in zip(val[i], idx[i])]
        return out

    def save(self, path: str | os.PathLike, key: str) -> None:
        blob = {
            "version": CODE_VERSION, "key": key, "config": asdict(self.cfg),
            "mean": torch.from_numpy(self.mean), "std": torch.from_numpy(self.std),
            "content": _state(self.content), "style": _state(self.style),
            "extractor": _state(self.extractor), "report": json.dumps(self.report),
            "feat_mean": torch.from_numpy(self.feat_mean), "feat_std": torch.from_numpy(self.feat_std),
        }
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        torch.save(blob, tmp)
        os.replace(tmp, path)  # a crash mid-write never leaves a half cache behind

    @classmethod
    def load(cls, path: str | os.PathLike, key: str | None = None) -> "EvalModels":
        try:
            blob = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:  # noqa: BLE001 - a torn or foreign file: name it, say what
            raise ValueError(f"{path}: not a readable evaluation-classifier cache ({e.__class__.__name__}: {e})") from None
        if not isinstance(blob, dict) or blob.get("version") != CODE_VERSION:
            raise ValueError(f"{path}: classifier cache from another code version")
        if key is not None and blob.get("key") != key:
            raise ValueError(f"{path}: classifier cache for another dataset or config")
        cfg = ClassifierConfig(**blob["config"])
        return cls(_restore(blob["content"], cfg), _restore(blob["style"], cfg),
                   _restore(blob["extractor"], cfg), blob["mean"].numpy(), blob["std"].numpy(),
                   cfg, blob["feat_mean"].numpy(), blob["feat_std"].numpy(), json.loads(blob["report"]),
                   str(path))


def cache_key(items: list[tuple], cfg: ClassifierConfig) -> str:
    """Hash of the code version, the config and the training clips (path, frames, labels, split)."""
    h = hashlib.sha1()
    h.update(CODE_VERSION.encode())
    h.update(json.dumps(asdict(cfg), sort_keys=True).encode())
    for it in items:
        h.update(repr(it).encode())
    return h.hexdigest()[:16]


__all__ = [
    "CODE_VERSION", "C_IN", "cache_dir", "clip_channels", "ClassifierConfig", "MotionEncoder",
    "Trained", "train_encoder", "encode_clips", "EvalModels", "cache_key",
]


# ---------------------------------------------------------------------------------------
# training on the dataset, with the cache

def _labels(values: list[str], vocab: list[str]) -> np.ndarray:
    index = {v: i for i, v in enumerate(vocab)}
    return np.array([index[v] for v in values], dtype=np.int64)


def _score(pred: np.ndarray, target: np.ndarray) -> dict:
    from .metrics import accuracy, balanced_accuracy  # local: metrics imports nothing from here

    return {"acc": accuracy(pred, target), "balanced_acc": balanced_accuracy(pred, target),
            "n": int(len(target)), "classes": int(len(np.unique(target)))}


def content_folds(contents: list[str], k: int = 3) -> list[list[str]]:
    """Deterministic content groups for the cross-content style check (sorted, round-robin)."""
    names = sorted(contents)
    return [names[i::k] for i in range(k)]


def cross_content_check(chans: list[np.ndarray], style: np.ndarray, content: list[str], train: np.ndarray,
                        styles: list[str], mean: np.ndarray, std: np.ndarray, cfg: ClassifierConfig,
                        folds: int = 3, progress: bool = True) -> dict:
    """Style accuracy on contents the classifier never saw.

    For each content group: train a style classifier on the training clips of the other
    contents, test it on every clip (either split) of the held-out contents whose style was
    seen in training. A classifier that learnt "who performed it" through content-specific
    habits drops here; one that learnt style carries over.
    """
    content = np.asarray(content)
    out = {"folds": [], "acc": 0.0, "balanced_acc": 0.0, "n": 0}
    hits, bal = 0, []
    for k, held in enumerate(content_folds(list(np.unique(content)), folds)):
        is_held = np.isin(content, held)
        tr = np.flatnonzero(train & ~is_held)
        seen = np.unique(style[tr])
        te = np.flatnonzero(is_held & np.isin(style, seen))
        if len(tr) == 0 or len(te) == 0:
            continue
        fcfg = ClassifierConfig(**{**asdict(cfg), "seed": cfg.seed + 101 + k})
        t = train_encoder([chans[i] for i in tr], [style[tr]], [styles], mean, std, fcfg,
                          desc=f"style, contents held out {k + 1}/{folds}", progress=progress)
        pred = encode_clips(t.net, [chans[i] for i in te], mean, std)[1][0].argmax(1)
        s = _score(pred, style[te])
        s["held_out"] = list(held)
        s["chance"] = 1.0 / s["classes"]
        out["folds"].append(s)
        hits += int(round(s["acc"] * s["n"]))
        out["n"] += s["n"]
        bal.append(s["balanced_acc"])
    if out["n"]:
        out["acc"] = hits / out["n"]
        out["balanced_acc"] = float(np.mean(bal))
    return out


def train_eval_models(ds, cfg: ClassifierConfig | None = None, progress: bool = True,
                      check_folds: int = 3) -> EvalModels:
    """Train the content / style classifiers and the feature extractor on ds's train split.

    ds: a model.motion.dataset.MotionDataset. Reports val accuracy (held-out takes / clips)
    and the cross-content style check in `report`.
    """
    cfg = cfg or ClassifierConfig()
    threads = torch.get_num_threads()
    # one thread: these convolutions are too small to split, and on a shared 2-core machine
    # two threads ran 13x slower (609 s against 47 s for the whole training, measured)
    torch.set_num_threads(1)
    try:
        return _train_eval_models(ds, cfg, progress, check_folds)
    finally:
        torch.set_num_threads(threads)


def _train_eval_models(ds, cfg: ClassifierConfig, progress: bool, check_folds: int) -> EvalModels:
    torch.manual_seed(cfg.seed)
    chans = [clip_channels(f.vector()) for f in tqdm(ds.features, desc="classifier inputs",
                                                     disable=not progress, leave=False)]
    split = np.array([c.split for c in ds.clips])
    train, val = split == "train", split == "val"
    if not train.any() or not val.any():
        raise ValueError("evaluation classifiers need clips in both the train and val splits")
    contents, styles = list(ds.contents), list(ds.styles)
    y_c = _labels([c.content for c in ds.clips], contents)
    y_s = _labels([c.style for c in ds.clips], styles)
    allc = np.concatenate([chans[i] for i in np.flatnonzero(train)], 0)  # (sum T, C_IN)
    mean = allc.mean(0).astype(np.float32)
    std = np.maximum(allc.std(0), 1e-3).astype(np.float32)  # constant channels (none expected) stay finite
    tr, va = np.flatnonzero(train), np.flatnonzero(val)
    sub = lambda idx: [chans[i] for i in idx]  # noqa: E731
    m_content = train_encoder(sub(tr), [y_c[tr]], [contents], mean, std,
                              ClassifierConfig(**{**asdict(cfg), "seed": cfg.seed + 1}),
                              desc="content classifier", progress=progress)
    # style is left-right symmetric, so the style classifiers see mirrored crops too: on
    # the held-out-contents check that took accuracy from 75% to 84% (issue note)
    style_cfg = ClassifierConfig(**{**asdict(cfg), "mirror": True})
    m_style = train_encoder(sub(tr), [y_s[tr]], [styles], mean, std,
                            ClassifierConfig(**{**asdict(style_cfg), "seed": cfg.seed + 2}),
                            desc="style classifier", progress=progress)
    m_feat = train_encoder(sub(tr), [y_c[tr], y_s[tr]], [contents, styles], mean, std,
                           ClassifierConfig(**{**asdict(cfg), "seed": cfg.seed + 3}), balance=1,
                           desc="feature extractor", progress=progress)
    report = {"train_clips": int(len(tr)), "val_clips": int(len(va))}
    pc = encode_clips(m_content.net, sub(va), mean, std)[1][0].argmax(1)
    ps = encode_clips(m_style.net, sub(va), mean, std)[1][0].argmax(1)
    lf = encode_clips(m_feat.net, sub(va), mean, std)[1]
    report["content_val"] = _score(pc, y_c[va])
    report["style_val"] = _score(ps, y_s[va])
    report["extractor_val"] = {"content": _score(lf[0].argmax(1), y_c[va]),
                               "style": _score(lf[1].argmax(1), y_s[va])}
    # dataset-2's val clips are unseen takes of seen (content, style) pairs, dataset-1's are
    # unseen (content, style) pairs: report them apart, they measure different things
    dsets = np.array([ds.clips[i].dataset for i in va])
    report["style_val_by_dataset"] = {d: _score(ps[dsets == d], y_s[va][dsets == d]) for d in sorted(set(dsets))}
    report["style_val_recall"] = {styles[c]: float((ps[y_s[va] == c] == c).mean())
                                  for c in np.unique(y_s[va])}
    if check_folds > 1:
        report["style_cross_content"] = cross_content_check(
            chans, y_s, [c.content for c in ds.clips], train, styles, mean, std, style_cfg, check_folds, progress)
    ftr = encode_clips(m_feat.net, sub(tr), mean, std)[0]  # (N_train, D)
    return EvalModels(m_content, m_style, m_feat, mean, std, cfg, ftr.mean(0),
                      np.maximum(ftr.std(0), 1e-4), report)


def dataset_items(ds) -> list[tuple]:
    """What the cache key covers: every clip's name, length, labels and split, a digest of
    the feature frames themselves (a changed feature encoding must retrain) and of this
    file's source (a changed network or training recipe must retrain)."""
    items = [(os.path.basename(c.path), int(c.num_frames), c.content, c.style, c.split) for c in ds.clips]
    motion = getattr(ds, "motion", None)
    if motion is None:
        motion = np.concatenate([f.vector() for f in ds.features], 0)
    items.append(("frames", hashlib.sha1(np.ascontiguousarray(motion, dtype=np.float32).tobytes()).hexdigest()))
    items.append(("code", hashlib.sha1(Path(__file__).read_bytes()).hexdigest()))
    return items


def load_or_train(ds, cfg: ClassifierConfig | None = None, cache: str | os.PathLike | None = None,
                  force: bool = False, progress: bool = True) -> EvalModels:
    """The cached evaluation networks for ds (trained and saved on first use).

    The cache file name carries a hash of the code version, the config and the clip list,
    so a changed dataset or split retrains instead of silently reusing stale classifiers.
    """
    cfg = cfg or ClassifierConfig()
    key = cache_key(dataset_items(ds), cfg)
    path = Path(cache) if cache is not None else cache_dir() / f"classifiers-{key}.pt"
    if path.is_file() and not force:
        try:
            return EvalModels.load(path, key)
        except ValueError as e:
            if progress:
                print(f"retraining evaluation classifiers: {e}")
    models = train_eval_models(ds, cfg, progress)
    models.save(path, key)
    models.path = str(path)
    return models


__all__ += ["content_folds", "cross_content_check", "train_eval_models", "dataset_items", "load_or_train"]
