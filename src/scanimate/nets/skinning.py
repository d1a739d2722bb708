"""Skinning fields: the forward net g^c(x) in canonical space and the inverse net g^s(x, z_i)
in posed space, both predicting softmax weights over the 24 joints
(docs/method.md#skinning-nets)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from scanimate.body import lbs
from scanimate.body.skeleton import NUM_JOINTS
from scanimate.body.weight_field import (
    body_weight_grid,
    diffused_weight_grid,
    legs_weight_grid,
    pelvis_weight_grid,
    sample_weight_grid,
)
from scanimate.config import SkinningNetConfig
from scanimate.nets.encoding import PositionalEncoding, enlarge_box, normalize_to_box
from scanimate.nets.mlp import SkipMLP

PRIOR_FIELDS = ("nearest", "diffused", "pelvis", "legs")
"""The values of ``SkinningNetConfig.prior_field``."""
PRIOR_FLOOR = 1e-6
"""Smallest prior weight before the log: a joint the body field gives 0 starts at -13.8."""


def add_log_prior(logits: Tensor, prior: Tensor) -> Tensor:
    """(..., 24) logits plus the log of (..., 24) prior weights (floored at PRIOR_FLOOR), so
    the softmax of the sum is the prior when the logits are 0."""
    return logits + prior.clamp_min(PRIOR_FLOOR).log()


def prior_weight_grid(body_vertices: Tensor, body_weights: Tensor, box: Tensor,
                      cfg: SkinningNetConfig) -> Tensor:
    """The (nx, ny, nz, 24) body-weight grid over the (2, 3) canonical ``box`` that
    ``cfg.prior_field`` names, from the (V, 3) canonical body and its (V, 24) weights."""
    if cfg.prior_field == "nearest":
        return body_weight_grid(body_vertices, body_weights, box, cfg.prior_cell,
                                cfg.prior_neighbours)
    if cfg.prior_field == "diffused":
        if cfg.prior_diffusion_margin < 0 or cfg.prior_diffusion_iterations < 0:
            raise ValueError("prior_diffusion_margin and prior_diffusion_iterations must be "
                             ">= 0")
        return diffused_weight_grid(body_vertices, body_weights, box, cfg.prior_cell,
                                    cfg.prior_neighbours, cfg.prior_diffusion_margin,
                                    cfg.prior_diffusion_iterations)
    if cfg.prior_field == "pelvis":
        if cfg.prior_diffusion_margin < 0:
            raise ValueError("prior_diffusion_margin must be >= 0")
        return pelvis_weight_grid(body_vertices, body_weights, box, cfg.prior_cell,
                                  cfg.prior_neighbours, cfg.prior_diffusion_margin)
    if cfg.prior_field == "legs":
        if cfg.prior_diffusion_margin < 0:
            raise ValueError("the legs field's margin (prior_legs_margin, which a run gives it "
                             "as prior_diffusion_margin) must be >= 0")
        return legs_weight_grid(body_vertices, body_weights, box, cfg.prior_cell,
                                cfg.prior_neighbours, cfg.prior_diffusion_margin)
    raise ValueError(f"prior_field must be one of {', '.join(PRIOR_FIELDS)}, got "
                     f"{cfg.prior_field!r}")


def _zero_last_layer(mlp: SkipMLP) -> None:
    """Zero the output layer: a net that learns a correction starts at none."""
    nn.init.zeros_(mlp.layers[-1].weight)
    nn.init.zeros_(mlp.layers[-1].bias)


class ForwardSkinningNet(nn.Module):
    """g^c: canonical point -> skinning weights.

    Args:
        canonical_box: (2, 3) the canonical box (metres; the run's, margin included): the
            net's input is normalised by it and the body-weight grid spans it.
        cfg: sizes.
        body_vertices: (V, 3) canonical body, needed when ``cfg.forward_prior == "body"``.
        body_weights: (V, 24) its weights, likewise. The grid is the one
            ``cfg.prior_field`` names (:func:`prior_weight_grid`).
    """

    def __init__(self, canonical_box: Tensor, cfg: SkinningNetConfig | None = None,
                 body_vertices: Tensor | None = None, body_weights: Tensor | None = None):
        super().__init__()
        cfg = cfg or SkinningNetConfig()
        self.register_buffer("box", canonical_box.float().clone())
        self.encoding = PositionalEncoding(cfg.forward_freqs)
        self.mlp = SkipMLP(self.encoding.out_dim, (*cfg.widths, NUM_JOINTS), cfg.skip_layer,
                           negative_slope=cfg.leaky_slope)
        if cfg.forward_prior == "body":
            if body_vertices is None or body_weights is None:
                raise ValueError('forward_prior "body" needs the body vertices and weights')
            # Rebuilt from the body at construction, not saved: checkpoints stay small.
            grid = prior_weight_grid(body_vertices, body_weights, self.box, cfg)
            self.register_buffer("prior_grid", grid, persistent=False)
            _zero_last_layer(self.mlp)
        elif cfg.forward_prior == "none":
            self.prior_grid = None
        else:
            raise ValueError(f"forward_prior must be 'none' or 'body', got {cfg.forward_prior!r}")

    def prior(self, x: Tensor) -> Tensor:
        """(..., 3) canonical points -> (..., 24) body-weight field (needs the "body" prior)."""
        return sample_weight_grid(self.prior_grid, self.box, x)

    def forward(self, x: Tensor) -> Tensor:
        """(B, N, 3) or (N, 3) canonical points -> same leading dims x 24, rows sum to 1."""
        logits = self.mlp(self.encoding(normalize_to_box(x, self.box)))
        if self.prior_grid is not None:
            logits = add_log_prior(logits, self.prior(x))
        return torch.softmax(logits, dim=-1)


def pose_features(pose: Tensor) -> Tensor:
    """(B, 72) axis-angle -> (B, 207) flattened R_j - I of the 23 non-root joints."""
    rot = lbs.pose_to_matrices(pose)[:, 1:]
    return (rot - torch.eye(3, dtype=rot.dtype, device=rot.device)).flatten(1)


class InverseSkinningNet(nn.Module):
    """g^s: posed point + per-scan code -> skinning weights.

    Args:
        num_scans: rows of the latent table (auto-decoding).
        cfg: sizes; ``cfg.inverse_mode == "pose"`` regresses the code from the pose instead.
    """

    def __init__(self, num_scans: int, cfg: SkinningNetConfig | None = None):
        super().__init__()
        cfg = cfg or SkinningNetConfig()
        self.cfg = cfg
        self.encoding = PositionalEncoding(cfg.inverse_freqs)
        if cfg.inverse_mode == "latent":
            self.latents = nn.Embedding(num_scans, cfg.latent_dim)
            std = cfg.latent_init_std
            nn.init.normal_(self.latents.weight, 0.0,
                            1.0 / cfg.latent_dim**0.5 if std is None else std)
            self.pose_encoder = None
        elif cfg.inverse_mode == "pose":
            self.latents = None
            self.pose_encoder = nn.Linear(9 * (NUM_JOINTS - 1), cfg.latent_dim)
        else:
            raise ValueError(f"inverse_mode must be 'latent' or 'pose', got {cfg.inverse_mode!r}")
        in_dim = self.encoding.out_dim + cfg.latent_dim
        self.mlp = SkipMLP(in_dim, (*cfg.widths, NUM_JOINTS), cfg.skip_layer,
                           negative_slope=cfg.leaky_slope)
        if cfg.inverse_prior not in ("none", "body"):
            raise ValueError(f"inverse_prior must be 'none' or 'body', got {cfg.inverse_prior!r}")
        self.uses_prior = cfg.inverse_prior == "body"
        if self.uses_prior:
            _zero_last_layer(self.mlp)

    def codes(self, scan_index: Tensor | None = None, pose: Tensor | None = None) -> Tensor:
        """(B,) scan indices (latent mode) or (B, 72) poses (pose mode) -> (B, latent_dim)."""
        if self.latents is not None:
            if scan_index is None:
                raise ValueError("latent mode needs scan indices")
            return self.latents(scan_index)
        if pose is None:
            raise ValueError("pose mode needs the poses")
        return self.pose_encoder(pose_features(pose))

    def forward(self, x: Tensor, box: Tensor, code: Tensor, prior: Tensor | None = None
                ) -> Tensor:
        """Weights at posed points.

        Args:
            x: (B, N, 3) points in posed space.
            box: (B, 2, 3) posed body boxes (the margin is added here).
            code: (B, latent_dim) from :meth:`codes`.
            prior: (B, N, 24) weights of each point's nearest posed body vertex (or the
                diffused field's, :meth:`~scanimate.models.skinning.SkinningModel.body_prior`);
                needed (and only read) when ``cfg.inverse_prior == "body"``.

        Returns:
            (B, N, 24), rows sum to 1.
        """
        box = enlarge_box(box, self.cfg.inverse_box_margin)
        h = self.encoding(normalize_to_box(x, box))
        h = torch.cat([h, code[:, None].expand(-1, x.shape[1], -1)], dim=-1)
        logits = self.mlp(h)
        if self.uses_prior:
            if prior is None:
                raise ValueError('inverse_prior "body" needs the nearest body weights')
            logits = add_log_prior(logits, prior)
        return torch.softmax(logits, dim=-1)
