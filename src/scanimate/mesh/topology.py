"""Connectivity of triangle meshes: edges, adjacency, components, clean-up.

Shape names: ``V`` vertices, ``F`` faces, ``E`` edges. ``faces`` is an (F, 3) integer array of
vertex indices; an undirected edge is written as a sorted pair ``(lo, hi)``, and edge lists
come in lexicographic order of those pairs. Each face has three edges in the fixed order
(0, 1), (1, 2), (2, 0).

All functions take and return numpy arrays, except :func:`unique_edges_torch`, the torch form
of :func:`unique_edges` (same values, a tensor in and out; torch is imported only there).
They are pure and deterministic.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

if TYPE_CHECKING:
    from torch import Tensor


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


def face_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges of a triangle mesh and, per face, the index of each of its edges.

    Args:
        faces: (F, 3) int vertex indices.

    Returns:
        edges: (E, 2) int64 sorted vertex pairs, each edge once, lexicographically ordered.
        index: (F, 3) int64 row of ``edges`` of the face's edges (0,1), (1,2), (2,0).
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    keys, n = edge_keys(faces)
    unique, inverse = np.unique(keys, return_inverse=True)
    edges = np.stack([unique // n, unique % n], axis=1)
    return edges, inverse.reshape(3, len(faces)).T.copy()


def unique_edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) int64 undirected edges of (F, 3) triangles: sorted pairs, each edge once (an edge
    shared by two faces is listed once), lexicographically ordered."""
    return face_edges(faces)[0]


def unique_edges_torch(faces: Tensor) -> Tensor:
    """:func:`unique_edges` for a tensor: (F, 3) int64 faces -> (E, 2) int64 on their device."""
    import torch

    edges = unique_edges(faces.detach().cpu().numpy())
    return torch.as_tensor(edges).to(faces.device)


def adjacency(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """(V, V) symmetric 0/1 vertex adjacency of the mesh edges (float64, empty diagonal)."""
    edges = unique_edges(faces)
    ones = np.ones(len(edges))
    a = sp.coo_matrix((ones, (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices))
    return (a + a.T).tocsr()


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
    """(F,) int64 component label per face (faces sharing a vertex are connected)."""
    if not len(faces):
        return np.zeros(0, dtype=np.int64)
    a = np.concatenate([faces[:, 0], faces[:, 1]])
    b = np.concatenate([faces[:, 1], faces[:, 2]])
    graph = sp.coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)),
                          shape=(n_vertices, n_vertices))
    _, labels = connected_components(graph, directed=False)
    return labels[faces[:, 0]].astype(np.int64)


def remove_small_components(faces: np.ndarray, n_vertices: int, min_faces: int) -> np.ndarray:
    """Faces (F', 3) of the components (:func:`face_components`) with at least ``min_faces``
    faces, in input order."""
    if min_faces <= 1 or not len(faces):
        return faces
    labels = face_components(faces, n_vertices)
    sizes = np.bincount(labels)
    return faces[sizes[labels] >= min_faces]


def count_nonmanifold_edges(faces: np.ndarray) -> int:
    """Number of undirected edges shared by more than two of the (F, 3) triangles."""
    _, counts = np.unique(edge_keys(faces)[0], return_counts=True)
    return int((counts > 2).sum())


def drop_nonmanifold_faces(faces: np.ndarray, rounds: int = 2) -> np.ndarray:
    """Faces (F', 3) left after removing every face on an edge shared by more than 2 faces.

    Repeated ``rounds`` times (a removal can expose new fins); input order is kept.
    """
    for _ in range(rounds):
        if not len(faces):
            break
        _, inv, counts = np.unique(edge_codes(faces), return_inverse=True, return_counts=True)
        bad = (counts[inv.reshape(-1, 3)] > 2).any(1)
        if not bad.any():
            break
        faces = faces[~bad]
    return faces


def sort_faces(faces: np.ndarray) -> np.ndarray:
    """The same (F, 3) triangles in a canonical order: each rotated so that its smallest index
    comes first (orientation kept), then sorted by their three indices. The surface is the
    same; files of it compress much better (:func:`scanimate.data.meshio.pack_faces`)."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    start = np.argmin(f, axis=1)
    rotated = np.take_along_axis(f, (start[:, None] + np.arange(3)) % 3, axis=1)
    return rotated[np.lexsort((rotated[:, 2], rotated[:, 1], rotated[:, 0]))]
