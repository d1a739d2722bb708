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
    """The frame rows of ``iteration``'s whole batch (every rank's): a fixed shuffle per
    (seed, epoch), cut into batches of ``batch`` (the last one of an epoch may be shorter)."""
    per_epoch = math.ceil(num_items / batch)
    epoch, step = divmod(iteration, per_epoch)
    order = np.random.default_rng([seed, epoch]).permutation(num_items)
    return order[step * batch:(step + 1) * batch]


def iteration_share(seed: int, iteration: int, num_items: int, batch: int) -> D.Share:
    """This rank's share of :func:`iteration_rows`, sharded across ranks (see
    :func:`distributed.shard`; a share may be empty when there are more ranks than frames in
    the batch)."""
    return D.share_of(iteration_rows(seed, iteration, num_items, batch))


def staged(t: torch.Tensor, device: torch.device) -> torch.Tensor:
    """A CPU tensor on ``device``: through pinned memory without waiting when that is a GPU
    (the copy overlaps the work queued before it), the tensor itself on the CPU."""
    if device.type == "cpu":
        return t
    return t.pin_memory().to(device, non_blocking=True)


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


def optimizer_step(loss: torch.Tensor | None, logged: dict[str, torch.Tensor] | None,
                   module: torch.nn.Module, opt, sched, iteration: int, total: int,
                   on_step=None, checkpoint=None, checkpoint_every: int = 0,
                   clip_norm: float = 0.0, share: D.Share | None = None,
                   read_every: int = 1) -> dict[str, float]:
    """One optimiser step shared by every stage: backward, gradient averaging across ranks,
    clipping of the total gradient norm to ``clip_norm`` (0 = off), Adam + schedule step, the
    logged values (averaged across ranks, plus the learning rate and, when clipping, the
    gradient norm before it), then the ``on_step(iteration + 1, total, values)`` and periodic
    ``checkpoint`` callbacks.

    The logged values are read back from the device (a host synchronisation, and with
    several ranks a collective) only every ``read_every`` steps and at the last one; on the
    other steps ``values`` is ``{}``, so that on a GPU the step queues its work and goes on.

    ``loss`` and ``logged`` are means over the frames of this rank's ``share`` of the batch
    (None for both on an empty share: that rank computes nothing but still joins every
    collective and steps alike). Gradients and logged values are weighted by the share's
    n_rank / n_batch and summed across ranks, which gives the means over the whole batch;
    without a ``share`` the weight is 1 (one process).

    Returns the logged values as floats ({} on a step that does not read them).
    """
    if (loss is None) != (logged is None):
        raise ValueError("loss and logged go together (both None on an empty share)")
    if loss is None and (share is None or not share.empty):
        raise ValueError("only an empty share has no loss")
    weight = 1.0 if share is None else share.weight
    opt.zero_grad(set_to_none=True)
    if loss is not None:
        with torch.profiler.record_function("backward"):
            loss.backward()
    with torch.profiler.record_function("optimizer"):
        D.average_gradients(module, weight)
        grad_norm = None
        if clip_norm > 0:
            grad_norm = torch.nn.utils.clip_grad_norm_(module.parameters(), clip_norm)
        opt.step()
        sched.step()
    done = iteration + 1
    values: dict[str, float] = {}
    if done % max(1, read_every) == 0 or done == total:
        names = None
        if share is not None and share.some_empty:  # the empty shares learn rank 0's keys
            names = D.broadcast_names(None if logged is None else sorted(logged))
        values = D.average_scalars(logged, weight, names)
        values["lr"] = float(opt.param_groups[0]["lr"])
        if grad_norm is not None:
            values["grad_norm"] = float(grad_norm)
    if on_step is not None:
        on_step(done, total, values)
    if checkpoint is not None and checkpoint_every and done % checkpoint_every == 0:
        checkpoint(done, {"optimizer": opt.state_dict(), "scheduler": sched.state_dict()})
    return values
