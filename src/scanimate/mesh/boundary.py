"""Boundaries of triangle meshes: rim edges, rim vertices, hole loops, hole filling.

A boundary edge is an undirected edge used by exactly one face (an edge used by three or more
faces is non-manifold, not boundary). Conventions as :mod:`scanimate.mesh.topology`: (F, 3)
integer faces, edges as sorted pairs in lexicographic order.

All functions are numpy in and out, except :func:`boundary_vertex_mask_torch`, the torch form
of :func:`boundary_vertex_mask` (same values).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from scanimate.mesh.topology import edge_codes

if TYPE_CHECKING:
    from torch import Tensor


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) int64 undirected edges (sorted pairs, lexicographic order) used by exactly one of
    the (F, 3) faces; (0, 2) for no faces or a closed mesh."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not len(faces):
        return np.zeros((0, 2), dtype=np.int64)
    codes = edge_codes(faces).reshape(-1)
    _, first, counts = np.unique(codes, return_index=True, return_counts=True)
    pick = first[counts == 1]
    a, b = faces.reshape(-1)[pick], np.roll(faces, -1, axis=1).reshape(-1)[pick]
    return np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)


def boundary_vertex_mask(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(V,) bool, True for the vertices on a boundary edge (a hole's or an open rim's)."""
    mask = np.zeros(n_vertices, dtype=bool)
    mask[boundary_edges(faces).reshape(-1)] = True
    return mask


def boundary_vertex_mask_torch(faces: Tensor, n_vertices: int) -> Tensor:
    """:func:`boundary_vertex_mask` for a tensor: (F, 3) int64 faces -> (V,) bool on their
    device."""
    import torch

    mask = boundary_vertex_mask(faces.detach().cpu().numpy(), n_vertices)
    return torch.as_tensor(mask).to(faces.device)


def boundary_loop_count(faces: np.ndarray) -> int:
    """Number of boundary loops (holes and open rims) of the (F, 3) faces: connected components
    of the boundary-edge graph; two holes touching at a vertex count as one. 0 when closed."""
    edges = boundary_edges(faces)
    if not len(edges):
        return 0
    used, inv = np.unique(edges, return_inverse=True)
    inv = inv.reshape(-1, 2)
    n = len(used)
    graph = sp.coo_matrix((np.ones(len(edges)), (inv[:, 0], inv[:, 1])), shape=(n, n))
    return int(connected_components(graph, directed=False)[0])


def boundary_cycles(faces: np.ndarray) -> list[list[int]]:
    """Boundary loops as simple directed cycles of vertex indices.

    Boundary half-edges (a -> b as they appear in faces, on edges used once) are decomposed
    into simple cycles, so a cycle runs along its faces' own edge directions; a vertex where
    several holes touch (a "bowtie") appears in each. Cycles start at their smallest vertex
    that has an outgoing boundary half-edge left, in increasing order of that vertex.
    """
    if not len(faces):
        return []
    codes = edge_codes(faces).reshape(-1)
    _, inv, counts = np.unique(codes, return_inverse=True, return_counts=True)
    once = counts[inv] == 1
    heads = faces.reshape(-1)[once].tolist()
    tails = np.roll(faces, -1, axis=1).reshape(-1)[once].tolist()
    out: dict[int, list[int]] = {}
    for a, b in zip(heads, tails, strict=True):
        out.setdefault(a, []).append(b)
    cycles = []
    for start in sorted(out):
        path, pos, v = [start], {start: 0}, start
        while out.get(v):
            w = out[v].pop()
            if w in pos:  # closed a simple cycle path[pos[w]:]
                i = pos[w]
                cycles.append(path[i:])
                for u in path[i + 1:]:
                    del pos[u]
                path = path[: i + 1]
            else:
                pos[w] = len(path)
                path.append(w)
            v = w
    return cycles


def fill_small_holes(faces: np.ndarray, max_edges: int = 8) -> np.ndarray:
    """Close boundary cycles (:func:`boundary_cycles`) of 3 to ``max_edges`` edges with
    triangle fans.

    New faces run against the cycle (which follows the faces' own edge directions), so the
    orientation stays consistent.

    Returns:
        (F + added, 3) faces: the input faces first, then the fans.
    """
    new = []
    for loop in boundary_cycles(faces):
        if 3 <= len(loop) <= max_edges:
            new.extend((loop[0], loop[i + 1], loop[i]) for i in range(1, len(loop) - 1))
    if not new:
        return faces
    return np.concatenate([faces, np.asarray(new, dtype=faces.dtype)])
