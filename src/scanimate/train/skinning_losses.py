"""The skinning losses of docs/method.md#skinning-losses, each a small pure function.

Weights are (B, N, 24) rows summing to 1; points are (B, N, 3) in metres. "Squared error"
terms sum over the 24 joints and average over points; L1 terms sum over the coordinates or joints
and average over points or triangles. (The authors' code averages E_B and E_S over the joints as
well, and E_C'' over the coordinates: with the same lambdas those terms weigh 24 and 3 times
more here. Their E_Sm divides by all sampled triangles, the left-out ones counting 0, where
this one divides by the kept ones. E_C', E_Sp and E_Z reduce as theirs do.)
"""

from __future__ import annotations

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
    """E_Sp: mean over points of sum_j |w_j|^power (favours few joints per point when
    power < 1); ``power`` is ``skinning.sparsity_power``."""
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
