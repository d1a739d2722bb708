"""Pieces every training loop shares: seeded generators, the frame rows of an iteration, and the
Adam optimiser with its step decays. Everything random derives from (seed, iteration, frame), so
a resumed or multi-process run draws exactly what a single uninterrupted run draws."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import torch

from scanimate.train import distributed as D


def seeded_generator(*keys: int) -> torch.Generator:
    """A torch generator seeded by a tuple of integers (e.g. seed, iteration, frame)."""
    state = np.random.SeedSequence([int(k) for k in keys]).generate_state(2, dtype=np.uint32)
    return torch.Generator().manual_seed(int(state[0]) << 32 | int(state[1]))


def iteration_rows(seed: int, iteration: int, num_items: int, batch: int) -> np.ndarray:
    """This rank's frame rows for ``iteration``: a fixed shuffle per (seed, epoch), cut into
    batches of ``batch``, then sharded across ranks (see :func:`distributed.shard`)."""
    per_epoch = math.ceil(num_items / batch)
    epoch, step = divmod(iteration, per_epoch)
    order = np.random.default_rng([seed, epoch]).permutation(num_items)
    rank, size = D.world()
    return D.shard(order[step * batch:(step + 1) * batch], rank, size)


def adam_with_decays(params: Iterable[torch.nn.Parameter], lr: float, total: int,
                     milestones: Sequence[float], gamma: float, state: dict | None = None):
    """Adam and a step decay by ``gamma`` at the given fractions of ``total`` iterations,
    restored from ``state`` ({"optimizer", "scheduler"}) when resuming."""
    opt = torch.optim.Adam(params, lr=lr)
    steps = sorted({max(1, int(m * total)) for m in milestones})
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, steps, gamma=gamma)
    if state is not None:
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
    return opt, sched


def optimizer_step(loss: torch.Tensor, logged: dict[str, torch.Tensor],
                   module: torch.nn.Module, opt, sched, iteration: int, total: int,
                   on_step=None, checkpoint=None, checkpoint_every: int = 0,
                   clip_norm: float = 0.0) -> dict[str, float]:
    """One optimiser step shared by every stage: backward, gradient averaging across ranks,
    clipping of the total gradient norm to ``clip_norm`` (0 = off), Adam + schedule step, the
    logged values (averaged across ranks, plus the learning rate and, when clipping, the
    gradient norm before it), then the ``on_step(iteration + 1, total, values)`` and periodic
    ``checkpoint`` callbacks.

    Returns the logged values as floats.
    """
    opt.zero_grad(set_to_none=True)
    loss.backward()
    D.average_gradients(module)
    grad_norm = None
    if clip_norm > 0:
        grad_norm = torch.nn.utils.clip_grad_norm_(module.parameters(), clip_norm)
    opt.step()
    sched.step()
    values = D.average_scalars({k: float(v.detach()) for k, v in logged.items()})
    values["lr"] = float(opt.param_groups[0]["lr"])
    if grad_norm is not None:
        values["grad_norm"] = float(grad_norm)
    done = iteration + 1
    if on_step is not None:
        on_step(done, total, values)
    if checkpoint is not None and checkpoint_every and done % checkpoint_every == 0:
        checkpoint(done, {"optimizer": opt.state_dict(), "scheduler": sched.state_dict()})
    return values
