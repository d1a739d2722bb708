"""What ``scanimate synth`` writes into a subject folder, whose layout is
:class:`scanimate.data.subject_dir.SubjectDir`'s: ``subject.json`` (see
:func:`scanimate.synth.subject.subject_metadata`), ``minimal_body.ply``, every frame's scan
(compact arrays) and body fit (betas (10,)), and the ground truth: ``gt/<id>.npz`` (only the
vertices; faces and colours from ``gt/topology.npz``), ``gt/canonical.ply`` (the canonical
Vitruvian pose), ``gt/rest.ply``, ``gt/weights.npy`` and ``gt/poses.npz``; ``preview.png`` on
request.

A subject in a simulated garment (:mod:`scanimate.synth.cloth`) has no ``gt/canonical.ply`` or
``gt/weights.npy`` (free cloth has no skinning weights; ``subject.json``'s ``gt`` says so with
``skinning_weights: false``), its ``gt/<id>.npz`` and ``gt/rest.ply`` are the clothed body
followed by the garment, and ``subject.json`` has a ``cloth`` entry (solver, settings, seconds
per solver frame per motion).

Every mesh and translation is in the subject's ``units`` ("m" or "mm"); poses are radians.
The subject is written whole or not at all (:meth:`SubjectDir.create`), every file
deterministically (no timestamps; same inputs -> same bytes).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from scanimate.data.meshio import Mesh, write_mesh
from scanimate.data.subject_dir import SubjectDir, frame_id  # noqa: F401  (synth's frame ids)
from scanimate.utils.io import atomic_write_bytes


def save_npy(path: Path, array: np.ndarray) -> None:
    """``np.save`` to ``path`` atomically."""
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array), allow_pickle=False)
    atomic_write_bytes(path, buffer.getvalue())


def write_mesh_scaled(path: Path, vertices: np.ndarray, faces: np.ndarray,
                      colors: np.ndarray | None, scale: float, positions: str = "double",
                      topology: str | None = None) -> None:
    """Write a mesh whose (V, 3) metre vertices are multiplied by ``scale`` (1 or 1000);
    ``positions``: "double" or "float" (float32 PLY, as :func:`write_mesh`; a ``.npz`` path
    is always float32); ``topology``: a ``.npz`` path's shared faces file (see
    :func:`scanimate.data.meshio.write_mesh`)."""
    write_mesh(path, Mesh(np.asarray(vertices, dtype=np.float64) * scale, faces, colors),
               positions=positions, topology=topology)


def write_fit(subject: SubjectDir, frame: str, pose: np.ndarray, transl: np.ndarray,
              betas: np.ndarray, scale: float) -> None:
    """Frame ``frame``'s body fit (:meth:`SubjectDir.write_fit`) whose metre ``transl`` is
    multiplied by ``scale`` (1 or 1000), the subject's units."""
    subject.write_fit(frame, pose, np.asarray(transl, dtype=np.float64) * scale, betas)


def split_ids(
    train: list[tuple[str, int]], extrap: list[tuple[str, int]], interp_every: int
) -> dict[str, list[str]]:
    """Split of frame ids: every ``interp_every``-th frame of a training motion (indices
    interp_every-1, 2 interp_every-1, ...) is held out as "interp"; extrapolation motions are
    all "extrap".

    Args:
        train, extrap: (sequence name, frame count) pairs.
    """
    out: dict[str, list[str]] = {"train": [], "interp": [], "extrap": []}
    for seq, count in train:
        for i in range(count):
            held = interp_every > 0 and i % interp_every == interp_every - 1
            out["interp" if held else "train"].append(frame_id(seq, i))
    for seq, count in extrap:
        out["extrap"].extend(frame_id(seq, i) for i in range(count))
    return out


def summarise(values: list[float]) -> dict[str, float]:
    """min / mean / max of a list, rounded for JSON."""
    arr = np.asarray(values, dtype=np.float64)
    if not arr.size:
        return {"min": 0, "mean": 0, "max": 0}
    return {"min": float(arr.min()), "mean": round(float(arr.mean()), 3), "max": float(arr.max())}


def pick_frames(ids: Sequence[str], count: int) -> list[str]:
    """``count`` ids spread evenly over ``ids`` (all of them when there are fewer)."""
    if len(ids) <= count:
        return list(ids)
    picks = np.round(np.linspace(0, len(ids) - 1, count)).astype(int)
    return [ids[i] for i in picks]


def write_preview(
    out_dir: str | Path, ids: Sequence[str], clothed=None, count: int = 8,
    size: tuple[int, int] = (240, 320),
) -> Path:
    """``preview.png`` of the subject in ``out_dir``: the canonical GT (front, back) and
    ``count`` scans, drawn by :func:`scanimate.render.raster.render`.

    Scans alternate between a front and a back three-quarter view so holes on both sides
    show. Returns the PNG's path.
    """
    from scanimate.mesh.boundary import boundary_loop_count
    from scanimate.render.raster import contact_sheet, render, write_png

    subject = SubjectDir(out_dir)
    tiles, labels = [], []
    if clothed is not None:
        for yaw, side in ((0.0, "front"), (np.pi, "back")):
            tiles.append(render(clothed.canonical_vertices, clothed.faces, clothed.colors,
                                size, yaw))
            labels.append(f"GT canonical ({side})")
    for k, frame in enumerate(pick_frames(list(ids), count)):
        mesh = subject.read_scan(frame)
        yaw = 0.5 if k % 2 == 0 else np.pi + 0.5
        tiles.append(render(mesh.vertices, mesh.faces, mesh.colors, size, yaw))
        holes = boundary_loop_count(mesh.faces)
        labels.append(f"{frame}  {mesh.n_vertices} v  {holes} holes")
    path = subject.preview_path
    write_png(path, contact_sheet(tiles, labels, columns=5))
    return path
