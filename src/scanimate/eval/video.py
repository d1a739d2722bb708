"""Side-by-side video of an evaluation split: GT | prediction | prediction coloured by its
distance to the GT (blue 0 .. red >= ``max_error_mm``), one frame per scan of the split."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scanimate.data.dataset import SubjectDataset, select_frames
from scanimate.eval.metrics import s2m_distance
from scanimate.eval.surface import avatar_mesh, reference_mesh
from scanimate.render.colormap import HEAT, colormap


def split_video(path: Path, avatar, subject_dir: Path, split: str, resolution: int = 128,
                max_frames: int | None = None, max_error_mm: float = 20.0,
                size: tuple[int, int] = (256, 320), posed_meshes: dict | None = None) -> int:
    """Write the MP4 (frame rate of the subject's scans); returns the number of frames.
    ``posed_meshes``: the ``cache`` of :func:`scanimate.eval.surface.avatar_mesh`."""
    from scanimate.render.offscreen import render_mesh
    from scanimate.render.video import side_by_side, write_video

    ds = SubjectDataset(subject_dir, split=split)
    units = ds.units
    images = []
    for fid in select_frames(ds.ids, max_frames):
        frame = ds[fid]
        ref, _ = reference_mesh(frame, units)
        pred = avatar_mesh(avatar, frame, resolution, posed_meshes)
        lo = np.minimum(ref.vertices.min(0), pred.vertices.min(0)) - 0.05
        hi = np.maximum(ref.vertices.max(0), pred.vertices.max(0)) + 0.05
        bounds = np.stack([lo, hi])
        err = s2m_distance(pred.vertices, ref.vertices, ref.faces) * 1e3
        tiles = [render_mesh(ref.vertices, ref.faces, ref.colors, size=size, bounds=bounds),
                 render_mesh(pred.vertices, pred.faces, pred.colors, size=size, bounds=bounds),
                 render_mesh(pred.vertices, pred.faces,
                             colormap(err, max_error_mm, stops=HEAT), size=size, bounds=bounds)]
        images.append(side_by_side(tiles, labels=[f"{fid} GT", "prediction",
                                                  f"error, mean {err.mean():.1f} mm"]))
    return write_video(path, images, ds.info.fps or 10.0)
