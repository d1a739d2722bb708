"""Writing a synthetic subject to disk in the CAPE-like layout that
:class:`scanimate.data.dataset.SubjectDataset` reads::

    <subject>/subject.json            metadata (see :func:`subject_metadata`)
    <subject>/minimal_body.ply        rest-pose unclothed body of this shape
    <subject>/frames/<id>.mesh.npz    raw scan, world space, vertex colours, as compact arrays
                                      (scanimate.data.meshio.ARRAYS_SUFFIX)
    <subject>/frames/<id>.npz         body fit: pose (72,), transl (3,), betas (10,)
    <subject>/gt/<id>.npz             clean posed clothed mesh, world space: its vertices as
                                      compressed arrays, faces and colours from topology.npz
                                      (read_mesh reads it whole)
    <subject>/gt/topology.npz         the clean mesh's fixed faces and colours (rest vertices)
    <subject>/gt/canonical.ply        clean clothed mesh in the canonical (Vitruvian) pose
    <subject>/gt/rest.ply             the same in the rest T-pose
    <subject>/gt/weights.npy          (V, 24) float32 ground-truth skinning weights
    <subject>/gt/poses.npz            ids (N,), pose (N, 72) true poses, transl (N, 3)

A subject in a simulated garment (:mod:`scanimate.synth.cloth`) has no ``gt/canonical.ply`` or
``gt/weights.npy`` (free cloth has no skinning weights; ``subject.json``'s ``gt`` says so with
``skinning_weights: false``), its ``gt/<id>.ply`` and ``gt/rest.ply`` are the clothed body
followed by the garment, and ``subject.json`` has a ``cloth`` entry (solver, settings, seconds
per solver frame per motion).

Every mesh and translation is in the subject's ``units`` ("m" or "mm"); poses are radians.
Every file is written atomically and deterministically (no timestamps; same inputs -> same
bytes).
"""

from __future__ import annotations

import io
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from scanimate.data.dataset import frame_paths
from scanimate.data.dataset import write_fit as write_fit_file
from scanimate.data.meshio import Mesh, read_mesh, write_mesh
from scanimate.utils.io import atomic_write_bytes, check_output_dir

LAYOUT_FILES = ("subject.json", "minimal_body.ply", "preview.png")
GT_TOPOLOGY = "topology.npz"
"""In ``gt/``: the faces and colours every frame's clean mesh shares (with the rest vertices)."""
LAYOUT_DIRS = ("frames", "gt")


def prepare_output(out_dir: Path, force: bool) -> None:
    """Create ``out_dir`` (see :func:`scanimate.utils.io.check_output_dir`); with ``force``,
    clear its layout.

    Only what this layout writes is removed (``frames/``, ``gt/`` and the top-level files
    above); anything else in the folder is left alone.
    """
    check_output_dir(out_dir, force)
    if out_dir.is_dir() and any(out_dir.iterdir()):
        for name in LAYOUT_DIRS:
            if (out_dir / name).is_dir():
                shutil.rmtree(out_dir / name)
        for name in LAYOUT_FILES:
            if (out_dir / name).is_file():
                (out_dir / name).unlink()
    (out_dir / "frames").mkdir(parents=True, exist_ok=True)
    (out_dir / "gt").mkdir(parents=True, exist_ok=True)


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


def write_fit(path: Path, pose: np.ndarray, transl: np.ndarray, betas: np.ndarray,
              scale: float) -> None:
    """A body fit ``.npz`` (:func:`scanimate.data.dataset.write_fit`) whose metre ``transl``
    is multiplied by ``scale`` (1 or 1000), the subject's units."""
    write_fit_file(path, pose, np.asarray(transl, dtype=np.float64) * scale, betas)


def frame_id(seq: str, index: int) -> str:
    """``<seq>_<index:04d>``."""
    return f"{seq}_{index:04d}"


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
    """``<out_dir>/preview.png``: the canonical GT (front, back) and ``count`` scans, drawn by
    :func:`scanimate.render.raster.render`.

    Scans alternate between a front and a back three-quarter view so holes on both sides
    show. Returns the PNG's path.
    """
    from scanimate.mesh.boundary import boundary_loop_count
    from scanimate.render.raster import contact_sheet, render, write_png

    out_dir = Path(out_dir)
    tiles, labels = [], []
    if clothed is not None:
        for yaw, side in ((0.0, "front"), (np.pi, "back")):
            tiles.append(render(clothed.canonical_vertices, clothed.faces, clothed.colors,
                                size, yaw))
            labels.append(f"GT canonical ({side})")
    for k, frame in enumerate(pick_frames(list(ids), count)):
        mesh = read_mesh(frame_paths(out_dir, frame)[0])
        yaw = 0.5 if k % 2 == 0 else np.pi + 0.5
        tiles.append(render(mesh.vertices, mesh.faces, mesh.colors, size, yaw))
        holes = boundary_loop_count(mesh.faces)
        labels.append(f"{frame}  {mesh.n_vertices} v  {holes} holes")
    path = out_dir / "preview.png"
    write_png(path, contact_sheet(tiles, labels, columns=5))
    return path
