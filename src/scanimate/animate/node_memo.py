"""Values at the nodes of one extraction grid, computed once and reused for every pose.

Animating a run extracts the canonical surface of every frame on the same grid (the run's
canonical box, the same cells), and frames of one motion evaluate mostly the same nodes near
the canonical surface. Part of what f needs at a node does not depend on the pose: g^c's
skinning weights and the body's signed distance
(:meth:`scanimate.models.geometry.GeometryModel.pose_independent_terms`). :class:`NodeMemo`
keeps those per node, so a later frame computes them only at nodes no earlier frame visited.

A point counts as a node when it lies within a thousandth of a cell of one (the extraction
computes node positions as ``box[0] + index * step`` and passes them as float32, exact to about
1e-5 of a cell); other points (the projection onto the level set, the vertices) are computed
and not kept.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import Tensor

NODE_TOLERANCE = 1e-3
"""Largest distance from a node, in cells per axis, of a point that counts as that node."""


class NodeMemo:
    """A memo of a function of position at the nodes of a grid.

    Args:
        box: (2, 3) min/max corners of the grid (the units of the points).
        cells: (3,) cells per axis; node ``(i, j, k)`` lies at ``box[0] + (i, j, k) * step``
            with ``step = (box[1] - box[0]) / cells``.
        max_entries: the memo empties itself when it would hold more nodes than this (a bound
            on its memory: ``max_entries * channels * 4`` bytes).
    """

    def __init__(self, box: np.ndarray, cells: tuple[int, int, int] | np.ndarray,
                 max_entries: int = 4_000_000):
        self.box = np.asarray(box, dtype=np.float64).reshape(2, 3)
        self.cells = np.asarray(cells, dtype=np.int64).reshape(3)
        self.step = (self.box[1] - self.box[0]) / self.cells
        self.max_entries = int(max_entries)
        self._keys = np.zeros(0, dtype=np.int64)  # sorted flat node indices
        self._values: Tensor | None = None  # (K, C), rows in the order of _keys
        self.computed = 0
        """Points computed so far (nodes new to the memo and points off the grid)."""
        self.reused = 0
        """Points answered from the memo so far."""

    def __len__(self) -> int:
        return len(self._keys)

    def node_keys(self, points: np.ndarray) -> np.ndarray:
        """(M, 3) points -> (M,) int64 flat node indices, -1 for a point that is not a node."""
        u = (np.asarray(points, dtype=np.float64) - self.box[0]) / self.step
        ijk = np.rint(u)
        on_node = (np.abs(u - ijk) <= NODE_TOLERANCE).all(1)
        on_node &= ((ijk >= 0) & (ijk <= self.cells)).all(1)
        ijk = ijk.astype(np.int64)
        n = self.cells + 1
        keys = (ijk[:, 0] * n[1] + ijk[:, 1]) * n[2] + ijk[:, 2]
        return np.where(on_node, keys, -1)

    def __call__(self, points: Tensor, fn: Callable[[Tensor], Tensor]) -> Tensor:
        """``fn`` at (M, 3) points -> (M, C): from the memo at nodes it holds, from ``fn`` at
        the other points (kept in the memo where they are nodes). ``fn`` maps (m, 3) points
        to (m, C) values on the points' device and must not depend on anything but the
        position."""
        keys = self.node_keys(points.detach().cpu().numpy())
        pos = np.searchsorted(self._keys, keys)
        hit = (keys >= 0) & (pos < len(self._keys))
        hit[hit] = self._keys[pos[hit]] == keys[hit]
        miss = np.flatnonzero(~hit)
        fresh = fn(points[torch.from_numpy(miss).to(points.device)]) if len(miss) else None
        if self._values is None:
            if fresh is None:  # nothing to compute and nothing held: only for M = 0
                return points.new_zeros((0, 0))
            self._values = fresh.new_zeros((0, fresh.shape[1]))
        out = self._values.new_empty((len(keys), self._values.shape[1]))
        if len(miss):
            out[torch.from_numpy(miss).to(out.device)] = fresh
        hits = np.flatnonzero(hit)
        if len(hits):
            rows = torch.from_numpy(pos[hits]).to(out.device)
            out[torch.from_numpy(hits).to(out.device)] = self._values[rows]
        self.computed += len(miss)
        self.reused += len(hits)
        if len(miss):
            self._store(keys[miss], fresh)
        return out

    def _store(self, keys: np.ndarray, values: Tensor) -> None:
        """Add the rows of new nodes (keys not held yet; -1 keys are dropped)."""
        node = keys >= 0
        keys, unique = np.unique(keys[node], return_index=True)
        values = values[torch.from_numpy(np.flatnonzero(node)[unique]).to(values.device)]
        if len(self._keys) + len(keys) > self.max_entries:
            self._keys, self._values = self._keys[:0], self._values[:0]
        # merge two sorted key lists: each old row moves down by the new keys before it
        old_rows = np.arange(len(self._keys)) + np.searchsorted(keys, self._keys)
        new_rows = np.arange(len(keys)) + np.searchsorted(self._keys, keys)
        merged_keys = np.empty(len(old_rows) + len(new_rows), dtype=np.int64)
        merged_keys[old_rows], merged_keys[new_rows] = self._keys, keys
        merged = values.new_empty((len(merged_keys), values.shape[1]))
        merged[torch.from_numpy(old_rows).to(values.device)] = self._values
        merged[torch.from_numpy(new_rows).to(values.device)] = values
        self._keys, self._values = merged_keys, merged
