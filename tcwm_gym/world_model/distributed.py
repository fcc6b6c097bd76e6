"""Data-parallel training under ``torchrun`` (NCCL on GPUs, gloo on CPUs).

``torchrun --nproc_per_node K -m tcwm_gym.cli train DATASET ...`` starts K ranks. Each rank
computes the loss on every K-th batch of the shared, seeded batch order; gradients are
averaged by DDP; only rank 0 writes logs and checkpoints.
"""

from __future__ import annotations

import os
from typing import Any, Mapping

import torch
import torch.distributed as dist
from torch import nn

__all__ = ["DistInfo", "init_distributed", "LossModule", "is_main"]


class DistInfo:
    """Rank and world size of this process (1 process when not under torchrun)."""

    def __init__(self, rank: int = 0, world_size: int = 1, local_rank: int = 0) -> None:
        self.rank, self.world_size, self.local_rank = rank, world_size, local_rank

    @property
    def enabled(self) -> bool:
        return self.world_size > 1


def init_distributed(device: torch.device) -> DistInfo:
    """Join the process group torchrun describes in the environment, if any."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    rank, local = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    if device.type == "cuda":
        torch.cuda.set_device(local)
    return DistInfo(rank, world, local)


def is_main(info: DistInfo) -> bool:
    """Whether this rank writes files."""
    return info.rank == 0


class LossModule(nn.Module):
    """Puts ``model.loss`` behind ``forward`` so DDP can hook the backward pass."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, batch: Mapping[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, Any]]:
        return self.model.loss(batch)
