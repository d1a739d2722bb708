"""The colour field f^c (docs/method.md#texture): same widths as the SDF net, 3 outputs, input =
the SDF net's input concatenated with its second-to-last activation."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from scanimate.nets.mlp import SkipMLP


class ColorNet(nn.Module):
    """RGB in [0, 1] (sigmoid output).

    Args:
        in_dim: size of the SDF net's input (encoded point + pose encoding).
        feature_dim: size of its second-to-last activation.
        widths: hidden widths (the SDF net's).
        skip_layer: layer that gets the input concatenated again (None: no skip).
        beta: softplus sharpness.
    """

    def __init__(self, in_dim: int, feature_dim: int, widths: Sequence[int],
                 skip_layer: int | None = None, beta: float = 100.0):
        super().__init__()
        self.in_dim = in_dim + feature_dim
        self.mlp = SkipMLP(self.in_dim, (*widths, 3), skip_layer,
                           activation=lambda: nn.Softplus(beta=beta))

    def forward(self, net_input: Tensor, feature: Tensor) -> Tensor:
        """(B, N, in_dim) and (B, N, feature_dim) -> (B, N, 3) colours."""
        return torch.sigmoid(self.mlp(torch.cat([net_input, feature], dim=-1)))
