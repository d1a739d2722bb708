"""MLP blocks: fully connected layers with the input concatenated again into a hidden layer."""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Callable, Iterator, Sequence

import torch
from torch import Tensor, nn

_MATMUL_DTYPE: contextvars.ContextVar[torch.dtype | None] = contextvars.ContextVar(
    "scanimate_matmul_dtype", default=None)


POINT_CHUNK = 8192
"""Points per call when a net is evaluated at many points outside training (canonicalisation,
animation): on a CPU the activations of such a chunk stay in the cache, which 65536-point
chunks do not (``scripts/bench_animate.py --net-chunk`` compares sizes)."""


@contextlib.contextmanager
def matmul_precision(dtype: torch.dtype | None) -> Iterator[None]:
    """Within this context the MLP blocks (:class:`SkipMLP`, the SDF net) run their layers
    under ``torch.autocast`` in ``dtype`` (``torch.bfloat16``): matrix products in that
    precision, the backward pass of what was computed here too; weights stay float32 and the
    blocks return float32, so what the caller does with their outputs (softmax, skinning,
    losses) is float32. ``None`` (the default outside any context): float32 throughout.
    ``torch.float32`` (``precision=tf32``): float32 throughout, except that CUDA's float32
    matrix products may use TF32 tensor cores (inputs rounded to a 10-bit mantissa, sums in
    float32); the same as ``None`` on a CPU."""
    tf32 = dtype == torch.float32
    token = _MATMUL_DTYPE.set(None if tf32 else dtype)
    if tf32:
        previous = torch.backends.cuda.matmul.fp32_precision
        torch.backends.cuda.matmul.fp32_precision = "tf32"
    try:
        yield
    finally:
        _MATMUL_DTYPE.reset(token)
        if tf32:
            torch.backends.cuda.matmul.fp32_precision = previous


def full_precision(t: Tensor) -> Tensor:
    """``t`` as float32 when autocast left it in a half type, else unchanged (float64 stays)."""
    return t.float() if t.dtype in (torch.bfloat16, torch.float16) else t


def block_autocast(device: torch.device) -> contextlib.AbstractContextManager:
    """The autocast context an MLP block enters for its layers on ``device``: the one
    :func:`matmul_precision` asks for, or a no-op."""
    dtype = _MATMUL_DTYPE.get()
    if dtype is None:
        return contextlib.nullcontext()
    return torch.autocast(device.type, dtype=dtype)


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
        """(..., in_dim) -> (..., widths[-1]), float32 (see :func:`matmul_precision`)."""
        with block_autocast(x.device):
            h = x
            for i, layer in enumerate(self.layers):
                if i == self.skip_layer:
                    h = torch.cat([h, x.to(h.dtype)], dim=-1)
                h = layer(h)
                if i < len(self.acts):
                    h = self.acts[i](h)
        return full_precision(h)
