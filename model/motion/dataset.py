"""The style-labelled training set: Bandai Namco dataset-1 and dataset-2 as model features.

Index. Every `dataset-N_{content}_{style}_{take}.bvh` under the data root (env UMSD_DATA,
falling back to ../shared/data beside the repository) becomes one clip, labelled from its
file name. Any other BVH under the root is listed in `skipped` with its reason (a parse
error naming file and line, "not on the canonical skeleton: ...", a name that does not
follow the pattern, an unknown style or content); nothing is fatal.

Vocabulary (one for both datasets, kept here in code):
  STYLE_ALIASES merges the names the two datasets spell differently (data README caveats):
    elderly -> old, youthful -> childish, masculinity -> masculine, exhausted -> tired.
  The canonical names are the short words users type ("make it old"). All 7 dataset-2
  styles then fall inside dataset-1's 15, so STYLES has 15 entries. ClipInfo.raw_style
  keeps the file's own word.
  Contents: the same name is the same content (dataset-1 and dataset-2 `walk` and `run` are
  one content each); CONTENTS is the union of both cfg/content_label.txt lists, 25 names
  (dataset-1's cfg lists dance-long, which has no file). `ds.styles` / `ds.contents` are these
  fixed lists, not the names present in one folder, so label indices are the same for any
  subset of the data (a checkpoint's labels mean the same thing on a test folder).

Split (deterministic, from the labels alone, never random):
  - dataset-2 (8 takes per content/style pair): take 008 of every pair is validation
    (70 clips, one per pair); takes 001-007 train.
  - dataset-1 (one take per pair): the 10 contents recorded in all 15 styles form a grid;
    style number s (in sorted STYLES) is held out in content number s % 10 (in sorted
    D1_GRID_CONTENTS). Every style then has exactly one unseen (content, style)
    combination in validation while training still holds every style and every content,
    so the style classifier is checked across contents, not only across takes (the README
    warns that style and performer are confounded). The normal-only contents (call, punch,
    slash, kick, dance-short, respond) hold out their second take where one exists.
  - any other dataset number: crc32("content/style/take") % 8 == 0 is validation.
  - a run that holds styles out (`hold_out_styles`, the unseen-styles measure) moves every clip
    of them into split HELD, in neither train nor val.

Features: canonical_from_bvh -> (resample to fps if the file is not at it; Bandai is 30 =
the model rate) -> features.encode; per frame the motion vector (D = 88), the style input
(root-relative positions, D = 63) and foot contacts (4, see contacts.py).

Normalisation: mean / std over the training split's frames, std floored at STD_FLOOR so
constant dimensions (the Hips' root-relative x, z are always 0) stay finite.

Cache: see model/motion/dscache.py (np.savez + JSON, no pickle).
"""
from __future__ import annotations

import os
import re
import sys
import time
import zlib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from .bvh import BvhError, read_bvh
from .contacts import foot_contacts
from .features import D_MOTION, D_STYLE, MotionFeatures, encode, style_positions
from .resample import MODEL_FPS, nominal_fps, resample_motion
from .skeleton import JOINTS, NUM_JOINTS, Motion, SkeletonError, canonical_from_bvh

DATA_ENV = "UMSD_DATA"
STD_FLOOR = 1e-2

STYLE_ALIASES: dict[str, str] = {
    "elderly": "old", "youthful": "childish", "masculinity": "masculine", "exhausted": "tired",
}
STYLES: list[str] = sorted([
    "normal", "happy", "sad", "angry", "proud", "not-confident", "masculine", "feminine",
    "childish", "old", "tired", "active", "musical", "giant", "chimpira",
])
CONTENT_ALIASES: dict[str, str] = {}  # same name = same content; none differ in wording
D1_GRID_CONTENTS: list[str] = sorted(
    ["walk", "run", "dash", "walk-back", "walk-left", "walk-right", "bow", "bye", "byebye", "guide"])
CONTENTS: list[str] = sorted(set(D1_GRID_CONTENTS) | {
    "call", "punch", "slash", "kick", "dance-short", "dance-long", "respond",  # dataset-1
    "walk-turn-left", "walk-turn-right", "wave-both-hands", "wave-left-hand", "wave-right-hand",
    "raise-up-both-hands", "raise-up-left-hand", "raise-up-right-hand",  # dataset-2
})
VAL_TAKES_D2 = (8,)
SPLITS = ("train", "val")
FILE_PATTERN = "dataset-N_{content}_{style}_{take}.bvh"
_FILE_RE = re.compile(r"^(dataset-\d+)_([a-z0-9-]+)_([a-z0-9-]+)_(\d+)\.bvh$")


def canonical_style(raw: str) -> str:
    """A file's style word -> the shared vocabulary (ValueError when unknown)."""
    s = STYLE_ALIASES.get(raw, raw)
    if s not in STYLES:
        raise ValueError(f"unknown style {raw!r}; known: {', '.join(STYLES + sorted(STYLE_ALIASES))}")
    return s


def canonical_content(raw: str) -> str:
    c = CONTENT_ALIASES.get(raw, raw)
    if c not in CONTENTS:
        raise ValueError(f"unknown content {raw!r}; known: {', '.join(CONTENTS)}")
    return c


def parse_name(filename: str) -> tuple[str, str, str, str, int]:
    """`dataset-2_walk_elderly_003.bvh` -> (dataset, content, style, raw_style, take)."""
    m = _FILE_RE.match(os.path.basename(filename))
    if not m:
        raise ValueError(f"file name does not match {FILE_PATTERN}")
    dataset, content, raw_style, take = m.group(1), m.group(2), m.group(3), int(m.group(4))
    return dataset, canonical_content(content), canonical_style(raw_style), raw_style, take


def split_of(dataset: str, content: str, style: str, take: int) -> str:
    """The deterministic train / val rule documented in the module docstring."""
    if dataset == "dataset-2":
        return "val" if take in VAL_TAKES_D2 else "train"
    if dataset == "dataset-1":
        if content in D1_GRID_CONTENTS:
            held = D1_GRID_CONTENTS[STYLES.index(style) % len(D1_GRID_CONTENTS)]
            return "val" if content == held else "train"
        return "val" if take >= 2 else "train"
    return "val" if zlib.crc32(f"{content}/{style}/{take}".encode()) % 8 == 0 else "train"


def data_root(root: str | os.PathLike | None = None) -> Path:
    """root, else $UMSD_DATA, else ../shared/data beside the repository."""
    if root is None:
        root = os.environ.get(DATA_ENV) or Path(__file__).resolve().parents[2].parent / "shared" / "data"
    p = Path(root).expanduser()
    if not p.is_dir():
        raise FileNotFoundError(f"data directory {p} not found (set {DATA_ENV} or pass --data DIR)")
    return p


def scan_bvh(root: Path) -> list[Path]:
    """Every *.bvh under root, in a stable (sorted) order."""
    out = []
    for d, dirs, files in os.walk(root):
        dirs.sort()
        out += [Path(d) / f for f in sorted(files) if f.lower().endswith(".bvh")]
    return out


@dataclass
class ClipInfo:
    path: str
    dataset: str
    content: str
    style: str
    raw_style: str
    take: int
    num_frames: int
    split: str


@dataclass
class NormStats:
    """Mean / std of the motion vector (D_MOTION) and the style input (D_STYLE), float32."""

    motion_mean: np.ndarray
    motion_std: np.ndarray
    style_mean: np.ndarray
    style_std: np.ndarray

    @staticmethod
    def compute(motion: np.ndarray, style: np.ndarray, floor: float = STD_FLOOR) -> "NormStats":
        """motion (F, 88), style (F, 63) frames -> stats (float64 sums, float32 result)."""
        if motion.shape[0] == 0:
            return NormStats(np.zeros(D_MOTION, np.float32), np.ones(D_MOTION, np.float32),
                             np.zeros(D_STYLE, np.float32), np.ones(D_STYLE, np.float32))
        f = lambda x: x.astype(np.float32)  # noqa: E731
        m64, s64 = motion.astype(np.float64), style.astype(np.float64)
        return NormStats(f(m64.mean(0)), f(np.maximum(m64.std(0), floor)),
                         f(s64.mean(0)), f(np.maximum(s64.std(0), floor)))

    def to_dict(self) -> dict:
        """Plain lists of floats: JSON- and torch.load(weights_only=True)-safe."""
        return {k: [float(v) for v in getattr(self, k)] for k in
                ("motion_mean", "motion_std", "style_mean", "style_std")}

    @staticmethod
    def from_dict(d: dict) -> "NormStats":
        st = NormStats(*(np.asarray(d[k], dtype=np.float32) for k in
                         ("motion_mean", "motion_std", "style_mean", "style_std")))
        if st.motion_mean.shape != (D_MOTION,) or st.style_mean.shape != (D_STYLE,):
            raise ValueError(f"NormStats: expected ({D_MOTION},) and ({D_STYLE},) vectors, got "
                             f"{st.motion_mean.shape}, {st.style_mean.shape}")
        return st

    @staticmethod
    def _cast(v: np.ndarray, x):
        return torch.as_tensor(v, dtype=x.dtype, device=x.device) if isinstance(x, torch.Tensor) else v

    def normalize_motion(self, x):
        """(..., 88) numpy or torch -> (x - mean) / std."""
        return (x - self._cast(self.motion_mean, x)) / self._cast(self.motion_std, x)

    def denormalize_motion(self, x):
        return x * self._cast(self.motion_std, x) + self._cast(self.motion_mean, x)

    def normalize_style(self, x):
        """(..., 63) numpy or torch -> (x - mean) / std."""
        return (x - self._cast(self.style_mean, x)) / self._cast(self.style_std, x)


@dataclass
class ClipArrays:
    """One converted clip: what the cache stores per clip."""

    motion: np.ndarray  # (T, 88) float32
    style_pos: np.ndarray  # (T, 63) float32
    contacts: np.ndarray  # (T, 4) bool
    init_yaw: float
    init_xz: np.ndarray  # (2,) float64


def convert_clip(path: str | os.PathLike, fps: float = MODEL_FPS) -> ClipArrays:
    """A Bandai BVH -> features at `fps`. Raises BvhError / SkeletonError on bad input."""
    mo = canonical_from_bvh(read_bvh(path))
    src = nominal_fps(mo.fps)
    # the file's rounded Frame Time (0.0333333) means the model rate: relabel, do not resample
    mo = resample_motion(mo, fps) if abs(src - fps) > 1e-9 else replace(mo, fps=float(fps))
    return clip_arrays(mo)


def clip_arrays(mo: Motion) -> ClipArrays:
    """A clip on the canonical skeleton, at the model rate -> what the dataset stores of it."""
    feat = encode(mo)
    T = mo.num_frames
    sp = style_positions(feat).reshape(T, D_STYLE)
    contacts = foot_contacts(mo.positions(), mo.fps)
    return ClipArrays(feat.vector(), sp.astype(np.float32), contacts, float(feat.init_yaw),
                      np.asarray(feat.init_xz, dtype=np.float64))


def skip_reason(path: Path, exc: Exception | None = None) -> str:
    """Why a file that is not a labelled clip was skipped.

    A file that is not on the canonical rig says so (that is the more useful reason for the
    CMU / 19-joint samples than their file names); otherwise `exc` (a naming or labelling
    error from parse_name) is the reason.
    """
    if isinstance(exc, (BvhError, SkeletonError)):
        return str(exc)
    try:
        skel = read_bvh(path).skeleton
    except BvhError as e:
        return str(e)
    missing = [n for n in JOINTS if n not in skel.names]
    if missing:
        return (f"not on the canonical skeleton: {skel.num_joints} joints, missing "
                f"{', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}")
    return str(exc) if exc is not None else f"file name does not match {FILE_PATTERN}"


@dataclass
class MotionDataset:
    """All clips as concatenated frame arrays (F frames in total) plus per-clip views.

    clips[i]'s frames are rows offsets[i]:offsets[i+1] of motion / style_pos / contact_frames.
    """

    root: str
    clips: list[ClipInfo]
    motion: np.ndarray  # (F, 88) float32, raw (un-normalised)
    style_pos: np.ndarray  # (F, 63) float32
    contact_frames: np.ndarray  # (F, 4) bool
    offsets: np.ndarray  # (N + 1,) int64
    init_yaw: np.ndarray  # (N,) float64
    init_xz: np.ndarray  # (N, 2) float64
    stats: NormStats
    skipped: list[tuple[str, str]]
    fps: float = MODEL_FPS
    cache_status: str = "off"  # "hit" | "miss" | "off"
    cache_path: str | None = None
    load_seconds: float = 0.0
    styles: list[str] = field(default_factory=lambda: list(STYLES))
    contents: list[str] = field(default_factory=lambda: list(CONTENTS))
    features: list[MotionFeatures] = field(init=False, repr=False)
    contacts: list[np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.features, self.contacts = [], []
        for i in range(len(self.clips)):
            a, b = int(self.offsets[i]), int(self.offsets[i + 1])
            m = self.motion[a:b]
            self.features.append(MotionFeatures(m[:, :4 * NUM_JOINTS].reshape(b - a, NUM_JOINTS, 4),
                                                m[:, 4 * NUM_JOINTS:], float(self.init_yaw[i]),
                                                self.init_xz[i].copy(), self.fps))
            self.contacts.append(self.contact_frames[a:b])

    def __len__(self) -> int:
        return len(self.clips)

    @property
    def num_frames(self) -> int:
        return int(self.offsets[-1])

    @property
    def hours(self) -> float:
        return self.num_frames / self.fps / 3600.0

    def indices(self, split: str = "train") -> list[int]:
        """Clip indices of "train", "val" (alias "validation") or "all"."""
        split = "val" if split == "validation" else split
        if split == "all":
            return list(range(len(self.clips)))
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; expected train, val or all")
        return [i for i, c in enumerate(self.clips) if c.split == split]

    def style_index(self, style: str) -> int:
        return self.styles.index(canonical_style(style))

    def content_index(self, content: str) -> int:
        return self.contents.index(canonical_content(content))

    def counts(self, key: str, split: str = "all") -> dict[str, int]:
        """Clips per style or content ("style" | "content"), every vocabulary entry listed."""
        vocab = self.styles if key == "style" else self.contents
        out = {v: 0 for v in vocab}
        for i in self.indices(split):
            out[getattr(self.clips[i], key)] += 1
        return out

    def clip_tensors(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Whole clip i: motion (T, 88) and style_pos (T, 63), float32 copies."""
        a, b = int(self.offsets[i]), int(self.offsets[i + 1])
        return torch.tensor(self.motion[a:b]), torch.tensor(self.style_pos[a:b])

    def window(self, i: int, start: int, length: int):
        """Frames start..start+length of clip i, padded by repeating the last frame.

        Returns motion (W, 88), style_pos (W, 63), contacts (W, 4), mask (W,) bool (False on
        padding), all numpy.
        """
        a, b = int(self.offsets[i]), int(self.offsets[i + 1])
        T = b - a
        if not 0 <= start < T:
            raise ValueError(f"window start {start} outside clip {i} ({T} frames)")
        rows = np.minimum(np.arange(start, start + length), T - 1) + a  # (W,) repeat last frame
        mask = np.arange(start, start + length) < T
        return self.motion[rows], self.style_pos[rows], self.contact_frames[rows], mask

    def random_start(self, i: int, length: int, rng: np.random.Generator) -> int:
        """Uniform crop start so the window lies inside the clip (0 when the clip is shorter)."""
        T = int(self.offsets[i + 1] - self.offsets[i])
        return int(rng.integers(0, max(T - length, 0) + 1))

    def summary(self) -> dict:
        splits = {s: len(self.indices(s)) for s in SPLITS}
        return {
            "data": self.root, "num_clips": len(self.clips), "frames": self.num_frames,
            "hours": round(self.hours, 4), "fps": self.fps, "splits": splits,
            "styles": self.counts("style"), "contents": self.counts("content"),
            "style_aliases": dict(STYLE_ALIASES),
            "skipped": [{"path": p, "reason": r} for p, r in self.skipped],
            "cache": self.cache_status, "cache_path": self.cache_path,
            "load_seconds": round(self.load_seconds, 3),
        }


def _build(root: Path, files: list[Path], fps: float, progress: bool):
    """Convert every file: clip infos, per-clip arrays, skipped (path, reason)."""
    clips: list[ClipInfo] = []
    arrays: list[ClipArrays] = []
    skipped: list[tuple[str, str]] = []
    for p in tqdm(files, desc="loading BVH", unit="file", disable=not progress, leave=False):
        try:
            dataset, content, style, raw_style, take = parse_name(p.name)
        except ValueError as e:
            skipped.append((str(p), skip_reason(p, e)))
            continue
        try:
            arr = convert_clip(p, fps)
        except ValueError as e:  # BvhError, SkeletonError, or a degenerate clip's conversion
            skipped.append((str(p), str(e) if str(e).startswith(str(p)) else f"{p}: {e}"))
            continue
        clips.append(ClipInfo(str(p), dataset, content, style, raw_style, take, arr.motion.shape[0],
                              split_of(dataset, content, style, take)))
        arrays.append(arr)
    return clips, arrays, skipped


def _train_rows(clips: list[ClipInfo], offsets: np.ndarray) -> np.ndarray:
    """The frame rows of the training split's clips (the normalisation stats' frames)."""
    return np.concatenate([np.arange(offsets[i], offsets[i + 1]) for i, c in enumerate(clips)
                           if c.split == "train"] or [np.zeros(0, np.int64)])


def load_dataset(root: str | os.PathLike | None = None, cache_dir: str | os.PathLike | None = None,
                 use_cache: bool = True, progress: bool = True, fps: float = MODEL_FPS) -> MotionDataset:
    """Index, convert (or load from the cache) and normalise every clip under root."""
    from . import dscache  # local: dscache imports this module's types

    t0 = time.perf_counter()
    root_p = data_root(root)
    files = scan_bvh(root_p)
    key = dscache.cache_key(root_p, files, fps)
    cpath = dscache.cache_file(cache_dir, key) if use_cache else None
    if cpath is not None:
        ds = dscache.read(cpath, root_p, key)
        if ds is not None:
            ds.load_seconds = time.perf_counter() - t0
            return ds
    clips, arrays, skipped = _build(root_p, files, fps, progress)
    n = len(arrays)
    offsets = np.zeros(n + 1, np.int64)
    offsets[1:] = np.cumsum([a.motion.shape[0] for a in arrays])
    cat = lambda xs, shape, dt: np.concatenate(xs, 0) if xs else np.zeros(shape, dt)  # noqa: E731
    motion = cat([a.motion for a in arrays], (0, D_MOTION), np.float32)
    style = cat([a.style_pos for a in arrays], (0, D_STYLE), np.float32)
    contacts = cat([a.contacts for a in arrays], (0, 4), bool)
    train_rows = _train_rows(clips, offsets)
    if train_rows.size == 0:  # a folder without training clips: use every frame
        train_rows = np.arange(offsets[-1])
    stats = NormStats.compute(motion[train_rows], style[train_rows])
    ds = MotionDataset(str(root_p), clips, motion, style, contacts, offsets,
                       np.array([a.init_yaw for a in arrays], np.float64),
                       np.array([a.init_xz for a in arrays], np.float64).reshape(n, 2),
                       stats, skipped, float(fps), "miss" if use_cache else "off")
    if cpath is not None:
        try:
            dscache.write(cpath, ds, key)
            ds.cache_path = str(cpath)
        except OSError as e:  # a read-only cache dir costs the next load its speed, nothing else
            print(f"umsd: could not write the dataset cache {cpath}: {e}", file=sys.stderr)
    ds.load_seconds = time.perf_counter() - t0
    return ds


HELD = "held"  # the split of clips a run holds out by style (hold_out_styles): in neither train nor val


def held_styles(text: str | None) -> list[str]:
    """--hold-out-styles "Angry, proud" -> ["angry", "proud"] (canonical names; empty: none)."""
    try:
        return [canonical_style(x.strip().lower()) for x in (text or "").split(",") if x.strip()]
    except ValueError as e:
        raise ValueError(f"--hold-out-styles: {e}") from None


def hold_out_styles(ds: MotionDataset, styles) -> MotionDataset:
    """A copy of ds in which every clip of the given styles is in split HELD, so no training
    path sees it (every sampler, pool and style bank draws from ds.indices("train")), with the
    normalisation stats recomputed over the remaining training frames. For the unseen-styles
    measure (`umsd distill --hold-out-styles`): a model trained on it has never seen those
    styles, and is then asked for them from example clips alone."""
    held = {canonical_style(s) for s in styles}  # an unknown name raises, naming it
    if "normal" in held:
        raise ValueError("hold-out styles: 'normal' is every pair's anchor and cannot be held out")
    clips = [replace(c, split=HELD) if c.style in held else c for c in ds.clips]
    rows = _train_rows(clips, ds.offsets)
    if not rows.size:
        raise ValueError(f"hold-out styles {sorted(held)}: no training clip is left")
    return replace(ds, clips=clips, stats=NormStats.compute(ds.motion[rows], ds.style_pos[rows]), cache_status="off",
                   cache_path=None)


def clip_dict(c: ClipInfo, root: Path) -> dict:
    d = asdict(c)
    d["path"] = os.path.relpath(c.path, root)
    return d


from .sampler import PairBatch, PairSampler, WindowBatch, WindowSampler  # noqa: E402  (re-export)

__all__ = [
    "DATA_ENV", "STD_FLOOR", "STYLE_ALIASES", "STYLES", "CONTENTS", "D1_GRID_CONTENTS", "VAL_TAKES_D2",
    "canonical_style", "canonical_content", "parse_name", "split_of", "data_root", "scan_bvh",
    "ClipInfo", "NormStats", "ClipArrays", "convert_clip", "MotionDataset", "load_dataset", "clip_arrays", "HELD", "held_styles", "hold_out_styles",
    "PairBatch", "PairSampler", "WindowBatch", "WindowSampler",
]
