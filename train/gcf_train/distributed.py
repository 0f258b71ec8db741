"""Multi-process training on torch.distributed (DistributedDataParallel), launched by torchrun.

A single process is a world of size 1: every helper here is then a no-op, so the single-process
path and its results are exactly those of plain training.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from gcf_rt.errors import GcfError

BACKENDS = ("auto", "gloo", "nccl")


@dataclass(frozen=True)
class World:
    rank: int = 0
    size: int = 1
    local_size: int = 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.size > 1


def resolve_device(setting: str) -> torch.device:
    """``train.device`` -> this process's device; a torchrun rank takes GPU LOCAL_RANK."""
    cuda = torch.cuda.is_available()
    if setting == "cuda" and not cuda:
        raise GcfError("train.device='cuda' but torch sees no CUDA device (this torch build "
                       f"{'has no CUDA' if torch.version.cuda is None else 'finds no GPU'}); "
                       "use 'cpu' or 'auto'")
    if setting == "cpu" or not cuda:
        return torch.device("cpu")
    index = int(os.environ.get("LOCAL_RANK", "0"))
    if index >= torch.cuda.device_count():
        raise GcfError(f"LOCAL_RANK {index} has no GPU: {torch.cuda.device_count()} visible")
    torch.cuda.set_device(index)
    return torch.device("cuda", index)


# CPU flags of native bf16 matrix arithmetic; without them oneDNN emulates bf16, and autocast makes
# a step several times slower than fp32 (seen on an AVX2-only host).
NATIVE_BF16_FLAGS = ("avx512_bf16", "amx_bf16")


def native_bf16(device: torch.device, cpuinfo: Path = Path("/proc/cpuinfo")) -> bool:
    """Whether ``device`` computes in bf16 natively (a GPU that supports it, or a CPU with
    AVX512-BF16 or AMX); an unreadable cpuinfo counts as native, so nothing is claimed."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    try:
        flags = set(cpuinfo.read_text().split())
    except OSError:
        return True
    return any(flag in flags for flag in NATIVE_BF16_FLAGS)


def init_world(backend: str = "auto", device: torch.device = torch.device("cpu")) -> World:
    """Join the process group torchrun describes in the environment (or stay single)."""
    size = int(os.environ.get("WORLD_SIZE", "1"))
    if size == 1:
        return World()
    if backend not in BACKENDS:
        raise GcfError(f"backend {backend!r} is not one of {BACKENDS}", field="dist-backend")
    if backend == "auto":  # nccl needs the model on a GPU per rank; gloo runs anywhere
        backend = "nccl" if device.type == "cuda" else "gloo"
    if not dist.is_initialized():
        dist.init_process_group(backend=backend)
    return World(dist.get_rank(), dist.get_world_size(),
                 int(os.environ.get("LOCAL_WORLD_SIZE", str(size))))


def close_world(world: World) -> None:
    if world.distributed and dist.is_initialized():
        dist.destroy_process_group()


def barrier(world: World) -> None:
    if world.distributed:
        dist.barrier()


def broadcast_modes(world: World, modes: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
    """Rank 0's motion modes on every rank (k-means runs once, on rank 0)."""
    if not world.distributed:
        return modes
    tensor = torch.from_numpy(modes) if world.is_main else torch.empty(shape, dtype=torch.float32)
    dist.broadcast(tensor, src=0)
    return tensor.numpy()


def all_reduce_sum(world: World, values: list[float]) -> list[float]:
    """Element-wise sum over ranks (validation sums and counts, training loss sums)."""
    if not world.distributed:
        return values
    tensor = torch.tensor(values, dtype=torch.float64)
    dist.all_reduce(tensor, op=dist.ReduceOp.SUM)
    return tensor.tolist()


def replica_divergence(world: World, model: nn.Module) -> float:
    """Max abs difference of any parameter between this rank and rank 0 (0 when in sync)."""
    if not world.distributed:
        return 0.0
    flat = torch.cat([p.detach().reshape(-1) for p in model.parameters()])
    reference = flat.clone()
    dist.broadcast(reference, src=0)
    diff = torch.tensor([float((flat - reference).abs().max())], dtype=torch.float64)
    dist.all_reduce(diff, op=dist.ReduceOp.MAX)
    return float(diff)


def wrap(world: World, model: nn.Module, device: torch.device = torch.device("cpu")
         ) -> nn.Module:
    """DDP around a model that already lives on ``device`` (one GPU per rank under nccl)."""
    if not world.distributed:
        return model
    ids = [device.index] if device.type == "cuda" else None
    return nn.parallel.DistributedDataParallel(model, device_ids=ids)


def shard(world: World, index: np.ndarray) -> np.ndarray:
    """This rank's part of a global batch: every size-th element from its rank."""
    return index[world.rank::world.size]


class EpochSampler:
    """Global batches from a permutation seeded by (seed, epoch), the same on every rank.

    Each rank trains on `shard` of each global batch, so that the global batch, and with it the
    averaged gradient, is that of a single process; resuming at any epoch with any world size
    draws what an uninterrupted run would.
    """

    def __init__(self, n: int, batch_size: int, seed: int, world: World) -> None:
        if batch_size < world.size:
            raise GcfError(f"batch size {batch_size} is smaller than the world size "
                           f"{world.size}", field="train.batch_size")
        self.n, self.batch_size, self.seed, self.world = n, batch_size, seed, world
        self.rng = np.random.default_rng([seed, 0])

    def set_epoch(self, epoch: int) -> None:
        self.rng = np.random.default_rng([self.seed, epoch])

    def __len__(self) -> int:
        """Batches per epoch, as `__iter__` yields them."""
        full, rest = divmod(self.n, self.batch_size)
        return full + (rest >= self.world.size)

    def __iter__(self):
        order = self.rng.permutation(self.n)
        for lo in range(0, self.n, self.batch_size):
            batch = order[lo:lo + self.batch_size]
            if len(batch) >= self.world.size:  # a remainder smaller than the world is dropped
                yield batch
