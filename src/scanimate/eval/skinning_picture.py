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


def error_colors(dist_m: np.ndarray, max_mm: float = 20.0) -> np.ndarray:
    """(N,) distances in metres -> (N, 3) RGB: blue (0) -> yellow -> red (>= max_mm)."""
    t = np.clip(dist_m * 1e3 / max_mm, 0.0, 1.0)[:, None]
    blue, yellow, red = np.array([0.2, 0.35, 0.9]), np.array([0.95, 0.85, 0.2]), \
        np.array([0.85, 0.1, 0.1])
    return np.where(t < 0.5, blue + (yellow - blue) * 2 * t, yellow + (red - yellow) *
                    (2 * t - 1))


@torch.no_grad()
def error_picture(path: Path, model, scans, gt_mesh, body_weights=None, num_scans: int = 3,
                  max_mm: float = 20.0, refine_iterations: int = 0) -> None:
    """Write a contact sheet: per scan, GT | learned canonicalisation | baseline (PNG).

    ``refine_iterations``: as the run's ``skinning.refine_iterations``."""
    from scanimate.synth.preview import contact_sheet, render, write_png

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
            c = canonicalize_scan(s, fn)
            v = c.vertices.numpy()
            col = error_colors(s2m_distance(v, gt_v, gt_f), max_mm)
            tiles.append(render(v, c.faces[c.keep].numpy(), col, bounds=bounds))
            labels.append(f"{s.id} {name}")
    write_png(path, contact_sheet(tiles, labels, columns=3))
