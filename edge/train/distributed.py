"""Distributed start-up in one place (the torchvision reference's ``init_distributed_mode``).

``hrc train`` runs unchanged under ``torchrun --nproc-per-node K``: torchrun sets ``RANK``,
``WORLD_SIZE`` and ``LOCAL_RANK``, ``init`` joins the process group (``gloo`` on CPU,
``nccl`` when CUDA is there) and the trainer wraps the model in
``DistributedDataParallel`` and gives each rank its share of the samples
(``DistributedSampler``). Only rank 0 writes logs, checkpoints and exports.
Without those variables everything here is a no-op on one process.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

__all__ = ["World", "init", "shutdown"]


@dataclass(frozen=True)
class World:
    rank: int = 0
    size: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.size > 1

    def barrier(self) -> None:
        if self.distributed:
            dist.barrier()

    def sum(self, values: list[float]) -> list[float]:
        """Element-wise sum over the ranks (float64 on CPU; the identity on one process)."""
        if not self.distributed:
            return values
        tensor = torch.tensor(values, dtype=torch.float64)
        dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
        return tensor.tolist()


def init() -> World:
    """Join the process group torchrun describes in the environment, or a world of one."""
    if "RANK" not in os.environ or "WORLD_SIZE" not in os.environ:
        return World()
    world = World(
        rank=int(os.environ["RANK"]),
        size=int(os.environ["WORLD_SIZE"]),
        local_rank=int(os.environ.get("LOCAL_RANK", 0)),
    )
    if world.size > 1 and not dist.is_initialized():
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        dist.init_process_group(backend=backend)
    return world


def shutdown(world: World) -> None:
    if world.distributed and dist.is_initialized():
        dist.destroy_process_group()
