"""The skinning losses of METHOD.md section 2, each a small pure function.

Weights are (B, N, 24) rows summing to 1; points are (B, N, 3) in metres. "Squared error"
terms sum over the 24 joints and average over points; L1 terms sum over the coordinates or joints
and average over points or triangles.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


def body_loss(predicted: Tensor, body_weights: Tensor) -> Tensor:
    """E_B (one net): squared error to the body model's weights at body vertices.

    Args:
        predicted: (B, V, 24) net weights at body vertices.
        body_weights: (V, 24) or (B, V, 24).
    """
    return (predicted - body_weights).pow(2).sum(-1).mean()


def scan_prior_loss(predicted: Tensor, nearest_body_weights: Tensor) -> Tensor:
    """E_S: squared error to the weights of the nearest posed body vertex (a weak prior).

    Args:
        predicted: (B, N, 24) g^s at scan points.
        nearest_body_weights: (B, N, 24).
    """
    return (predicted - nearest_body_weights).pow(2).sum(-1).mean()


def weight_cycle_loss(canonical_weights: Tensor, posed_weights: Tensor) -> Tensor:
    """E_C': squared difference between g^c(x_c) and g^s(x, z), both (B, N, 24)."""
    return (canonical_weights - posed_weights).pow(2).sum(-1).mean()


def position_cycle_loss(reposed: Tensor, points: Tensor) -> Tensor:
    """E_C'': L1 between LBS(x_c; g^c(x_c)) and the scan point x, both (B, N, 3)."""
    return (reposed - points).abs().sum(-1).mean()


def sparsity_loss(weights: Tensor, power: float = 0.8) -> Tensor:
    """E_Sp: mean over points of sum_j |w_j|^power (favours few joints per point)."""
    return weights.abs().clamp_min(1e-12).pow(power).sum(-1).mean()


def smoothness_loss(corner_weights: Tensor, keep: Tensor | None = None) -> Tensor:
    """E_Sm: L1 between the weights at the three corners of sampled triangles.

    Args:
        corner_weights: (B, T, 3, 24) weights at each triangle's corners.
        keep: (B, T) bool, False for triangles left out (concave regions); None keeps all.
    """
    w = corner_weights
    diff = (w[:, :, 0] - w[:, :, 1]).abs() + (w[:, :, 1] - w[:, :, 2]).abs() + (
        w[:, :, 2] - w[:, :, 0]
    ).abs()
    per_tri = diff.sum(-1)  # (B, T)
    if keep is None:
        return per_tri.mean()
    keep = keep.to(per_tri.dtype)
    return (per_tri * keep).sum() / keep.sum().clamp_min(1.0)


def latent_loss(codes: Tensor) -> Tensor:
    """E_Z: mean L2 norm of the (B, D) latent codes."""
    return codes.norm(dim=-1).mean()


@dataclass
class SkinningLossWeights:
    """lambda of each term (METHOD.md stage 2 defaults)."""

    body: float = 10.0
    scan_prior: float = 1.0
    weight_cycle: float = 1.0
    position_cycle: float = 1.0
    sparsity: float = 0.001
    smoothness: float = 0.1
    latent: float = 0.01

    def as_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


def total_loss(terms: dict[str, Tensor], weights: dict[str, float]) -> Tensor:
    """sum_k lambda_k E_k over the terms present, skipping zero weights."""
    out = None
    for name, value in terms.items():
        lam = weights.get(name, 0.0)
        if lam == 0.0:
            continue
        out = lam * value if out is None else out + lam * value
    if out is None:
        raise ValueError("no active loss term")
    return out


def concave_vertices(
    vertices: Tensor, normals: Tensor, edges: Tensor, threshold: float = 0.2
) -> Tensor:
    """Concave-region detection from a discrete mean curvature (METHOD.md section 3, impl).

    c_v = mean over edges (v, u) of ((x_u - x_v) . (n_u - n_v)) / |x_u - x_v|^2 (1/metres,
    positive on convex bumps), H = c / 20 + 0.5, concave where -H >= threshold.

    Args:
        vertices: (V, 3); normals: (V, 3) unit; edges: (E, 2) unique undirected edges.

    Returns:
        (V,) bool.
    """
    a, b = edges[:, 0], edges[:, 1]
    dx = vertices[b] - vertices[a]
    dn = normals[b] - normals[a]
    val = (dx * dn).sum(-1) / dx.pow(2).sum(-1).clamp_min(1e-12)
    total = torch.zeros(vertices.shape[0], dtype=vertices.dtype)
    count = torch.zeros_like(total)
    total.index_add_(0, a, val).index_add_(0, b, val)
    count.index_add_(0, a, torch.ones_like(val)).index_add_(0, b, torch.ones_like(val))
    curvature = total / count.clamp_min(1.0)
    h = curvature / 20.0 + 0.5
    return -h >= threshold
