"""``scanimate render``: pictures and videos of meshes, headless.

Modes:
  * ``turntable MESH --out PNG [--views N]``: a contact sheet of N views around a mesh;
  * ``video MESH_DIR --out MP4 [--fps F]``: every mesh of a folder (any format ``read_mesh``
    reads, e.g. written by ``scanimate animate``; a subject folder or its ``frames/``: the
    scans, not the fits; a subject's ``gt/``: its clean ``<id>.npz`` meshes) in sorted order,
    with one framing for the whole sequence; the frame rate comes from
    ``MESH_DIR/motion.json`` ("fps") unless given;
  * ``compare GT_DIR PRED_DIR --out MP4``: ground truth | prediction | prediction coloured by
    its per-vertex distance to the ground-truth surface, frames matched by sorted order.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from scanimate.errors import ConfigError, InputError

DEFAULT_FPS = 30.0


def _common(parser: argparse.ArgumentParser, size: tuple[int, int]) -> None:
    parser.add_argument("--size", type=int, nargs=2, default=list(size), metavar=("W", "H"),
                        help=f"image size in pixels (default {size[0]} {size[1]})")
    parser.add_argument("--yaw", type=float, default=0.0,
                        help="camera azimuth in degrees (0: in front of the subject)")
    parser.add_argument("--elevation", type=float, default=0.0, help="camera elevation, degrees")
    parser.add_argument("--ortho", action="store_true", help="orthographic camera")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``render`` subcommand's modes and options."""
    modes = parser.add_subparsers(dest="mode", metavar="MODE")
    modes.required = True
    p = modes.add_parser("turntable", help="contact sheet of views around one mesh")
    p.add_argument("mesh", type=Path, help="a .ply or .obj mesh")
    p.add_argument("--out", type=Path, required=True, help="output .png")
    p.add_argument("--views", type=int, default=8, help="number of views (default 8)")
    p.add_argument("--columns", type=int, default=4, help="views per row (default 4)")
    _common(p, (256, 320))
    p = modes.add_parser("video", help="video of a folder of meshes")
    p.add_argument("mesh_dir", type=Path,
                   help="folder of meshes (.ply / .obj / .glb / .stl / .mesh.npz), a subject "
                        "(its scans) or a subject's gt/ (its <id>.npz meshes)")
    p.add_argument("--out", type=Path, required=True, help="output .mp4")
    p.add_argument("--fps", type=float, default=None,
                   help="frames per second (default: motion.json's, else 30)")
    _common(p, (384, 512))
    p = modes.add_parser("compare", help="video: ground truth | prediction | error")
    p.add_argument("gt_dir", type=Path, help="folder of ground-truth meshes")
    p.add_argument("pred_dir", type=Path, help="folder of predicted meshes")
    p.add_argument("--out", type=Path, required=True, help="output .mp4")
    p.add_argument("--fps", type=float, default=None,
                   help="frames per second (default: motion.json's in PRED_DIR or GT_DIR)")
    p.add_argument("--max-error", type=float, default=0.03,
                   help="error (metres) at the top of the colour scale (default 0.03)")
    _common(p, (320, 400))


# ------------------------------------------------------------------------------ inputs
def list_meshes(folder: Path) -> list[Path]:
    """The meshes of a folder, sorted by name, hidden ones left out
    (:meth:`scanimate.data.subject_dir.SubjectDir.frame_meshes`): any format ``read_mesh``
    reads (.ply, .obj, .glb, .gltf, .stl and the compact .mesh.npz scans that ``synth`` and
    ``fit`` write); a subject folder's scans; a subject's ``gt/``: its ``<id>.npz`` clean
    meshes. InputError if the folder is missing or has none."""
    from scanimate.data.meshio import READ_SUFFIXES, SCAN_ARRAYS_SUFFIX
    from scanimate.data.subject_dir import SubjectDir

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("no such folder" if not folder.exists() else "not a folder", folder)
    files = SubjectDir.frame_meshes(folder)
    if not files:
        known = ", ".join((*READ_SUFFIXES, SCAN_ARRAYS_SUFFIX))
        raise InputError(f"no mesh files ({known}; a subject's gt/<id>.npz) in the folder",
                         folder)
    return files


def folder_fps(*folders: Path) -> float | None:
    """The "fps" of the first ``motion.json`` found in ``folders``, or None."""
    for folder in folders:
        path = Path(folder) / "motion.json"
        if not path.is_file():
            continue
        try:
            fps = float(json.loads(path.read_text(encoding="utf-8"))["fps"])
        except (ValueError, KeyError, TypeError, OSError) as exc:
            raise InputError(f"cannot read its fps ({type(exc).__name__}: {exc})", path) from exc
        if not math.isfinite(fps) or fps <= 0:
            raise InputError(f"fps must be > 0, got {fps}", path)
        return fps
    return None


def sequence_bounds(files: list[Path]) -> np.ndarray:
    """(2, 3) box around every mesh of ``files`` (read one at a time)."""
    from scanimate.data.meshio import read_mesh

    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for path in files:
        mesh = read_mesh(path)
        if mesh.n_vertices:
            lo, hi = np.minimum(lo, mesh.vertices.min(0)), np.maximum(hi, mesh.vertices.max(0))
    if not np.all(np.isfinite(lo)):
        raise InputError("every mesh is empty", files[0].parent)
    return np.stack([lo, hi])


def _view(args: argparse.Namespace) -> dict:
    width, height = args.size
    if width < 16 or height < 16 or width > 8192 or height > 8192:
        raise ConfigError(f"--size must be between 16 and 8192 pixels, got {width} {height}")
    return {"size": (width, height), "yaw": math.radians(args.yaw),
            "elevation": math.radians(args.elevation),
            "projection": "orthographic" if args.ortho else "perspective"}


def _fps(args: argparse.Namespace, *folders: Path) -> float:
    if args.fps is not None:
        if not math.isfinite(args.fps) or args.fps <= 0:
            raise ConfigError(f"--fps must be > 0, got {args.fps}")
        return float(args.fps)
    return folder_fps(*folders) or DEFAULT_FPS


def _check_out(path: Path, suffix: str) -> None:
    if path.suffix.lower() != suffix:
        raise ConfigError(f"--out must end in {suffix}, got {path}")
    if path.exists() and path.is_dir():
        raise InputError("is a folder, expected a file", path)


# ------------------------------------------------------------------------------- modes
def run_turntable(args: argparse.Namespace) -> int:
    from scanimate.data.meshio import read_mesh
    from scanimate.render.offscreen import backend, grid_labels, turntable
    from scanimate.render.raster import contact_sheet, write_png

    view = _view(args)
    _check_out(args.out, ".png")
    if args.views < 1 or args.columns < 1:
        raise ConfigError("--views and --columns must be >= 1")
    if not Path(args.mesh).is_file():
        raise InputError("no such file", args.mesh)
    mesh = read_mesh(args.mesh)
    if not mesh.n_vertices or not mesh.n_faces:
        raise InputError("the mesh has no triangles", args.mesh)
    t0 = time.perf_counter()
    tiles = turntable(mesh.vertices, mesh.faces, mesh.colors, args.views, view["size"],
                      view["elevation"], projection=view["projection"])
    seconds = time.perf_counter() - t0
    write_png(args.out, contact_sheet(tiles, grid_labels(args.views), min(args.columns,
                                                                          args.views)))
    print(f"wrote {args.out} ({args.views} views, {seconds / args.views:.3f} s per view, "
          f"{backend()})")
    return 0


def _video_frames(files: list[Path], view: dict, bounds: np.ndarray) -> Iterator[np.ndarray]:
    from scanimate.data.meshio import read_mesh
    from scanimate.render.offscreen import render_mesh

    for path in files:
        mesh = read_mesh(path)
        yield render_mesh(mesh.vertices, mesh.faces, mesh.colors, bounds=bounds, **view)


def run_video(args: argparse.Namespace) -> int:
    from scanimate.render.offscreen import backend
    from scanimate.render.video import write_video

    view = _view(args)
    _check_out(args.out, ".mp4")
    files = list_meshes(args.mesh_dir)
    fps = _fps(args, args.mesh_dir)
    bounds = sequence_bounds(files)
    t0 = time.perf_counter()
    count = write_video(args.out, _video_frames(files, view, bounds), fps)
    seconds = time.perf_counter() - t0
    print(f"wrote {args.out} ({count} frames at {fps:g} fps, {seconds / count:.3f} s per "
          f"frame, {backend()})")
    return 0


def vertex_errors(pred_vertices: np.ndarray, gt_vertices: np.ndarray,
                  gt_faces: np.ndarray) -> np.ndarray:
    """(V,) distance (metres) from each predicted vertex to the ground-truth surface (to its
    nearest vertex when the ground truth has no triangles)."""
    if len(gt_faces):
        from scanimate.mesh.distance import closest_points

        return closest_points(pred_vertices, gt_vertices, gt_faces)[0]
    from pykdtree.kdtree import KDTree

    return KDTree(np.asarray(gt_vertices, dtype=np.float64)).query(
        np.asarray(pred_vertices, dtype=np.float64), k=1)[0]


def _compare_frames(pairs, view: dict, bounds: np.ndarray, max_error: float, stats: list):
    from scanimate.data.meshio import read_mesh
    from scanimate.render.colormap import colormap, draw_colorbar
    from scanimate.render.offscreen import render_mesh
    from scanimate.render.video import side_by_side

    labels = ["ground truth", "prediction", f"error (0-{max_error * 100:g} cm)"]
    for gt_path, pred_path in pairs:
        gt, pred = read_mesh(gt_path), read_mesh(pred_path)
        if not gt.n_vertices:
            raise InputError("the ground-truth mesh is empty", gt_path)
        err = vertex_errors(pred.vertices, gt.vertices, gt.faces) if pred.n_vertices else \
            np.zeros(0)
        if len(err):
            stats.append(float(err.mean()))
        panels = [
            render_mesh(gt.vertices, gt.faces, gt.colors, bounds=bounds, **view),
            render_mesh(pred.vertices, pred.faces, pred.colors, bounds=bounds, **view),
            draw_colorbar(render_mesh(pred.vertices, pred.faces, colormap(err, max_error),
                                      bounds=bounds, **view), max_error),
        ]
        yield side_by_side(panels, labels, gap=2)


def run_compare(args: argparse.Namespace) -> int:
    from scanimate.render.offscreen import backend
    from scanimate.render.video import write_video

    view = _view(args)
    _check_out(args.out, ".mp4")
    if not args.max_error > 0:
        raise ConfigError(f"--max-error must be > 0, got {args.max_error}")
    gt_files, pred_files = list_meshes(args.gt_dir), list_meshes(args.pred_dir)
    if len(gt_files) != len(pred_files):
        print(f"scanimate: warning: {len(gt_files)} ground-truth and {len(pred_files)} "
              f"predicted meshes; comparing the first {min(len(gt_files), len(pred_files))}",
              file=sys.stderr)
    pairs = list(zip(gt_files, pred_files, strict=False))
    fps = _fps(args, args.pred_dir, args.gt_dir)
    gt_box = sequence_bounds([g for g, _ in pairs])
    pred_box = sequence_bounds([p for _, p in pairs])
    bounds = np.stack([np.minimum(gt_box[0], pred_box[0]), np.maximum(gt_box[1], pred_box[1])])
    stats: list[float] = []
    t0 = time.perf_counter()
    count = write_video(args.out, _compare_frames(pairs, view, bounds, args.max_error, stats),
                        fps)
    seconds = time.perf_counter() - t0
    mean = f", mean vertex error {1000 * float(np.mean(stats)):.1f} mm" if stats else ""
    print(f"wrote {args.out} ({count} frames at {fps:g} fps, {seconds / count:.3f} s per "
          f"frame, {backend()}{mean})")
    return 0


MODES = {"turntable": run_turntable, "video": run_video, "compare": run_compare}


def run(args: argparse.Namespace) -> int:
    """Run the chosen mode; user errors are raised as InputError / ConfigError."""
    return MODES[args.mode](args)
