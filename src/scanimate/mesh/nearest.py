"""Nearest vertex of each query point: a KD-tree (pykdtree) for CPU tensors, a chunked
brute-force search on the tensors' own device otherwise, so that a training step on a GPU needs
no round trip through the host. Both give the nearest vertex (ties aside, which index of two
equidistant vertices comes back may differ)."""

from __future__ import annotations

import numpy as np
import torch
from pykdtree.kdtree import KDTree
from torch import Tensor

BRUTE_FORCE_CHUNK = 4096
"""Query points per distance matrix of the brute-force search (its peak memory is
``chunk * V`` floats)."""


def nearest_vertex_brute_force(points: Tensor, vertices: Tensor,
                               chunk: int = BRUTE_FORCE_CHUNK) -> Tensor:
    """(M, 3) points and (V, 3) vertices on one device -> (M,) int64 index of the nearest
    vertex, on that device: squared distances ``|p|^2 - 2 p.v + |v|^2`` a chunk of points at a
    time, in float32 (the smallest of them compared again exactly is not needed: the winner
    differs from the exact one only where two vertices are equidistant to rounding)."""
    if points.shape[-1] != 3 or vertices.shape[-1] != 3 or not len(vertices):
        raise ValueError(f"need (M, 3) points and (V, 3) vertices, got "
                         f"{tuple(points.shape)}, {tuple(vertices.shape)}")
    p = points.reshape(-1, 3).float()
    v = vertices.float()
    v_sq = (v * v).sum(1)
    out = torch.empty(len(p), dtype=torch.int64, device=p.device)
    for s in range(0, len(p), chunk):
        q = p[s:s + chunk]
        dist = v_sq[None] - 2.0 * (q @ v.T)  # + |q|^2, the same for every vertex
        out[s:s + chunk] = dist.argmin(1)
    return out


def nearest_vertex(points: Tensor, vertices: Tensor, tree: KDTree | None = None) -> Tensor:
    """(M, 3) points -> (M,) int64 index of the nearest of (V, 3) ``vertices``, on the points'
    device: by ``tree`` (a KDTree of the same vertices, or one built here) for CPU points,
    by :func:`nearest_vertex_brute_force` on any other device (``vertices`` moved there)."""
    if points.device.type != "cpu":
        return nearest_vertex_brute_force(points, vertices.to(points.device))
    if tree is None:
        tree = KDTree(vertices.detach().cpu().numpy().astype(np.float64))
    _, idx = tree.query(points.detach().reshape(-1, 3).numpy().astype(np.float64), k=1)
    return torch.from_numpy(idx.astype(np.int64))
