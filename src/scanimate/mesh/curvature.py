"""A discrete mean curvature from vertex normals, and the concave regions it marks.

Torch only (tensors in and out, in the vertices' dtype, CPU). ``V`` vertices, ``E`` edges.

For an edge (v, u) with positions x and unit normals n, the normal's change along the edge,
k_vu = ((x_u - x_v) . (n_u - n_v)) / |x_u - x_v|^2, is a normal curvature (1/metres for
metres). Averaged over a vertex's edges it estimates the mean curvature: 1/r on a sphere of
radius r with outward normals, positive on convex bumps, negative in creases and hollows.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from torch import Tensor


def mean_curvature(vertices: Tensor, normals: Tensor, edges: Tensor) -> Tensor:
    """(V,) mean over each vertex's edges of k_vu (module docstring), 1/length units.

    Args:
        vertices: (V, 3); normals: (V, 3) unit, outward; edges: (E, 2) int64 unique undirected
            edges (:func:`scanimate.mesh.topology.unique_edges_torch`): a duplicated edge
            would count twice.

    Returns:
        (V,) curvature; 0 at vertices on no edge. A zero-length edge adds
        ``dx . dn / 1e-12`` (its squared length is clamped at 1e-12).
    """
    import torch

    a, b = edges[:, 0], edges[:, 1]
    dx = vertices[b] - vertices[a]
    dn = normals[b] - normals[a]
    val = (dx * dn).sum(-1) / dx.pow(2).sum(-1).clamp_min(1e-12)
    total = torch.zeros(vertices.shape[0], dtype=vertices.dtype)
    count = torch.zeros_like(total)
    total.index_add_(0, a, val).index_add_(0, b, val)
    count.index_add_(0, a, torch.ones_like(val)).index_add_(0, b, torch.ones_like(val))
    return total / count.clamp_min(1.0)


def concave_vertices(
    vertices: Tensor, normals: Tensor, edges: Tensor, threshold: float = 0.2,
    scale: float = 20.0, offset: float = 0.5,
) -> Tensor:
    """Concave-region detection (docs/method.md#concave-regions, impl): with c =
    :func:`mean_curvature` in 1/metres and H = c / ``scale`` + ``offset``, a vertex is concave where
    -H >= ``threshold`` (for the defaults: c <= -14 /m, a crease tighter than a ~7 cm radius).

    Args:
        vertices: (V, 3) metres; normals: (V, 3) unit; edges: (E, 2) unique undirected edges.
        threshold, scale, offset: ``skinning.concave_threshold``, ``curvature_scale``,
            ``curvature_offset``.

    Returns:
        (V,) bool.
    """
    h = mean_curvature(vertices, normals, edges) / scale + offset
    return -h >= threshold
