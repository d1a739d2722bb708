"""Uniform (umbrella) Laplacian smoothing of per-vertex values.

Numpy / scipy, float64. ``V`` vertices, ``C`` value channels.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from scanimate.mesh.topology import adjacency


def smoothing_operator(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """(V, V) uniform averaging operator: row v holds 1/deg(v) on v's edge neighbours.

    Isolated vertices map to themselves.
    """
    a = adjacency(faces, n_vertices)
    deg = np.asarray(a.sum(axis=1)).ravel()
    isolated = deg == 0
    a = a + sp.diags(isolated.astype(float))
    deg = np.where(isolated, 1.0, deg)
    return (sp.diags(1.0 / deg) @ a).tocsr()


def laplacian_smooth(
    values: np.ndarray,
    operator: sp.csr_matrix,
    iterations: int,
    alpha: float = 0.5,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """Explicit umbrella smoothing x <- x + alpha m (Ax - x), ``iterations`` times.

    Convex combinations only, so rows of skinning weights keep summing to 1.

    Args:
        values: (V,) or (V, C) per-vertex values.
        operator: (V, V) from :func:`smoothing_operator`.
        iterations: number of steps.
        alpha: step in (0, 1].
        mask: (V,) per-vertex step factor in [0, 1] (0 keeps a vertex fixed), or None.

    Returns:
        Smoothed values, same shape, float64.
    """
    x = np.asarray(values, dtype=np.float64)
    flat = x.ndim == 1
    x = x[:, None] if flat else x.copy()
    step = alpha if mask is None else alpha * np.asarray(mask, dtype=np.float64)[:, None]
    for _ in range(iterations):
        x = x + step * (operator @ x - x)
    return x[:, 0] if flat else x
