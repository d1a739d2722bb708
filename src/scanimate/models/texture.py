"""The texture model of a run: the colour field f^c on top of the (frozen) geometry model; it
reads the SDF net's input and its second-to-last activation (docs/method.md#texture)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from scanimate.config import TextureConfig
from scanimate.models.geometry import GeometryModel
from scanimate.nets.color import ColorNet


class TextureModel(nn.Module):
    """f^c on top of a (frozen) geometry model."""

    def __init__(self, geometry: GeometryModel, cfg: TextureConfig):
        super().__init__()
        self.cfg = cfg
        sdf = geometry.sdf_net
        self.color_net = ColorNet(sdf.in_dim, sdf.feature_dim, cfg.widths, cfg.skip_layer)

    def forward(self, geometry: GeometryModel, forward_net: nn.Module, x: Tensor,
                features: Tensor, motion: Tensor | None = None) -> Tensor:
        """Colours (B, N, 3) at canonical points (B, N, 3) for pose features (B, 23, 4) (and
        the (B, L, 99) recent motion of a geometry that sees it)."""
        with torch.no_grad():
            cond = geometry.condition(x, features, forward_net, motion)
            x_n = geometry.normalize(x)
            inp = geometry.sdf_net.net_input(x_n, cond)
            _, feature = geometry.sdf_net(x_n, cond)
        return self.color_net(inp, feature)
