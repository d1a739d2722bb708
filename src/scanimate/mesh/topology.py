"""Mesh connectivity helpers shared by the loader checks, the synthetic scanner and training."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components


def edge_codes(faces: np.ndarray) -> np.ndarray:
    """(F, 3) int64 code of each face's undirected edges (0,1), (1,2), (2,0): lo * n + hi."""
    n = int(faces.max()) + 1 if len(faces) else 1
    a = faces
    b = np.roll(faces, -1, axis=1)
    return np.minimum(a, b) * n + np.maximum(a, b)


def edge_keys(faces: np.ndarray) -> tuple[np.ndarray, int]:
    """The 3F undirected edges of (F, 3) triangles as int64 keys ``lo * n + hi``, and ``n``.

    Keys come in three blocks: the (0, 1) edges of all faces, then (1, 2), then (2, 0). Sorting
    1-D keys is much faster than ``np.unique(..., axis=0)`` on pairs, and key order is the
    lexicographic order of the (lo, hi) pairs.
    """
    f = np.asarray(faces, dtype=np.int64)
    n = int(f.max()) + 1 if f.size else 1
    return edge_codes(f).T.reshape(-1), n


def compact(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Drop unreferenced vertices.

    Returns:
        new_faces: (F, 3) re-indexed faces.
        keep: (V',) int64 indices of the kept vertices, in their original order.
    """
    faces = np.asarray(faces, dtype=np.int64)
    used = np.zeros(n_vertices, dtype=bool)
    used[faces.reshape(-1)] = True
    keep = np.nonzero(used)[0]
    remap = np.full(n_vertices, -1, dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    return remap[faces], keep


def face_components(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(F,) int component label per face (faces sharing a vertex are connected)."""
    if not len(faces):
        return np.zeros(0, dtype=np.int64)
    a = np.concatenate([faces[:, 0], faces[:, 1]])
    b = np.concatenate([faces[:, 1], faces[:, 2]])
    graph = sp.coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)),
                          shape=(n_vertices, n_vertices))
    _, labels = connected_components(graph, directed=False)
    return labels[faces[:, 0]].astype(np.int64)
