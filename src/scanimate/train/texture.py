"""Stage 4: the texture field (docs/method.md#texture). Geometry and skinning are frozen; the colour
net reads the SDF net's input and its second-to-last activation, and is fitted with L1 to the
scan colours at points sampled on kept triangles of the canonical scans."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

from scanimate.config import TextureConfig
from scanimate.models.geometry import GeometryModel
from scanimate.models.texture import TextureModel
from scanimate.nets.mlp import matmul_precision
from scanimate.train.geometry import CanonicalSamples, sample_colored
from scanimate.train.loop import (
    adam_with_decays,
    iteration_share,
    optimizer_step,
    seeded_generator,
    staged,
)


def train_texture(model: TextureModel, geometry: GeometryModel, forward_net: nn.Module,
                  scans: list[CanonicalSamples], cfg: TextureConfig, seed: int = 0,
                  start_iteration: int = 0, optimizer_state: dict | None = None,
                  on_step: Callable[[int, int, dict[str, float]], None] | None = None,
                  checkpoint: Callable[[int, dict], None] | None = None,
                  checkpoint_every: int = 0, precision: torch.dtype | None = None,
                  read_every: int = 1) -> dict[str, float]:
    """Fit f^c; returns the last iteration's losses. ``precision``: the nets' matrix products
    (:func:`scanimate.nets.mlp.matmul_precision`); the losses are read back every
    ``read_every`` steps (:func:`scanimate.train.loop.optimizer_step`)."""
    scans = [s for s in scans if s.corner_colors is not None]
    if not scans:
        raise ValueError("no scan has colours")
    device = geometry.box.device
    geometry.requires_grad_(False)
    forward_net.requires_grad_(False)
    total = max(1, cfg.iterations)
    opt, sched = adam_with_decays(model.color_net.parameters(), cfg.lr, total,
                                  cfg.lr_milestones, cfg.lr_gamma, optimizer_state)
    last: dict[str, float] = {}
    for it in range(start_iteration, total):
        share = iteration_share(seed, it, len(scans), cfg.batch_frames)
        loss = logged = None  # an empty share computes nothing but joins the step
        if not share.empty:
            pts, cols, feats, motions = [], [], [], []
            for r in share.rows:
                g = seeded_generator(seed, it, int(r))
                p, c = sample_colored(scans[int(r)], cfg.surface_points, g)
                pts.append(p)
                cols.append(c)
                feats.append(scans[int(r)].features)
                motions.append(scans[int(r)].motion)
            x, target, f = (staged(torch.stack(t), device) for t in (pts, cols, feats))
            m = None if motions[0] is None else staged(torch.stack(motions), device)
            with matmul_precision(precision):
                pred = model(geometry, forward_net, x, f, m)
            loss = (pred - target).abs().sum(-1).mean()
            logged = {"color_l1": loss}
        values = optimizer_step(loss, logged, model.color_net, opt, sched, it, total, on_step,
                                checkpoint, checkpoint_every, share=share,
                                read_every=read_every)
        last = values or last
    return last
