"""The evaluation's error colours for the viewer: the avatar posed on the evaluated frames, each
vertex coloured by its distance to the reference surface (the HEAT ramp, 0 .. ``max_mm``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from scanimate.errors import InputError


def read_metrics(path: str | Path) -> dict:
    """The JSON of ``scanimate eval --json``: {"run", "data", "splits": {split: {...}}}."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise InputError("metrics file not found", path) from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read the metrics JSON ({exc})", path) from exc
    splits = data.get("splits") if isinstance(data, dict) else None
    if not isinstance(splits, dict) or not all(
            isinstance(s, dict) and isinstance(s.get("frames"), list) for s in splits.values()):
        raise InputError("not the JSON of `scanimate eval --json` (no splits with frames)", path)
    return data


def write_error_glb(path: str | Path, avatar, metrics: dict, subject_dir: str | Path,
                    resolution: int = 128, max_frames: int = 2, max_mm: float = 20.0
                    ) -> list[dict]:
    """Pose the avatar on up to ``max_frames`` evaluated frames per split (in the poses of the
    metrics' headline table: refined for the avatar where it is the per-method one, else the
    frame's fit), colour it by the distance of each vertex to the frame's reference
    (millimetres) and write one GLB with one node ``frame_KKKKK`` per frame.

    Args:
        path: the GLB to write.
        avatar: :class:`scanimate.animate.avatar.Avatar`.
        metrics: :func:`read_metrics`'s dict.
        subject_dir: the subject holding the evaluated frames.
        resolution: marching cubes on about resolution^3 cells.
        max_frames: frames per split, spread over the evaluated ones.
        max_mm: distance shown red.

    Returns:
        one dict per node: {"split", "id", "mean_mm" (this mesh's mean vertex distance),
        "s2m_mm" (the metrics file's figure for the frame, or None)}.
    """
    from scanimate.data.dataset import SubjectDataset, select_frames
    from scanimate.eval.metrics import MM_PER_M
    from scanimate.eval.surface import avatar_mesh, reference_mesh
    from scanimate.export.gltf import write_animated_glb
    from scanimate.mesh.distance import closest_points
    from scanimate.render.colormap import HEAT, colormap

    meshes, frames = [], []
    for split, result in metrics["splits"].items():
        ds = SubjectDataset(subject_dir, split=split)
        ours = result.get("methods", {}).get("ours", {}).get("per_frame", {})
        # ours's poses in the headline table: refined for it where the figures are per-method
        refined = (result.get("pose_refinement", {}).get("ours", {}).get("per_frame", {})
                   if result.get("poses") == "per_method" else {})
        for fid in select_frames(list(result["frames"]), max_frames):
            if fid not in ds.ids:
                raise InputError(f"evaluated frame {fid!r} is not in split {split!r}",
                                 subject_dir)
            frame = ds[fid]
            reference, _ = reference_mesh(frame, ds.units)
            own = refined.get(fid)
            prediction = avatar_mesh(avatar, frame, resolution, pose=None if own is None else
                                     np.asarray(own["pose"]), transl=None if own is None else
                                     np.asarray(own["transl"]))
            dist_mm = closest_points(prediction.vertices, reference.vertices,
                                     reference.faces)[0] * MM_PER_M
            meshes.append((prediction.vertices, prediction.faces,
                           colormap(dist_mm, max_mm, stops=HEAT)))
            s2m = ours.get(fid, {}).get("s2m_mm")
            frames.append({"split": split, "id": fid, "mean_mm": float(np.mean(dist_mm)),
                           "s2m_mm": None if s2m is None else float(s2m)})
    if not meshes:
        raise InputError("the metrics file lists no evaluated frame")
    write_animated_glb(path, meshes, fps=1.0, mode="nodes")
    return frames
