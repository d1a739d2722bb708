"""The pose-conditioned implicit surface f(x, p(x)) of stage 3 (docs/method.md#geometry).

Conventions: ``x`` are canonical points already normalised to the canonical box (about
[-1, 1]^3, see :func:`scanimate.nets.encoding.normalize_to_box`); ``f`` is a signed distance in
those normalised units, **negative inside**, positive outside. Gradients are with respect to the
normalised coordinates; multiply by ``2 / (box_max - box_min)`` (per axis) for world units.

Accuracy of the initial sphere (measured, paper sizes, r = 1, 10 seeds): the random hidden
layers and the softplus offset (log 2 / beta per unit, not small against the ~0.03 pre-activations
of 512-wide layers) make f deviate from |x| - r by 5-18 % of r on average over [-1, 1]^3; the zero
level set lies at 0.64-1.33 r along rays (mean 0.87-1.07 r), the sign is right for > 98 % of the
points farther than 0.3 r from the sphere, and mean |grad f| is 0.83-1.03. Smaller r shrinks the
initial sphere more (the offset is roughly additive).

Architecture (paper): hidden widths (512, 512, 512, 343, 512, 512), one output, the network input
concatenated again to a hidden activation, softplus(beta=100) after every layer but the last,
weight normalisation, geometric initialisation so that f starts as a sphere (IGR, Gropp et al.
2020; SAL, Atzmon & Lipman 2020). The input is ``(gamma(x), cond)``: the positional encoding of x
(L octaves, x itself kept in front) followed by the conditioning vector (the 92-d pose encoding).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.nn.utils.parametrizations import weight_norm

from scanimate.config import SDFNetConfig
from scanimate.nets.encoding import PositionalEncoding
from scanimate.nets.mlp import block_autocast, full_precision


def _init_hidden(layer: nn.Linear, active_inputs: slice | None = None) -> None:
    """He-normal weights ``N(0, 2 / fan_out)``, zero bias; inputs outside ``active_inputs`` get
    zero weights (so they do not perturb the initial sphere)."""
    std = math.sqrt(2.0 / layer.out_features)
    with torch.no_grad():
        layer.bias.zero_()
        if active_inputs is None:
            nn.init.normal_(layer.weight, 0.0, std)
        else:
            layer.weight.zero_()
            nn.init.normal_(layer.weight[:, active_inputs], 0.0, std)


def _init_last(layer: nn.Linear, radius: float) -> None:
    """Weights ``N(sqrt(pi / fan_in), 1e-4)``, bias ``-radius``: with ReLU-like hidden layers
    and He init, ``E[f(x)] = |x| - radius``."""
    with torch.no_grad():
        nn.init.normal_(layer.weight, math.sqrt(math.pi / layer.in_features), 1e-4)
        layer.bias.fill_(-radius)


class SDFNet(nn.Module):
    """f(x, c): signed distance (negative inside) and a feature for the colour net.

    Args:
        cfg: sizes; see :class:`SDFNetConfig`.
    """

    def __init__(self, cfg: SDFNetConfig | None = None):
        super().__init__()
        cfg = cfg or SDFNetConfig()
        self.cfg = cfg
        self.encoding = PositionalEncoding(cfg.num_freqs)
        self.in_dim = self.encoding.out_dim + cfg.cond_dim
        widths = self._layer_widths(cfg, self.in_dim)
        self.skip_layer = cfg.skip_layer
        layers = []
        prev = self.in_dim
        for i, width in enumerate(widths):
            fan_in = prev + (self.in_dim if i == self.skip_layer else 0)
            layers.append(nn.Linear(fan_in, width))
            prev = width
        if cfg.geometric_init:
            self._geometric_init(layers, cfg.init_radius)
        if cfg.zero_output:
            with torch.no_grad():
                nn.init.normal_(layers[-1].weight, 0.0, 1e-4)
                layers[-1].bias.zero_()
        if cfg.use_weight_norm:
            layers = [weight_norm(layer) for layer in layers]
        self.layers = nn.ModuleList(layers)
        self.activation = nn.Softplus(beta=cfg.beta)

    @staticmethod
    def _layer_widths(cfg: SDFNetConfig, in_dim: int) -> list[int]:
        """Output width of every linear layer, the last one being 1."""
        widths = [*cfg.widths, 1]
        skip = cfg.skip_layer
        if skip is not None:
            if not 1 <= skip < len(widths) - 1:
                raise ValueError(f"skip_layer must be in 1..{len(widths) - 2}, got {skip}")
            if cfg.skip_reduce:
                reduced = widths[skip] - in_dim
                if reduced <= 0:
                    raise ValueError(
                        f"skip_reduce: widths[{skip}] = {widths[skip]} must exceed the input "
                        f"size {in_dim}"
                    )
                widths[skip - 1] = reduced
        return widths

    def _geometric_init(self, layers: list[nn.Linear], radius: float) -> None:
        """IGR init; only the xyz inputs get non-zero weights in the first and skip layers."""
        xyz = slice(0, 3)
        for i, layer in enumerate(layers):
            if i == len(layers) - 1:
                _init_last(layer, radius)
            elif i == 0:
                _init_hidden(layer, xyz)
            elif i == self.skip_layer:
                h_dim = layer.in_features - self.in_dim
                _init_hidden(layer, slice(0, h_dim + 3))  # h and the xyz of the input
            else:
                _init_hidden(layer)

    @property
    def feature_dim(self) -> int:
        """Size H of the feature returned by :meth:`forward` (the last hidden width)."""
        return self.layers[-1].in_features

    def net_input(self, x: Tensor, cond: Tensor | None) -> Tensor:
        """(B, N, 3) normalised points and (B, N, C) conditioning -> (B, N, in_dim)."""
        if x.shape[-1] != 3:
            raise ValueError(f"x must be (..., 3), got {tuple(x.shape)}")
        h = self.encoding(x)
        if self.cfg.cond_dim == 0:
            if cond is not None and cond.shape[-1] != 0:
                raise ValueError("this SDFNet has cond_dim = 0 but got a conditioning input")
            return h
        if cond is None or cond.shape[-1] != self.cfg.cond_dim:
            got = None if cond is None else tuple(cond.shape)
            raise ValueError(f"cond must be (..., {self.cfg.cond_dim}), got {got}")
        if cond.shape[:-1] != x.shape[:-1]:
            raise ValueError(f"cond {tuple(cond.shape)} does not match x {tuple(x.shape)}")
        return torch.cat([h, cond.to(h.dtype)], dim=-1)

    def forward(self, x: Tensor, cond: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Signed distance and feature.

        Args:
            x: (B, N, 3) (or any (..., 3)) canonical points normalised to the box.
            cond: (B, N, C) conditioning (the pose encoding), or None when ``cond_dim == 0``.

        Returns:
            sdf (B, N, 1), negative inside; feature (B, N, H): the activation feeding the last
            layer (the second-to-last layer's output, after softplus). Both float32 (see
            :func:`scanimate.nets.mlp.matmul_precision`).
        """
        inp = self.net_input(x, cond)
        with block_autocast(x.device):
            h = inp
            for i, layer in enumerate(self.layers):
                if i == self.skip_layer:
                    h = torch.cat([h, inp.to(h.dtype)], dim=-1) / math.sqrt(2.0)
                if i == len(self.layers) - 1:
                    return full_precision(layer(h)), full_precision(h)
                h = self.activation(layer(h))
        raise AssertionError("unreachable")

    def sdf(self, x: Tensor, cond: Tensor | None = None) -> Tensor:
        """(..., 3) normalised points -> (...,) signed distances (negative inside)."""
        return self.forward(x, cond)[0][..., 0]

    def gradient(
        self, x: Tensor, cond: Tensor | None = None, create_graph: bool = True
    ) -> tuple[Tensor, Tensor]:
        """Signed distance and its spatial gradient by autograd.

        If ``x`` already requires grad and ``cond`` was computed from it, the gradient is the
        total derivative through ``cond`` too; otherwise ``cond`` is held fixed.

        Args:
            x: (B, N, 3) normalised points.
            cond: (B, N, C) or None.
            create_graph: keep the graph of the gradient (needed for the eikonal loss).

        Returns:
            sdf (B, N, 1); grad (B, N, 3) = df/dx in normalised units.
        """
        return spatial_gradient(lambda p: self.forward(p, cond)[0], x, create_graph)

    def value_and_gradient(self, x: Tensor, cond: Tensor | None = None
                           ) -> tuple[Tensor, Tensor, Tensor]:
        """Signed distance, feature and the spatial gradient with ``cond`` held fixed, the
        gradient written out as a reverse pass of explicit matrix products.

        The same values as :meth:`forward` and :meth:`gradient` (up to rounding), but the
        gradient is a plain differentiable expression of the weights: a loss on it (the
        eikonal term) is backpropagated once, with no double-backward of softplus, and every
        matrix product, the gradient's included, runs in the precision that
        :func:`scanimate.nets.mlp.matmul_precision` asks for; activations and the gradient
        are float32. Uses softplus' derivative sigmoid(beta z).

        Args:
            x: (B, N, 3) normalised points.
            cond: (B, N, C) or None.

        Returns:
            sdf (B, N, 1); feature (B, N, H) as :meth:`forward`; grad (B, N, 3) = df/dx in
            normalised units (float32 under reduced precision).
        """
        with block_autocast(x.device):
            return self._value_and_gradient(x, cond)

    def _value_and_gradient(self, x: Tensor, cond: Tensor | None
                            ) -> tuple[Tensor, Tensor, Tensor]:
        beta = self.cfg.beta
        inp = self.net_input(x, cond)
        enc_dim = self.encoding.out_dim
        weights = [layer.weight for layer in self.layers]  # weight norm computed once
        if self.skip_layer is not None:  # the skip's 1/sqrt(2) folded into its weights
            weights[self.skip_layer] = weights[self.skip_layer] / math.sqrt(2.0)
        last = len(self.layers) - 1
        slopes = []  # (B, N, width) sigmoid(beta z) of every hidden layer
        h = inp
        for i, layer in enumerate(self.layers):
            if i == self.skip_layer:
                h = torch.cat([h, inp.to(h.dtype)], dim=-1)
            z = F.linear(h, weights[i], layer.bias)
            if i == last:
                sdf, feature = full_precision(z), h
                break
            h = F.softplus(z, beta=beta)
            slopes.append(torch.sigmoid(beta * z))
        # reverse pass: d f / d (each layer's input), only the encoded point's columns of inp;
        # in the activations' precision (bfloat16 under matmul_precision), summed in float32
        delta = weights[last][0].to(slopes[-1].dtype) * slopes[last - 1]  # df/dz, last hidden
        grad_enc = None
        for i in range(last - 1, -1, -1):
            w = weights[i]
            if i == 0:
                part = full_precision(torch.matmul(delta, w[:, :enc_dim]))
                grad_enc = part if grad_enc is None else grad_enc + part
                break
            if i == self.skip_layer:
                h_dim = w.shape[1] - self.in_dim
                cols = torch.cat([w[:, :h_dim], w[:, h_dim:h_dim + enc_dim]], dim=1)
                both = torch.matmul(delta, cols)
                grad_h = both[..., :h_dim]
                part = full_precision(both[..., h_dim:])
                grad_enc = part if grad_enc is None else grad_enc + part
            else:
                grad_h = torch.matmul(delta, w)
            delta = grad_h * slopes[i - 1]
        return sdf, full_precision(feature), self.encoding.backward_to_input(x, grad_enc)


def spatial_gradient(fn, x: Tensor, create_graph: bool = True) -> tuple[Tensor, Tensor]:
    """``fn(x)`` (B, N, 1) and its gradient (B, N, 3) in the (B, N, 3) points, by autograd.

    ``x`` is used as given when it already requires grad (so anything ``fn`` computes from it
    is differentiated through), otherwise a detached copy that requires grad."""
    with torch.enable_grad():
        if not x.requires_grad:
            x = x.detach().requires_grad_(True)
        f = fn(x)
        (grad,) = torch.autograd.grad(f, x, torch.ones_like(f), create_graph=create_graph)
    return f, grad
