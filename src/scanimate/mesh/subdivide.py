"""Midpoint (1 -> 4) subdivision as a new topology plus a sparse interpolation matrix.

Numpy / scipy. ``V`` vertices, ``F`` faces, ``E`` unique edges. Attributes of the subdivided
mesh (positions, skinning weights, colours) are ``S @ attributes``: they interpolate linearly.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from scanimate.mesh.topology import face_edges


def subdivide(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, sp.csr_matrix]:
    """One step of midpoint subdivision.

    New vertex ``V + e`` sits at the midpoint of edge ``e`` of
    :func:`scanimate.mesh.topology.unique_edges`.

    Args:
        faces: (F, 3) int vertex indices, counter-clockwise seen from outside.
        n_vertices: V.

    Returns:
        new_faces: (4F, 3) int64, same orientation: the three corner triangles of every face,
            then the middle triangles.
        S: (V + E, V) sparse interpolation matrix (rows sum to 1).
    """
    faces = np.asarray(faces, dtype=np.int64)
    edges, index = face_edges(faces)
    n_e = len(edges)
    mid = index + n_vertices
    a, b, c = faces.T
    ab, bc, ca = mid.T
    new_faces = np.concatenate(
        [np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))]
    )
    rows = np.concatenate([np.arange(n_vertices), np.repeat(np.arange(n_e) + n_vertices, 2)])
    cols = np.concatenate([np.arange(n_vertices), edges.reshape(-1)])
    vals = np.concatenate([np.ones(n_vertices), np.full(2 * n_e, 0.5)])
    s = sp.csr_matrix((vals, (rows, cols)), shape=(n_vertices + n_e, n_vertices))
    return new_faces, s


def subdivide_n(
    faces: np.ndarray, n_vertices: int, times: int
) -> tuple[np.ndarray, sp.csr_matrix]:
    """``times`` midpoint subdivisions composed; (F * 4^times, 3) faces and (V', V) matrix."""
    s_total = sp.identity(n_vertices, format="csr")
    for _ in range(times):
        faces, s = subdivide(faces, n_vertices)
        s_total = (s @ s_total).tocsr()
        n_vertices = s.shape[0]
    return faces, s_total
