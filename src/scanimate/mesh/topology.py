"""Mesh connectivity helpers shared by the loader checks, the synthetic scanner and training."""

from __future__ import annotations

import numpy as np


def edge_keys(faces: np.ndarray) -> tuple[np.ndarray, int]:
    """The 3F undirected edges of (F, 3) triangles as int64 keys ``lo * n + hi``, and ``n``.

    Keys come in three blocks: the (0, 1) edges of all faces, then (1, 2), then (2, 0). Sorting
    1-D keys is much faster than ``np.unique(..., axis=0)`` on pairs, and key order is the
    lexicographic order of the (lo, hi) pairs.
    """
    f = np.asarray(faces, dtype=np.int64)
    n = int(f.max()) + 1 if f.size else 1
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    return e[:, 0] * n + e[:, 1], n
