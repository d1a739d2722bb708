"""Checks that need the body model: a scan must lie near its body fit, and odd topology is
reported (non-manifold edges: a warning, training goes on)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from scanimate.errors import InputError
from scanimate.mesh.topology import count_nonmanifold_edges

MAX_MEDIAN_DISTANCE = 0.12  # metres; clothing sits 0.5-4 cm off the body, a skirt up to ~15 cm


def fit_check(body, max_median: float = MAX_MEDIAN_DISTANCE, samples: int = 2000
              ) -> Callable:
    """A per-frame check: InputError when the scan's median distance to the posed body fit
    exceeds ``max_median`` metres (a wrong fit, a wrong frame, or mixed units); a warning line
    for non-manifold scans."""
    import torch
    from pykdtree.kdtree import KDTree

    def check(frame) -> list[str]:
        pose = torch.as_tensor(frame.pose, dtype=torch.float32)[None]
        transl = torch.as_tensor(frame.transl, dtype=torch.float32)[None]
        betas = frame.betas if len(frame.betas) else None
        verts = body.forward(pose, betas, transl).vertices[0].double().numpy()
        scan = np.asarray(frame.scan.vertices, dtype=np.float64)
        step = max(1, len(scan) // samples)
        dist, _ = KDTree(verts).query(np.ascontiguousarray(scan[::step]), k=1)
        median = float(np.median(dist))
        name = frame.scan_path or frame.id
        if median > max_median:
            raise InputError(f"scan is far from its body fit (median distance "
                             f"{100 * median:.1f} cm > {100 * max_median:.0f} cm): wrong fit, "
                             f"wrong frame or wrong units?", name)
        bad = count_nonmanifold_edges(np.asarray(frame.scan.faces))
        return [f"{name}: {bad} non-manifold edge(s); going on"] if bad else []

    return check
