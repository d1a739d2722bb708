"""Input encodings: box normalisation and sinusoidal positional encoding."""

from __future__ import annotations

import torch
from torch import Tensor, nn


def normalize_to_box(points: Tensor, box: Tensor) -> Tensor:
    """Map points into [-1, 1]^3 by an axis-aligned box.

    Args:
        points: (B, N, 3) or (N, 3).
        box: (2, 3) min/max corners, or (B, 2, 3) one box per batch item.

    Returns:
        Same shape as ``points``; inside the box -> [-1, 1].
    """
    if box.dim() == 2:
        lo, hi = box[0], box[1]
    else:
        lo, hi = box[:, None, 0], box[:, None, 1]
    return 2.0 * (points - lo) / (hi - lo) - 1.0


def enlarge_box(box: Tensor, fraction: float) -> Tensor:
    """Grow a (..., 2, 3) box by ``fraction`` of its size on each side."""
    size = box[..., 1, :] - box[..., 0, :]
    return torch.stack([box[..., 0, :] - fraction * size, box[..., 1, :] + fraction * size], -2)


class PositionalEncoding(nn.Module):
    """gamma(x) = (x, sin(b 2^0 x), cos(b 2^0 x), ..., sin(b 2^(L-1) x), cos(b 2^(L-1) x)).

    The default ``base`` b = 1 gives the angular frequencies 2^0..2^(L-1) of
    docs/method.md#skinning-nets (the authors' embedder, as in NeRF's code); b = pi is NeRF's paper
    form, pi times finer. On [-1, 1] box coordinates with L = 8 the finest period is then 2 pi / 128
    of a half box, about 6 cm on a body; with pi it is 2 cm, which an under-trained skinning net
    turns into speckle.

    Args:
        num_freqs: L, the number of octaves.
        include_input: keep x itself in front.
        in_dim: size of the last input dimension (3 for points).
        base: angular frequency of the first octave.
    """

    def __init__(self, num_freqs: int, include_input: bool = True, in_dim: int = 3,
                 base: float = 1.0):
        super().__init__()
        self.num_freqs = num_freqs
        self.include_input = include_input
        self.in_dim = in_dim
        self.register_buffer(
            "freqs", base * 2.0 ** torch.arange(num_freqs, dtype=torch.float32), persistent=False
        )

    @property
    def out_dim(self) -> int:
        return self.in_dim * (2 * self.num_freqs + int(self.include_input))

    def forward(self, x: Tensor) -> Tensor:
        """(..., D) -> (..., D * (2L + 1)) (or 2L without the input)."""
        scaled = x[..., None, :] * self.freqs[:, None]  # (..., L, D)
        parts = [torch.sin(scaled), torch.cos(scaled)]
        enc = torch.stack(parts, dim=-2).flatten(-3)  # (..., L*2*D)
        return torch.cat([x, enc], dim=-1) if self.include_input else enc

    def backward_to_input(self, x: Tensor, grad_out: Tensor) -> Tensor:
        """The chain rule through the encoding: d(loss)/dx (..., D) from d(loss)/d(gamma(x))
        ``grad_out`` (..., out_dim), at the (..., D) inputs ``x``; differentiable."""
        d = self.in_dim
        x = x.to(grad_out.dtype)
        scaled = x[..., None, :] * self.freqs[:, None]  # (..., L, D)
        if self.include_input:
            grad_x, grad_out = grad_out[..., :d], grad_out[..., d:]
        else:
            grad_x = torch.zeros_like(x)
        g = grad_out.unflatten(-1, (self.num_freqs, 2, d))  # (..., L, sin|cos, D)
        per_octave = g[..., 0, :] * torch.cos(scaled) - g[..., 1, :] * torch.sin(scaled)
        return grad_x + (per_octave * self.freqs[:, None]).sum(-2)
