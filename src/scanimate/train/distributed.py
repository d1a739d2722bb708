"""Data-parallel training over frames with torch.distributed (torchrun; gloo on the CPU, nccl
on a GPU). Each rank takes its share of every batch of frames (so the latents of a frame are
only touched by the rank that holds it), gradients are averaged, and only rank 0 writes."""

from __future__ import annotations

import os

import torch
import torch.distributed as dist


def init_from_env(device: torch.device) -> bool:
    """Join the process group when started by torchrun (WORLD_SIZE > 1); True if joined."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1 or dist.is_initialized():
        return dist.is_initialized()
    backend = "nccl" if device.type == "cuda" else "gloo"
    dist.init_process_group(backend=backend)
    return True


def world() -> tuple[int, int]:
    """(rank, world size); (0, 1) without a process group."""
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def is_main() -> bool:
    return world()[0] == 0


def shard(rows, rank: int, size: int):
    """This rank's share of a batch of frame rows (strided, so shares differ by at most one)."""
    return rows[rank::size]


def average_gradients(module: torch.nn.Module) -> None:
    """All-reduce and average every parameter gradient across ranks (no-op on one process)."""
    rank, size = world()
    if size == 1:
        return
    for p in module.parameters():
        if p.grad is None:
            p.grad = torch.zeros_like(p)
        dist.all_reduce(p.grad, op=dist.ReduceOp.SUM)
        p.grad /= size


def average_scalars(values: dict[str, float]) -> dict[str, float]:
    """Mean of each logged value across ranks (for identical logs on every rank)."""
    rank, size = world()
    if size == 1 or not values:
        return values
    keys = sorted(values)
    t = torch.tensor([values[k] for k in keys], dtype=torch.float64)
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return {k: float(v) / size for k, v in zip(keys, t.tolist(), strict=True)}


def barrier() -> None:
    if world()[1] > 1:
        dist.barrier()
