"""Picture of canonicalisation error: canonicalised scans coloured by their distance to the GT
canonical surface (learned fields vs the nearest-body baseline), next to the GT itself."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from scanimate.eval.metrics import s2m_distance
from scanimate.models.canonicalize import (
    canonicalize_scan,
    learned_weights_fn,
    nearest_body_weights_fn,
)


@torch.no_grad()
def error_picture(path: Path, model, scans, gt_mesh, body_weights=None, num_scans: int = 3,
                  max_mm: float = 20.0, refine_iterations: int = 0,
                  limits: tuple[float, float] = (4.0, 0.1)) -> None:
    """Write a contact sheet: per scan, GT | learned canonicalisation | baseline (PNG).

    ``refine_iterations``: as the run's ``skinning.refine_iterations``; ``limits``: its
    (stretch, shrink) distortion limits."""
    from scanimate.render.colormap import BLUE_YELLOW_RED, colormap
    from scanimate.render.raster import contact_sheet, render, write_png

    gt_v, gt_f = np.asarray(gt_mesh.vertices), np.asarray(gt_mesh.faces)
    gt_c = None if getattr(gt_mesh, "colors", None) is None else np.asarray(gt_mesh.colors)
    bounds = np.stack([gt_v.min(0) - 0.05, gt_v.max(0) + 0.05])
    bw = body_weights if body_weights is not None else model.body_weights.cpu()
    picks = np.linspace(0, len(scans) - 1, min(num_scans, len(scans))).round().astype(int)
    tiles, labels = [], []
    for k in picks:
        s = scans[k]
        tiles.append(render(gt_v, gt_f, gt_c, bounds=bounds))
        labels.append("GT canonical")
        for name, fn in (("learned", learned_weights_fn(model, s, refine_iterations)),
                         ("nearest-body", nearest_body_weights_fn(bw, s))):
            c = canonicalize_scan(s, fn, stretch=limits[0], shrink=limits[1])
            v = c.vertices.numpy()
            col = colormap(1e3 * s2m_distance(v, gt_v, gt_f), max_mm, stops=BLUE_YELLOW_RED)
            tiles.append(render(v, c.faces[c.keep].numpy(), col, bounds=bounds))
            labels.append(f"{s.id} {name}")
    write_png(path, contact_sheet(tiles, labels, columns=3))
