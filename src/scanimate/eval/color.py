"""Colour error against ground truth (synthetic subjects know their true colours).

Figure: mean absolute RGB difference (per channel, colours in [0, 1]) at the vertices of the GT
posed clothed mesh, for
  * ours: the colour of the nearest vertex of the animated avatar mesh (texture field), what a
    user gets (its vertices are a marching-cubes cell apart, about 1 cm at 128);
  * ours, field at the true surface: the texture field itself evaluated at the GT vertex's
    canonical position with the frame's pose, the same points the baseline reads (the colour
    model alone, without the mesh's sampling and the geometry's error);
  * baseline "nearest scan": the colour of the nearest point of any training scan carried to
    canonical space (kept triangles), looked up at the GT vertex's canonical position.

The GT vertex's canonical position is the GT canonical mesh's, skinned into the run's
canonical pose (:mod:`scanimate.eval.gt_canonical`). A subject whose bodies were fitted
(``scanimate fit``) has no GT canonical mesh in the fitted body's canonical space; there each
GT vertex takes the canonical position of its nearest avatar vertex instead
(``"correspondence": "avatar"``), so both methods read colours at the same point of the
avatar's own surface, and the "field at the true surface" figure is left out (it would be
"ours" again). So does a subject in simulated cloth, which has no GT canonical mesh at all.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pykdtree.kdtree import KDTree

from scanimate.data.dataset import SubjectDataset, select_frames
from scanimate.data.meshio import read_mesh
from scanimate.eval.gt_canonical import gt_canonical_in
from scanimate.eval.surface import avatar_mesh


def canonical_scan_colors(run, frame_ids: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (M, 3) and colours (M, 3) of the kept part of a
    :class:`~scanimate.models.trained_run.TrainedRun`'s canonical scans."""
    pts, cols = [], []
    for fid in frame_ids:
        mesh_path, keep_path = run.canonical_scan_paths(fid)
        mesh = read_mesh(mesh_path)
        with np.load(keep_path) as data:
            keep = data["keep"]
        used = np.unique(mesh.faces[keep].reshape(-1))
        if mesh.colors is not None and len(used):
            pts.append(mesh.vertices[used])
            cols.append(mesh.colors[used])
    if not pts:
        raise ValueError("the run's canonical scans have no colours")
    return np.concatenate(pts), np.concatenate(cols)


def color_errors(avatar, subject_dir: Path, split: str, resolution: int = 128,
                 max_frames: int | None = None, posed_meshes: dict | None = None,
                 baseline_cache: dict | None = None) -> dict | None:
    """{"ours", "field_at_gt", "nearest_scan": mean |dRGB|, "per_frame": {...}} or None
    without GT colours or without a texture field. ``posed_meshes``: the ``cache`` of
    :func:`scanimate.eval.surface.avatar_mesh` (what ``evaluate_split(ours_meshes=...)``
    filled), so that a frame already posed is not posed again. ``baseline_cache``: a dict that keeps
    the GT canonical mesh in the run's canonical pose, the canonical training scans' points
    and colours, and the nearest-scan baseline's colours at the GT canonical vertices (the
    same for every split) between the calls of one avatar and subject."""
    if avatar.texture is None:
        return None
    ds = SubjectDataset(subject_dir, split=split)
    cache = {} if baseline_cache is None else baseline_cache
    if "gt" not in cache:
        subject = avatar.subject
        cache["gt"] = gt_canonical_in(ds, avatar.space.pose, subject.rest_joints().numpy(),
                                      subject.body.parents)
    gt = cache["gt"]
    if gt is not None and gt[0].colors is None:
        return None
    if "scans" not in cache:
        scan_pts, scan_cols = canonical_scan_colors(avatar.run, list(avatar.subject.ids))
        cache["scans"] = (KDTree(scan_pts), scan_cols)
    tree, scan_cols = cache["scans"]
    canon_gt = None if gt is None else np.asarray(gt[0].vertices)
    if canon_gt is not None and "colors" not in cache:
        _, idx = tree.query(canon_gt, k=1)
        cache["colors"] = scan_cols[idx.astype(np.int64)]
    per_frame = {}
    for fid in select_frames(ds.ids, max_frames):
        path = ds.gt_path(fid)
        if path is None:
            continue
        ref = read_mesh(path)
        if ref.colors is None or (canon_gt is not None and ref.n_vertices != len(canon_gt)):
            continue
        frame = ds[fid]
        posed = avatar_mesh(avatar, frame, resolution, posed_meshes)
        _, near = KDTree(np.ascontiguousarray(posed.vertices)).query(
            np.ascontiguousarray(ref.vertices), k=1)
        near = near.astype(np.int64)
        ours = posed.colors[near]
        row = {"ours": float(np.abs(ours - ref.colors).mean())}
        if canon_gt is not None:
            field = avatar.colors(canon_gt, frame.pose)
            row["field_at_gt"] = float(np.abs(field - ref.colors).mean())
            baseline_cols = cache["colors"]
        else:  # fitted bodies: the canonical point of the nearest avatar vertex
            _, idx = tree.query(np.ascontiguousarray(posed.canonical[near]), k=1)
            baseline_cols = scan_cols[idx.astype(np.int64)]
        row["nearest_scan"] = float(np.abs(baseline_cols - ref.colors).mean())
        per_frame[fid] = row
    if not per_frame:
        return None
    keys = [k for k in ("ours", "field_at_gt", "nearest_scan") if k in next(iter(
        per_frame.values()))]
    means = {k: float(np.mean([v[k] for v in per_frame.values()])) for k in keys}
    return {**means, "per_frame": per_frame,
            "correspondence": "gt_canonical" if canon_gt is not None else "avatar"}


def format_color_table(results: dict[str, dict]) -> str:
    """Markdown: one row per method, one column per split (mean |dRGB| in [0, 1])."""
    splits = [s for s, r in results.items() if r.get("color")]
    if not splits:
        return ""
    lines = ["| colour error (mean abs RGB) | " + " | ".join(splits) + " |",
             "|---" + "|---:" * len(splits) + "|"]
    via_avatar = any(results[s]["color"].get("correspondence") == "avatar" for s in splits)
    nearest = ("nearest training-scan point (looked up at the avatar's surface)"
               if via_avatar else "nearest training-scan point")
    for method, label in (("ours", "ours (texture field, avatar mesh)"),
                          ("field_at_gt", "ours (texture field at the true surface)"),
                          ("nearest_scan", nearest)):
        if not all(method in results[s]["color"] for s in splits):
            continue  # figures written before this row existed, or none on fitted bodies
        cells = [f"{results[s]['color'][method]:.4f}" for s in splits]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
