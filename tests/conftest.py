"""Shared fixtures: the real motion data (../shared/data or $UMSD_DATA) and the loaded dataset.

Tests that need data skip only when the data directory is absent (a fresh clone without the
shared folder); in CI it is present, so they run. The dataset is converted once per test
session into a temporary cache directory (never the user's ~/.cache).
"""
from __future__ import annotations

import asyncio
import os
import time
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)  # 2 shared cores: tests must not fight each other for threads

REPO = Path(__file__).resolve().parents[1]


def _data_dir() -> Path:
    return Path(os.environ.get("UMSD_DATA") or REPO.parent / "shared" / "data")


@pytest.fixture(scope="session")
def data_dir() -> Path:
    d = _data_dir()
    if not d.is_dir():
        pytest.skip(f"motion data not found at {d} (set UMSD_DATA)")
    return d


@pytest.fixture(scope="session")
def bandai_d1(data_dir) -> Path:
    return data_dir / "bandai" / "dataset-1"


@pytest.fixture(scope="session")
def bandai_d2(data_dir) -> Path:
    return data_dir / "bandai" / "dataset-2"


@pytest.fixture(scope="session")
def other_skeletons(data_dir) -> Path:
    return data_dir / "other-skeletons"


@pytest.fixture(scope="session")
def dataset_cache_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("umsd_cache")


@pytest.fixture(scope="session")
def motion_dataset(data_dir, dataset_cache_dir):
    """The whole shared dataset, built (cold) once per session into a temporary cache."""
    from umsd_live.model.motion.dataset import load_dataset

    return load_dataset(data_dir, cache_dir=dataset_cache_dir, use_cache=True, progress=False)


# the tiny network the training tests run (TOML for `umsd train --config`), and the teacher the
# distillation tests train from it: seconds on one thread
TINY_NET = "d_model = 16\nd_state = 4\nn_heads = 2\nd_time = 8\nwindow = 30\nbatch_size = 4\nlog_every = 1\n"
TINY_TEACHER = TINY_NET + "warmup = 5\nsteps = 2\nhops = [8]\nlookaheads = [0]\n"

WALK_FILES = [f"dataset-2_walk_{s}_{k:03d}.bvh" for s in ("normal", "elderly") for k in (1, 2, 8)]


def link_walk_clips(root: Path, files=WALK_FILES) -> Path:
    """A small data folder under root: links to real Bandai clips (default: six dataset-2 walks,
    normal and elderly, takes 1, 2, 8; no data is copied). Returns the folder to pass as --data."""
    from umsd_live.model.motion.dataset import data_root

    for f in files:
        folder = f.split("_", 1)[0]  # dataset-1 or dataset-2, as the file name says
        d = root / "bandai" / folder
        d.mkdir(parents=True, exist_ok=True)
        (d / f).symlink_to(data_root() / "bandai" / folder / f)
    return root


def pose_gaps(ds, a: int, b: int, jmap, window: int = 60, stride: int = 30) -> list[float]:
    """Clip b put on clip a's timeline by the warp map jmap (model/motion/pairs.warp_window):
    for each window of a, the mean joint distance (cm) of b's warped poses to a's own."""
    import torch

    from umsd_live.model.motion.pairs import warp_window
    from umsd_live.model.net.losses import motion_positions

    Ta = int(ds.offsets[a + 1] - ds.offsets[a])
    out = []
    for a0 in range(0, Ta - window, stride):
        motion, _, _ = warp_window(ds, jmap, b, a0, window, Ta)
        pt, _ = motion_positions(torch.from_numpy(motion)[None])
        o = int(ds.offsets[a]) + a0
        pc = torch.from_numpy(ds.style_pos[o:o + window]).view(1, window, 21, 3)
        out.append(float((pt - pc).norm(dim=-1).mean()))
    return out


async def until(cond, timeout: float = 10.0, what: str = "condition") -> None:
    """Wait for `cond()` on the running loop, failing after `timeout` s. Socket tests wait for what
    they need (N frames received) instead of sleeping a fixed time: a slower or loaded CI machine
    gets there later, a broken server never does."""
    t_end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > t_end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        await asyncio.sleep(0.005)
