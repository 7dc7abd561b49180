"""`umsd data check [--data DIR] [--json] [--no-cache]`: load the dataset and report on it.

Prints clips per style and per content (with the dataset-2 -> shared style aliases), frames,
hours of motion, the train / val split, every skipped file with its reason, and whether the
cache served the load. Skipped files are not an error: the exit status is 0 whenever the
data directory exists, 1 when it holds no usable clip, 2 when it does not exist.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass

from umsd_live.model.settings import add_flags, setting


@dataclass(frozen=True)
class DataCheckSettings:
    """`umsd data check`'s flags, one per field (model/settings.py)."""

    data: str | None = setting(None, metavar="DIR", help="data root (default: $UMSD_DATA, else ../shared/data)")
    json: bool = setting(False, action="store_true", help="print one JSON object instead of tables")
    no_cache: bool = setting(False, action="store_true", help="neither read nor write the dataset cache")
    cache_dir: str | None = setting(None, metavar="DIR",
                                    help="cache directory (default: $UMSD_CACHE, else ~/.cache/umsd)")


SETTINGS = DataCheckSettings


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    add_flags(sub.add_parser("check", help="load every BVH, print counts, hours and skipped files"),
              DataCheckSettings, toml=False)


def _table(title: str, counts: dict[str, int], by_dataset: dict[str, dict[str, int]]) -> list[str]:
    names = sorted(by_dataset)
    w = max([len(k) for k in counts] + [len(title)])
    out = [f"{title:<{w}}  {'clips':>5}  " + "  ".join(f"{n:>9}" for n in names)]
    for k, v in counts.items():
        out.append(f"{k:<{w}}  {v:>5}  " + "  ".join(f"{by_dataset[n].get(k, 0):>9}" for n in names))
    return out


def run(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(1)  # conversion is many small ops; more threads only contend
    from .dataset import STYLE_ALIASES, load_dataset

    try:
        ds = load_dataset(args.data, cache_dir=args.cache_dir, use_cache=not args.no_cache,
                          progress=not args.json and sys.stderr.isatty())
    except FileNotFoundError as e:
        print(f"umsd data check: {e}", file=sys.stderr)
        return 2
    s = ds.summary()
    if args.json:
        print(json.dumps(s))
        return 0 if ds.clips else 1
    by_ds_style: dict[str, dict[str, int]] = {}
    by_ds_content: dict[str, dict[str, int]] = {}
    for c in ds.clips:
        by_ds_style.setdefault(c.dataset, {}).setdefault(c.style, 0)
        by_ds_style[c.dataset][c.style] += 1
        by_ds_content.setdefault(c.dataset, {}).setdefault(c.content, 0)
        by_ds_content[c.dataset][c.content] += 1
    lines = [f"data: {s['data']}",
             f"clips: {s['num_clips']}  (train {s['splits']['train']}, val {s['splits']['val']})",
             f"frames: {s['frames']} at {s['fps']:g} fps = {s['hours']:.3f} hours",
             "style aliases: " + ", ".join(f"{k} -> {v}" for k, v in STYLE_ALIASES.items()), ""]
    lines += _table("style", {k: v for k, v in s["styles"].items() if v}, by_ds_style) + [""]
    lines += _table("content", {k: v for k, v in s["contents"].items() if v}, by_ds_content) + [""]
    lines.append(f"skipped: {len(ds.skipped)}")
    lines += [f"  {p}: {r}" if not r.startswith(p) else f"  {r}" for p, r in ds.skipped]
    where = f" ({s['cache_path']})" if s["cache_path"] else ""
    lines.append(f"cache: {s['cache']}{where}; loaded in {s['load_seconds']:.2f} s")
    print("\n".join(lines))
    if not ds.clips:
        print("umsd data check: no usable clips found", file=sys.stderr)
        return 1
    return 0
