"""The body's skinning weights extended to all of canonical space, as a trilinear grid.

A body model only gives weights on its own vertices. Points off the body (clothing) can take
the weights of their nearest body vertices; sampled once on a regular grid over the canonical
box, that becomes a continuous field that is cheap to evaluate on any device and differentiable
in the point. :class:`~scanimate.nets.skinning.ForwardSkinningNet` can learn its weights as a
correction of this field (``SkinningNetConfig.forward_prior = "body"``).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np
import torch
from pykdtree.kdtree import KDTree
from torch import Tensor


def grid_shape(box: Tensor, cell: float) -> tuple[int, int, int]:
    """Nodes per axis (x, y, z) of a grid with spacing about ``cell`` spanning a (2, 3) box."""
    size = (box[1] - box[0]).tolist()
    return tuple(max(2, int(np.ceil(s / cell)) + 1) for s in size)


GRID_MEMO_SIZE = 4
"""Grids :func:`body_weight_grid` keeps: every stage of a run, and every command a process runs
on that run (``scanimate demo`` trains, animates, evaluates and views in one), build the same
one."""
_GRIDS: OrderedDict[str, Tensor] = OrderedDict()


def _grid_key(vertices: Tensor, weights: Tensor, box: Tensor, cell: float, neighbours: int
              ) -> str:
    digest = hashlib.sha1()
    for t in (vertices, weights, box):
        arr = np.ascontiguousarray(t.detach().double().cpu().numpy())
        digest.update(str(arr.shape).encode())
        digest.update(arr.tobytes())
    digest.update(f"{float(cell)!r} {int(neighbours)}".encode())
    return digest.hexdigest()


def body_weight_grid(vertices: Tensor, weights: Tensor, box: Tensor, cell: float,
                     neighbours: int = 8) -> Tensor:
    """Body weights blended onto the nodes of a regular grid over ``box``.

    Each node takes the inverse-square-distance blend of its ``neighbours`` nearest body
    vertices' weights (rows still sum to 1). The last :data:`GRID_MEMO_SIZE` grids are kept,
    keyed by the inputs' values; each call returns a copy of its own.

    Args:
        vertices: (V, 3) body vertices (canonical space).
        weights: (V, J) their skinning weights.
        box: (2, 3) min/max corners the grid spans exactly.
        cell: node spacing in metres (about; each axis is divided evenly).
        neighbours: body vertices blended per node.

    Returns:
        (nx, ny, nz, J) float32 node weights, the layout :func:`sample_weight_grid` reads.
    """
    key = _grid_key(vertices, weights, box, cell, neighbours)
    if key in _GRIDS:
        _GRIDS.move_to_end(key)
        return _GRIDS[key].clone()
    grid = _blend_onto_grid(vertices, weights, box, cell, neighbours)
    _GRIDS[key] = grid
    while len(_GRIDS) > GRID_MEMO_SIZE:
        _GRIDS.popitem(last=False)
    return grid.clone()


def _blend_onto_grid(vertices: Tensor, weights: Tensor, box: Tensor, cell: float,
                     neighbours: int) -> Tensor:
    """:func:`body_weight_grid` without the memo."""
    nx, ny, nz = grid_shape(box, cell)
    lo, hi = box[0].double().cpu().numpy(), box[1].double().cpu().numpy()
    axes = [np.linspace(lo[i], hi[i], n) for i, n in enumerate((nx, ny, nz))]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    k = min(neighbours, vertices.shape[0])
    dist, idx = KDTree(vertices.detach().double().cpu().numpy()).query(nodes, k=k)
    dist, idx = dist.reshape(len(nodes), k), idx.reshape(len(nodes), k).astype(np.int64)
    blend = 1.0 / np.maximum(dist, 1e-4) ** 2
    blend /= blend.sum(axis=1, keepdims=True)
    table = weights.detach().double().cpu().numpy()
    node_w = np.zeros((len(nodes), table.shape[1]))
    for j in range(k):  # one neighbour at a time: no (nodes, k, J) temporary
        node_w += blend[:, j, None] * table[idx[:, j]]
    return torch.as_tensor(node_w.reshape(nx, ny, nz, -1), dtype=torch.float32)


def sample_weight_grid(grid: Tensor, box: Tensor, points: Tensor) -> Tensor:
    """Trilinear lookup of a weight grid; points outside take the nearest face's values.

    A gather of the 8 corner rows, not ``grid_sample``: on the CPU it is about 2x faster, and
    4x with the gradient in the points (no gradient buffer the size of the grid).

    Args:
        grid: (nx, ny, nz, J) from :func:`body_weight_grid`.
        box: (2, 3) the box the grid spans.
        points: (..., 3).

    Returns:
        (..., J) weights; differentiable in ``points``.
    """
    lead = points.shape[:-1]
    nx, ny, nz, num = grid.shape
    rows = grid.reshape(-1, num)
    top = torch.tensor([nx - 1, ny - 1, nz - 1], dtype=points.dtype, device=points.device)
    u = ((points.reshape(-1, 3) - box[0]) / (box[1] - box[0])).clamp(0.0, 1.0) * top
    corner = torch.minimum(u.detach().floor(), top - 1)
    frac = u - corner
    corner = corner.long()
    base = (corner[:, 0] * ny + corner[:, 1]) * nz + corner[:, 2]
    out = points.new_zeros(base.shape[0], num)
    for dx in (0, 1):
        wx = frac[:, 0] if dx else 1.0 - frac[:, 0]
        for dy in (0, 1):
            wxy = wx * (frac[:, 1] if dy else 1.0 - frac[:, 1])
            for dz in (0, 1):
                w = wxy * (frac[:, 2] if dz else 1.0 - frac[:, 2])
                out = out + w[:, None] * rows[base + (dx * ny + dy) * nz + dz]
    return out.reshape(*lead, num)
