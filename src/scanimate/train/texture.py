"""Stage 4: the texture field (METHOD.md section 5). Geometry and skinning are frozen; the colour
net reads the SDF net's input and its second-to-last activation, and is fitted with L1 to the
scan colours at points sampled on kept triangles of the canonical scans."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from scanimate.nets.color import ColorNet
from scanimate.train.geometry import CanonicalSamples, GeometryModel, sample_colored
from scanimate.train.loop import (
    adam_with_decays,
    iteration_rows,
    optimizer_step,
    seeded_generator,
)


@dataclass
class TextureConfig:
    """Texture stage settings (paper defaults unless marked)."""

    widths: tuple[int, ...] = (512, 512, 512, 343, 512, 512)
    """Hidden widths (the paper uses the SDF net's)."""
    skip_layer: int | None = 4
    iterations: int = 5000
    """Not stated in the paper; our default for the paper preset."""
    batch_frames: int = 4
    surface_points: int = 5000
    lr: float = 0.001
    lr_milestones: tuple[float, ...] = (0.5, 0.75)
    lr_gamma: float = 0.1


class TextureModel(nn.Module):
    """f^c on top of a (frozen) geometry model."""

    def __init__(self, geometry: GeometryModel, cfg: TextureConfig | None = None):
        super().__init__()
        cfg = cfg or TextureConfig()
        self.cfg = cfg
        sdf = geometry.sdf_net
        self.color_net = ColorNet(sdf.in_dim, sdf.feature_dim, cfg.widths, cfg.skip_layer)

    def forward(self, geometry: GeometryModel, forward_net: nn.Module, x: Tensor,
                features: Tensor) -> Tensor:
        """Colours (B, N, 3) at canonical points (B, N, 3) for pose features (B, 23, 4)."""
        with torch.no_grad():
            cond = geometry.condition(x, features, forward_net)
            x_n = geometry.normalize(x)
            inp = geometry.sdf_net.net_input(x_n, cond)
            _, feature = geometry.sdf_net(x_n, cond)
        return self.color_net(inp, feature)


def train_texture(model: TextureModel, geometry: GeometryModel, forward_net: nn.Module,
                  scans: list[CanonicalSamples], cfg: TextureConfig, seed: int = 0,
                  start_iteration: int = 0, optimizer_state: dict | None = None,
                  on_step: Callable[[int, int, dict[str, float]], None] | None = None,
                  checkpoint: Callable[[int, dict], None] | None = None,
                  checkpoint_every: int = 0) -> dict[str, float]:
    """Fit f^c; returns the last iteration's losses."""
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
        rows = iteration_rows(seed, it, len(scans), cfg.batch_frames)
        pts, cols, feats = [], [], []
        for r in rows:
            g = seeded_generator(seed, it, int(r))
            p, c = sample_colored(scans[int(r)], cfg.surface_points, g)
            pts.append(p)
            cols.append(c)
            feats.append(scans[int(r)].features)
        x, target, f = (torch.stack(t).to(device) for t in (pts, cols, feats))
        pred = model(geometry, forward_net, x, f)
        loss = (pred - target).abs().sum(-1).mean()
        last = optimizer_step(loss, {"color_l1": loss}, model.color_net, opt, sched, it, total,
                              on_step, checkpoint, checkpoint_every)
    return last
