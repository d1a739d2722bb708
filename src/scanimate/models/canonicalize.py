"""Canonicalising the scans (docs/method.md#canonicalisation): inverse LBS of every scan
vertex with g^s, then removal of the triangles the warp distorted.

Optionally (impl, ``skinning.refine_iterations``) the g^s weights only start a fixed-point
solve of the position cycle LBS(x_c; g^c(x_c)) = x, so that each canonical point is one the
forward net carries back onto the scan: g^c works in canonical space, where the arm and the
torso that the posed space folds together are apart.

A triangle is dropped when any canonical edge is longer than ``stretch`` times its posed
length, shorter than ``shrink`` times it (``skinning.distortion_stretch`` / ``_shrink``), or
when it touches a hole's boundary.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from scanimate.models.posed_scan import PosedScan


@dataclass
class CanonicalScan:
    """One scan carried to canonical space.

    Attributes:
        id: frame id.
        vertices: (N, 3) canonical vertices.
        faces: (F, 3) the scan's faces.
        keep: (F,) bool, triangles kept after the distortion filter.
        colors: (N, 3) or None.
        weights: (N, 24) weights used for the warp (g^s, refined with g^c when asked).
        posed_areas: (F,) triangle areas of the scan before the warp (m^2).
    """

    id: str
    vertices: Tensor
    faces: Tensor
    keep: Tensor
    colors: Tensor | None
    weights: Tensor
    posed_areas: Tensor

    @property
    def kept_area_fraction(self) -> float:
        """Fraction of the scan's own (posed) area on kept triangles."""
        return float(self.posed_areas[self.keep].sum() / self.posed_areas.sum().clamp_min(1e-12))


def edge_lengths(vertices: Tensor, faces: Tensor) -> Tensor:
    """(F, 3) lengths of edges (0-1, 1-2, 2-0) of each triangle."""
    v = vertices[faces]
    return torch.stack([(v[:, 1] - v[:, 0]).norm(dim=-1), (v[:, 2] - v[:, 1]).norm(dim=-1),
                        (v[:, 0] - v[:, 2]).norm(dim=-1)], dim=1)


def distortion_mask(
    posed: Tensor, canonical: Tensor, faces: Tensor, boundary: Tensor | None = None,
    stretch: float = 4.0, shrink: float = 0.1,
) -> Tensor:
    """(F,) bool, True for triangles to keep.

    Args:
        posed: (N, 3) vertices before the warp; canonical: (N, 3) after it.
        faces: (F, 3).
        boundary: (N,) bool, vertices on a hole's rim (their triangles are dropped), or None.
        stretch / shrink: limits on the canonical / posed edge-length ratio
            (``skinning.distortion_stretch`` / ``skinning.distortion_shrink``).
    """
    before = edge_lengths(posed, faces)
    after = edge_lengths(canonical, faces)
    ratio = after / before.clamp_min(1e-12)
    keep = ((ratio <= stretch) & (ratio >= shrink)).all(dim=1)
    if boundary is not None:
        keep &= ~boundary[faces].any(dim=1)
    return keep


@torch.no_grad()
def canonicalize_scan(
    scan: PosedScan, weights_fn, stretch: float = 4.0, shrink: float = 0.1,
) -> CanonicalScan:
    """Warp one scan to canonical space.

    Args:
        scan: the posed scan.
        weights_fn: (1, N, 3) posed points -> (1, N, 24) weights (g^s with this scan's code,
            or any other rule, e.g. the nearest-body baseline).
        stretch / shrink: the distortion limits of :func:`distortion_mask`.
    """
    from scanimate.body import lbs

    x = scan.vertices[None]
    w = weights_fn(x)
    canon = lbs.inverse_lbs(x, w, scan.transforms[None])[0]
    keep = distortion_mask(scan.vertices, canon, scan.faces, scan.boundary_vertices,
                           stretch, shrink)
    return CanonicalScan(scan.id, canon, scan.faces, keep, scan.colors, w[0], scan.face_areas)


def learned_weights_fn(model, scan: PosedScan, refine_iterations: int = 0):
    """g^s of a trained :class:`~scanimate.models.skinning.SkinningModel` for one scan, refined
    by ``refine_iterations`` steps of :func:`refine_weights` with its g^c."""
    index = torch.tensor([scan.index], device=scan.vertices.device)
    code = model.codes(index, scan.pose[None])

    def fn(x: Tensor) -> Tensor:
        w = model.inverse_weights(x, scan.box[None], code, model.scan_prior(scan, x))
        return refine_weights(x, w, scan.transforms[None], model.forward_weights,
                              refine_iterations)
    return fn


def refine_weights(x: Tensor, weights: Tensor, transforms: Tensor, forward_fn,
                   iterations: int) -> Tensor:
    """Fixed-point iterations on the position cycle: w <- g^c(invLBS(x; w)).

    A fixed point w* has canonical point x_c = invLBS(x; w*) with g^c(x_c) = w*, so that
    LBS(x_c; g^c(x_c)) = x exactly: forward skinning carries the canonical scan back onto the
    scan. The weights are then g^c's, taken in canonical space where the limbs are apart.

    Args:
        x: (B, N, 3) posed points.
        weights: (B, N, 24) starting weights (g^s).
        transforms: (B, 24, 4, 4) bone transforms.
        forward_fn: (B, N, 3) canonical points -> (B, N, 24) weights (g^c).
        iterations: number of steps (0 returns ``weights``).

    Returns:
        (B, N, 24) weights.
    """
    from scanimate.body import lbs

    for _ in range(iterations):
        weights = forward_fn(lbs.inverse_lbs(x, weights, transforms))
    return weights


def nearest_body_weights_fn(body_weights: Tensor, scan: PosedScan):
    """Baseline without learning: each point takes its nearest posed body vertex's weights."""
    def fn(x: Tensor) -> Tensor:
        return scan.nearest_body_weights(body_weights, x[0])[None]
    return fn
