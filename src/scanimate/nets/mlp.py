"""MLP blocks: fully connected layers with the input concatenated again into a hidden layer."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import Tensor, nn


class SkipMLP(nn.Module):
    """y = MLP(x) with x concatenated again to the input of one hidden layer.

    Args:
        in_dim: input size.
        widths: output size of each layer, the last being the output size, e.g. (256, 256, 256, 24).
        skip_layer: index of the layer whose input gets x concatenated (1 = the 2nd layer), or
            None for no skip.
        activation: makes the module applied after every layer but the last; None:
            ``LeakyReLU(negative_slope)``.
        negative_slope: slope of that default LeakyReLU for x < 0
            (``skinning.net.leaky_slope``).
    """

    def __init__(
        self,
        in_dim: int,
        widths: Sequence[int],
        skip_layer: int | None = 1,
        activation: Callable[[], nn.Module] | None = None,
        negative_slope: float = 0.2,
    ):
        super().__init__()
        if activation is None:
            def activation() -> nn.Module:
                return nn.LeakyReLU(negative_slope)
        self.skip_layer = skip_layer
        layers = []
        prev = in_dim
        for i, width in enumerate(widths):
            fan_in = prev + (in_dim if i == skip_layer else 0)
            layers.append(nn.Linear(fan_in, width))
            prev = width
        self.layers = nn.ModuleList(layers)
        self.acts = nn.ModuleList(activation() for _ in widths[:-1])

    @property
    def out_dim(self) -> int:
        return self.layers[-1].out_features

    def forward(self, x: Tensor) -> Tensor:
        """(..., in_dim) -> (..., widths[-1])."""
        h = x
        for i, layer in enumerate(self.layers):
            if i == self.skip_layer:
                h = torch.cat([h, x], dim=-1)
            h = layer(h)
            if i < len(self.acts):
                h = self.acts[i](h)
        return h
