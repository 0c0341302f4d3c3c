"""Data-parallel training under ``torchrun`` with rsl-rl's multi-GPU support: every process steps its own
envs (its own seeds), both levels' gradients are averaged across processes after each backward pass
(rsl-rl's ``PPO.reduce_parameters``) and rank 0's initial weights are broadcast to all.

``torchrun --nproc_per_node=N -m agcp_mj.cli rl train --device cuda ...`` on N GPUs (NCCL; process r uses
``cuda:r``), or ``--device cpu`` with gloo (how the tests run it with 2 processes).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistInfo:
    """This process's place in the run (world size 1 outside torchrun)."""

    rank: int = 0
    local_rank: int = 0
    world_size: int = 1

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    def rsl_rl_cfg(self) -> dict | None:
        """rsl-rl's ``multi_gpu`` config (None when not distributed)."""
        if not self.enabled:
            return None
        return {"global_rank": self.rank, "local_rank": self.local_rank, "world_size": self.world_size}


def from_environment() -> DistInfo:
    """Reads torchrun's WORLD_SIZE, RANK and LOCAL_RANK."""
    return DistInfo(int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0")), int(os.getenv("WORLD_SIZE", "1")))


def setup(info: DistInfo, device: str) -> str:
    """Starts the process group (NCCL on CUDA, gloo on the CPU) and returns this process's device
    (``cuda:LOCAL_RANK`` for ``cuda``)."""
    if not info.enabled:
        return device
    if device.startswith("cuda"):
        if not torch.cuda.is_available() or torch.cuda.device_count() <= info.local_rank:
            raise RuntimeError(f"process {info.rank} needs cuda:{info.local_rank}; {torch.cuda.device_count()} GPUs")
        device = f"cuda:{info.local_rank}"
        torch.cuda.set_device(device)
        backend = "nccl"
    else:
        backend = "gloo"
    if not dist.is_initialized():
        dist.init_process_group(backend=backend, rank=info.rank, world_size=info.world_size)
    return device


def teardown(info: DistInfo) -> None:
    """Waits for every process (rank 0 may still be writing the checkpoint), then ends the process group, so
    that it is not left to be torn down at interpreter exit (once seen to abort a gloo process with
    "terminate called without an active exception")."""
    if info.enabled and dist.is_initialized():
        dist.barrier()
        dist.destroy_process_group()


def all_agree(flag: bool, info: DistInfo, device: str) -> bool:
    """True only if ``flag`` holds in every process (a collective: all processes must call it)."""
    if not info.enabled:
        return flag
    t = torch.tensor([1.0 if flag else 0.0], device=device)
    dist.all_reduce(t, op=dist.ReduceOp.MIN)
    return bool(t.item() > 0.5)


def mean_across(values: dict[str, float], info: DistInfo, device: str) -> dict[str, float]:
    """The mean over processes of each value (for logging the whole run's statistics on rank 0)."""
    if not info.enabled or not values:
        return values
    keys = sorted(values)
    t = torch.tensor([values[k] for k in keys], dtype=torch.float64, device=device)
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return dict(zip(keys, (t / info.world_size).tolist(), strict=True))
