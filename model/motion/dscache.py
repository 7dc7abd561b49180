"""Pickle-free cache of a loaded MotionDataset: one .npz of arrays plus one .json index.

Location: cache_dir argument, else $UMSD_CACHE, else ~/.cache/umsd. The file name carries a
key: a hash of every BVH under the data root (path relative to the root, size, mtime), the
model rate, CACHE_VERSION and the source of the modules that shape the features (so editing
the feature code rebuilds instead of serving stale arrays). Arrays are stored uncompressed:
reading ~75 MB from the page cache is far faster than inflating it, which is what keeps the
warm load under two seconds.

After a write, older caches of the same data root are deleted (see `prune`).
Writes go to a temporary name and are renamed into place (the .npz first, the .json last),
so a reader in another process never sees half a cache; an unreadable cache is a miss.
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

import numpy as np

from .dataset import ClipInfo, MotionDataset, NormStats, clip_dict

CACHE_ENV = "UMSD_CACHE"
CACHE_VERSION = 1
_CODE = ("bvh.py", "quat.py", "fk.py", "skeleton.py", "features.py", "contacts.py", "resample.py",
         "dataset.py", "dscache.py")
_ARRAYS = ("motion", "style_pos", "contact_frames", "offsets", "init_yaw", "init_xz")
_STATS = ("motion_mean", "motion_std", "style_mean", "style_std")


def cache_dir(d: str | os.PathLike | None = None) -> Path:
    if d is not None:
        return Path(d).expanduser()
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "umsd").expanduser()


def _code_hash() -> str:
    h = hashlib.sha1()
    here = Path(__file__).resolve().parent
    for name in _CODE:
        h.update(name.encode())
        h.update((here / name).read_bytes())
    return h.hexdigest()


def cache_key(root: Path, files: list[Path], fps: float) -> str:
    entries = []
    for p in files:
        st = p.stat()
        entries.append([os.path.relpath(p, root), st.st_size, st.st_mtime_ns])
    blob = json.dumps({"version": CACHE_VERSION, "fps": float(fps), "code": _code_hash(), "files": entries})
    return hashlib.sha1(blob.encode()).hexdigest()


def cache_file(d: str | os.PathLike | None, key: str) -> Path:
    """Base path (no suffix) of the cache for `key`; data in .npz, index in .json."""
    return cache_dir(d) / f"dataset-{key[:20]}"


def write(base: Path, ds: MotionDataset, key: str) -> None:
    base.parent.mkdir(parents=True, exist_ok=True)
    root = Path(ds.root)
    arrays = {k: getattr(ds, k) for k in _ARRAYS}
    arrays.update({k: getattr(ds.stats, k) for k in _STATS})
    tag = f".tmp{os.getpid()}"
    npz, js = base.with_suffix(".npz"), base.with_suffix(".json")
    with open(str(npz) + tag, "wb") as f:
        np.savez(f, **arrays)
    os.replace(Path(str(npz) + tag), npz)
    index = {
        "key": key, "version": CACHE_VERSION, "fps": ds.fps, "root": str(root.resolve()),
        "clips": [clip_dict(c, root) for c in ds.clips],
        "skipped": [[os.path.relpath(p, root), r] for p, r in ds.skipped],
    }
    with open(str(js) + tag, "w", encoding="utf-8") as f:
        json.dump(index, f)
    os.replace(Path(str(js) + tag), js)
    prune(base.parent, index["root"], keep=base.name)


def prune(d: Path, root: str, keep: str) -> None:
    """Delete older caches of the same data root (each is ~70 MB; every feature-code edit
    makes a new key). Caches of other roots are left alone."""
    for js in d.glob("dataset-*.json"):
        if js.stem == keep:
            continue
        try:
            with open(js, encoding="utf-8") as f:
                if json.load(f).get("root") != root:
                    continue
            js.with_suffix(".npz").unlink(missing_ok=True)
            js.unlink(missing_ok=True)
        except (OSError, ValueError):
            continue  # another process pruned it first, or a file being written


def read(base: Path, root: Path, key: str) -> MotionDataset | None:
    """The cached dataset, or None on a miss (absent, other key, unreadable)."""
    npz, js = base.with_suffix(".npz"), base.with_suffix(".json")
    if not (npz.is_file() and js.is_file()):
        return None
    try:
        with open(js, encoding="utf-8") as f:
            index = json.load(f)
        if index.get("key") != key:
            return None
        with np.load(npz, allow_pickle=False) as z:
            arr = {k: z[k] for k in _ARRAYS + _STATS}
        clips = [ClipInfo(**{**c, "path": str(root / c["path"])}) for c in index["clips"]]
        if len(clips) + 1 != arr["offsets"].shape[0]:
            raise ValueError(f"{len(clips)} clips but {arr['offsets'].shape[0]} offsets")
        skipped = [(str(root / p), r) for p, r in index["skipped"]]
        stats = NormStats(*(arr[k] for k in _STATS))
        return MotionDataset(str(root), clips, *(arr[k] for k in _ARRAYS), stats, skipped,
                             float(index["fps"]), "hit", str(base))
    except (OSError, ValueError, KeyError, TypeError) as e:
        print(f"umsd: ignoring unreadable dataset cache {base}: {e}", file=sys.stderr)
        return None


__all__ = ["CACHE_ENV", "CACHE_VERSION", "cache_dir", "cache_key", "cache_file", "write", "read", "prune"]
