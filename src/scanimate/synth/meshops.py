"""Small mesh operations on plain arrays, shared by the synthetic-subject generator.

Shape names: ``V`` vertices, ``F`` faces, ``E`` edges, ``C`` attribute channels. Positions are
in metres unless a caller says otherwise. Every function is pure (no caching, no globals) and
deterministic: the same inputs give bit-identical outputs.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from scanimate.mesh.topology import edge_codes, edge_keys, face_components


def unique_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undirected edges of a triangle mesh.

    Args:
        faces: (F, 3) int vertex indices.

    Returns:
        edges: (E, 2) int64 sorted vertex pairs, lexicographically ordered.
        face_edges: (F, 3) int64 index into ``edges`` of the edges (0,1), (1,2), (2,0).
    """
    faces = np.asarray(faces, dtype=np.int64)
    keys, n = edge_keys(faces)
    unique, inverse = np.unique(keys, return_inverse=True)
    edges = np.stack([unique // n, unique % n], axis=1)
    return edges, inverse.reshape(3, len(faces)).T.copy()


def subdivide(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, sp.csr_matrix]:
    """One step of midpoint (1 -> 4) subdivision, as a topology plus an interpolation matrix.

    New vertex ``V + e`` sits at the midpoint of edge ``e``; attributes of the new mesh are
    ``S @ attributes`` (positions, weights, colours all interpolate linearly).

    Args:
        faces: (F, 3) int vertex indices, counter-clockwise seen from outside.
        n_vertices: V.

    Returns:
        new_faces: (4F, 3) int64, same orientation.
        S: (V + E, V) sparse interpolation matrix (rows sum to 1).
    """
    faces = np.asarray(faces, dtype=np.int64)
    edges, face_edges = unique_edges(faces)
    n_e = len(edges)
    mid = face_edges + n_vertices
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


def adjacency(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """(V, V) symmetric 0/1 vertex adjacency of the mesh edges."""
    edges, _ = unique_edges(faces)
    ones = np.ones(len(edges))
    a = sp.coo_matrix((ones, (edges[:, 0], edges[:, 1])), shape=(n_vertices, n_vertices))
    return (a + a.T).tocsr()


def smoothing_operator(faces: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """(V, V) uniform averaging operator: row v holds 1/deg(v) on v's neighbours.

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


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) area-scaled face normals (cross products, length = 2 x area)."""
    tri = vertices[faces]
    return np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit area-weighted vertex normals; unreferenced vertices get (0, 0, 0)."""
    fn = face_normals(vertices, faces)
    n = len(vertices)
    out = np.zeros((n, 3))
    flat = faces.reshape(-1)
    for c in range(3):
        out[:, c] = np.bincount(flat, weights=np.repeat(fn[:, c], 3), minlength=n)
    length = np.linalg.norm(out, axis=1, keepdims=True)
    return np.divide(out, length, out=np.zeros_like(out), where=length > 0)


def remove_small_components(faces: np.ndarray, n_vertices: int, min_faces: int) -> np.ndarray:
    """Faces of the components with at least ``min_faces`` faces, (F', 3)."""
    if min_faces <= 1 or not len(faces):
        return faces
    labels = face_components(faces, n_vertices)
    sizes = np.bincount(labels)
    return faces[sizes[labels] >= min_faces]


def drop_nonmanifold_faces(faces: np.ndarray, rounds: int = 2) -> np.ndarray:
    """Faces (F', 3) left after removing every face on an edge shared by more than 2 faces.

    Repeated ``rounds`` times (a removal can expose new fins).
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


def boundary_cycles(faces: np.ndarray) -> list[list[int]]:
    """Boundary loops as simple directed cycles of vertex indices.

    Boundary half-edges (a -> b as they appear in faces, on edges used once) are decomposed
    into simple cycles; a vertex where several holes touch (a "bowtie") appears in each.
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
    """Close boundary cycles of at most ``max_edges`` edges with triangle fans.

    New faces run against the cycle (which follows the faces' own edge directions), so the
    orientation stays consistent.

    Returns:
        (F + added, 3) faces.
    """
    new = []
    for loop in boundary_cycles(faces):
        if 3 <= len(loop) <= max_edges:
            new.extend((loop[0], loop[i + 1], loop[i]) for i in range(1, len(loop) - 1))
    if not new:
        return faces
    return np.concatenate([faces, np.asarray(new, dtype=faces.dtype)])


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) int64 undirected edges (sorted pairs) used by exactly one face."""
    if not len(faces):
        return np.zeros((0, 2), dtype=np.int64)
    faces = np.asarray(faces, dtype=np.int64)
    codes = edge_codes(faces).reshape(-1)
    _, first, counts = np.unique(codes, return_index=True, return_counts=True)
    pick = first[counts == 1]
    a, b = faces.reshape(-1)[pick], np.roll(faces, -1, axis=1).reshape(-1)[pick]
    return np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)


def boundary_loop_count(faces: np.ndarray) -> int:
    """Number of boundary loops (holes and open rims): components of the boundary edges."""
    edges = boundary_edges(faces)
    if not len(edges):
        return 0
    used, inv = np.unique(edges, return_inverse=True)
    inv = inv.reshape(-1, 2)
    n = len(used)
    graph = sp.coo_matrix((np.ones(len(edges)), (inv[:, 0], inv[:, 1])), shape=(n, n))
    return int(connected_components(graph, directed=False)[0])


def smoothstep(x: np.ndarray) -> np.ndarray:
    """C1 ramp: 0 for x <= 0, 1 for x >= 1, 3x^2 - 2x^3 between."""
    t = np.clip(x, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)
