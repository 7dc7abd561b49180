"""Data-parallel training (`umsd train` / `umsd distill` under `torchrun --nproc_per_node N`).

    torchrun --nproc_per_node 2 -m umsd_live.runtime.cli train --config configs/residual.toml ...

torchrun sets RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR and MASTER_PORT; without them (plain
`umsd train`) everything here is a no-op and the run is the single-process one, bit for bit.

Decisions:
- Backend: gloo on CPU, nccl on CUDA (one GPU per process: cuda:LOCAL_RANK).
- The global batch stays the config's batch_size: each of the N processes draws
  batch_size / N windows (rounded up), so a run's learning rate and schedule mean the same
  thing on 1 or N processes, and N processes make each step N times cheaper per process.
- Each rank draws its own batches and noise (seeds offset by SEED_STRIDE * rank); the
  streaming structure (hop, lookahead) comes from a generator with the same seed on every
  rank, so all ranks run the same graph in a step and finish together.
- Gradients are averaged by DistributedDataParallel; a step is skipped on every rank if the
  loss or gradient is non-finite on any rank (`all_true`), so the replicas never diverge.
- Rank 0 alone logs, validates, plots and writes checkpoints; the RNG states of every rank
  are gathered into the checkpoint (`gather_objects`), so a resumed N-process run continues
  each rank's stream of batches exactly.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as td

SEED_STRIDE = 1000


@dataclass(frozen=True)
class DistEnv:
    rank: int = 0
    world: int = 1
    local_rank: int = 0
    owned: bool = False  # this process group was created by `setup` (and `cleanup` ends it)

    @property
    def enabled(self) -> bool:
        return self.world > 1

    @property
    def main(self) -> bool:
        return self.rank == 0

    def share(self, n: int) -> int:
        """This rank's part of a global batch of n (rounded up: every rank draws the same count)."""
        return -(-n // self.world)

    def seed(self, s: int) -> int:
        return s + SEED_STRIDE * self.rank


def setup(device: str = "cpu") -> tuple[DistEnv, torch.device]:
    """Join the process group if torchrun started us; -> (env, this rank's device)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistEnv(), torch.device(device)
    owned = not td.is_initialized()  # a caller that made the group (a test driver) keeps it
    env = DistEnv(int(os.environ["RANK"]), world, int(os.environ.get("LOCAL_RANK", "0")), owned)
    if device == "cuda":
        torch.cuda.set_device(env.local_rank)
        dev = torch.device("cuda", env.local_rank)
    else:
        dev = torch.device("cpu")
    if owned:
        td.init_process_group("nccl" if device == "cuda" else "gloo", rank=env.rank, world_size=world)
    return env, dev


def wrap(model: torch.nn.Module, env: DistEnv, device: torch.device) -> torch.nn.Module:
    """The module the training step calls: DDP around the model when distributed, else the model."""
    if not env.enabled:
        return model
    from torch.nn.parallel import DistributedDataParallel as DDP

    return DDP(model, device_ids=[device.index] if device.type == "cuda" else None)


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    """The network inside a DDP wrapper (its config, encode_style, to_diffused), or model itself."""
    from torch.nn.parallel import DistributedDataParallel as DDP

    return model.module if isinstance(model, DDP) else model


def average_gradients(model: torch.nn.Module, env: DistEnv) -> None:
    """Mean of every gradient over the ranks, in place: for steps that call the network several
    times before one backward (distill --rollout's K-step chain), which DDP's hooks do not allow."""
    if not env.enabled:
        return
    for p in model.parameters():
        if p.grad is not None:
            td.all_reduce(p.grad)
            p.grad /= env.world


def all_true(flag: bool, env: DistEnv, device: torch.device) -> bool:
    """True when flag is True on every rank."""
    if not env.enabled:
        return flag
    t = torch.tensor([1.0 if flag else 0.0], device=device)
    td.all_reduce(t, op=td.ReduceOp.MIN)
    return bool(t.item() > 0.5)


def agree(flag: bool, env: DistEnv, device: torch.device) -> bool:
    """Rank 0's flag on every rank (a decision only rank 0's clock makes, e.g. time to save)."""
    if not env.enabled:
        return flag
    t = torch.tensor([1.0 if flag else 0.0], device=device)
    td.broadcast(t, 0)
    return bool(t.item() > 0.5)


def gather_objects(obj, env: DistEnv) -> list:
    """Every rank's obj, in rank order (on every rank); [obj] when not distributed."""
    if not env.enabled:
        return [obj]
    out = [None] * env.world
    td.all_gather_object(out, obj)
    return out


def barrier(env: DistEnv) -> None:
    if env.enabled:
        td.barrier()


def cleanup(env: DistEnv) -> None:
    if env.enabled and env.owned and td.is_initialized():
        td.destroy_process_group()


__all__ = ["SEED_STRIDE", "DistEnv", "setup", "wrap", "unwrap", "average_gradients", "all_true", "agree", "gather_objects", "barrier", "cleanup"]
