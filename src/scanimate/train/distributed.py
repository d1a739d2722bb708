"""Data-parallel training over frames with torch.distributed (torchrun; gloo on the CPU, nccl
on a GPU). Each rank takes its share of every batch of frames (so the latents of a frame are
only touched by the rank that holds it), and only rank 0 writes.

Every loss is a mean over the frames of a batch, so a rank's gradients and logged values are
weighted by its share of the batch's frames (n_rank / n_batch) and then summed across ranks:
the result is the mean over the whole batch, as one process computes it, also when the shares
differ (a short last batch) or a share is empty (more ranks than frames). A rank with an empty
share computes no loss but joins every collective with zeros, so all ranks step alike.

Collectives take their tensors on the process group's device: this rank's CUDA device under
nccl (which rejects CPU tensors), the CPU under gloo (:func:`collective_device`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist


def init_from_env(device: torch.device) -> bool:
    """Join the process group when started by torchrun (WORLD_SIZE > 1); True if joined.

    On a CUDA ``device`` the backend is nccl and this rank's GPU (``device``'s index, else
    LOCAL_RANK) becomes the current device, so "cuda" means this rank's GPU from here on.
    """
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1 or dist.is_initialized():
        return dist.is_initialized()
    if device.type == "cuda":
        index = device.index if device.index is not None else int(
            os.environ.get("LOCAL_RANK", "0"))
        torch.cuda.set_device(index)
        dist.init_process_group(backend="nccl")
    else:
        dist.init_process_group(backend="gloo")
    return True


def world() -> tuple[int, int]:
    """(rank, world size); (0, 1) without a process group."""
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def is_main() -> bool:
    return world()[0] == 0


def collective_device() -> torch.device:
    """Where the process group's collectives want their tensors: ``cuda:<current device>``
    under nccl, the CPU otherwise (gloo, or no process group)."""
    if world()[1] > 1 and dist.get_backend() == dist.Backend.NCCL:
        return torch.device("cuda", torch.cuda.current_device())
    return torch.device("cpu")


@dataclass(frozen=True)
class Share:
    """This rank's part of one batch of frames.

    Attributes:
        rows: this rank's frame rows (possibly none).
        total: frames in the whole batch, over all ranks (at least 1).
        size: the world size the batch was split over.
    """

    rows: np.ndarray
    total: int
    size: int = 1

    @property
    def empty(self) -> bool:
        return len(self.rows) == 0

    @property
    def weight(self) -> float:
        """n_rank / n_batch: what this rank's per-frame means count for in the batch's."""
        return len(self.rows) / self.total

    @property
    def some_empty(self) -> bool:
        """Whether some rank's share is empty (fewer frames than ranks); every rank agrees."""
        return self.total < self.size


def shard(rows, rank: int, size: int):
    """This rank's share of a batch of frame rows (strided, so shares differ by at most one
    and rank 0's is never empty)."""
    return rows[rank::size]


def share_of(rows: np.ndarray) -> Share:
    """This rank's :class:`Share` of a (non-empty) batch of frame rows."""
    rank, size = world()
    return Share(shard(rows, rank, size), len(rows), size)


def average_gradients(module: torch.nn.Module, weight: float = 1.0) -> None:
    """Weight this rank's parameter gradients by ``weight`` (its share n_rank / n_batch) and
    sum them across ranks, in one all-reduce per parameter dtype on :func:`collective_device`.
    A gradient this rank has not computed (None: an empty share) takes part as zeros. A
    parameter no rank's loss reaches so ends with a zero gradient where one process leaves it
    None (Adam would still move it by its momentum; no stage has such a parameter). No-op on
    one process."""
    if world()[1] == 1:
        return
    device = collective_device()
    groups: dict[torch.dtype, list[torch.nn.Parameter]] = {}
    for p in module.parameters():
        if p.requires_grad:
            groups.setdefault(p.dtype, []).append(p)
    for params in groups.values():
        flat = torch.cat([torch.zeros(p.numel(), dtype=p.dtype, device=device) if p.grad is None
                          else p.grad.detach().reshape(-1).to(device) for p in params])
        flat *= weight
        dist.all_reduce(flat, op=dist.ReduceOp.SUM)
        start = 0
        for p in params:
            part = flat[start:start + p.numel()].view_as(p).to(p.device)
            start += p.numel()
            if p.grad is None:
                p.grad = part.clone()
            else:
                p.grad.copy_(part)


def sum_across(t: torch.Tensor) -> torch.Tensor:
    """``t`` summed over ranks (on :func:`collective_device`); ``t`` itself on one process.
    A collective: every rank must call it, with the same shape and dtype."""
    if world()[1] == 1:
        return t
    out = t.detach().to(collective_device(), copy=True)
    dist.all_reduce(out, op=dist.ReduceOp.SUM)
    return out


def broadcast_names(names: list[str] | None) -> list[str]:
    """Rank 0's ``names`` on every rank (the others may pass None, e.g. an empty share that
    has computed no logged values); a collective, so every rank must call it."""
    if world()[1] == 1:
        assert names is not None
        return list(names)
    box = [list(names) if names is not None else None]
    dist.broadcast_object_list(box, src=0, device=collective_device())
    return box[0]


def average_scalars(values: Mapping[str, torch.Tensor | float] | None, weight: float = 1.0,
                    names: list[str] | None = None) -> dict[str, float]:
    """Each logged value weighted by ``weight`` (this rank's share n_rank / n_batch) and
    summed across ranks: the batch's value on every rank (for identical logs), as floats.

    ``names`` (the keys, in the same order on every rank) defaults to ``sorted(values)``; a
    rank with an empty share passes ``values=None`` (or {}) and the names (see
    :func:`broadcast_names`), and takes part with zeros. The values are stacked on
    :func:`collective_device` and read back with one host sync. On one process, the values
    as floats.
    """
    values = dict(values or {})
    if world()[1] == 1:
        return _as_floats(values, list(values))
    names = sorted(values) if names is None else list(names)
    if not names:
        return {}
    device = collective_device()
    if values:
        t = torch.stack([torch.as_tensor(values[k]).detach().to(device, torch.float64).reshape(())
                         for k in names]) * weight
    else:
        t = torch.zeros(len(names), dtype=torch.float64, device=device)
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return dict(zip(names, t.tolist(), strict=True))


def _as_floats(values: dict, names: list[str]) -> dict[str, float]:
    """The values as floats with one host sync for all tensors (each read in its own dtype,
    so the floats are exactly ``float(tensor)``'s)."""
    tensors = [k for k in names if isinstance(values[k], torch.Tensor)]
    out = {k: float(values[k]) for k in names if k not in tensors}
    if tensors:
        # float64 holds every float32 / float16 / bfloat16 value exactly
        device = values[tensors[0]].device
        read = torch.stack([values[k].detach().to(device, torch.float64).reshape(())
                            for k in tensors]).tolist()
        out.update(zip(tensors, read, strict=True))
    return {k: out[k] for k in names}


def barrier() -> None:
    if world()[1] > 1:
        dist.barrier()
