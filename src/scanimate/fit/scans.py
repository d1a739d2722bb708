"""A folder of raw scans as the fitter reads it: naming, order, units, up axis, simplification.

* Every file with a mesh suffix the reader knows (PLY, OBJ with or without MTL/texture,
  GLB/glTF, STL, and the project's compact ``<id>.mesh.npz``) is a scan; its file-name stem
  (the name less ``.mesh.npz``) is its frame id.
* Order: natural (``scan_2`` before ``scan_10``). A stem ending in ``_NNNN`` (or ``.NNNN``)
  belongs to the sequence named by what comes before; other stems form one sequence, ``scans``.
* Units and the up axis are detected once, from the first scan (a person 1.0-2.2 m tall; the
  up axis from the body's extent and the floor, :mod:`scanimate.data.units`), unless given; every
  scan is then converted to metres, y up, by one scale and one rotation.
* Fitting sees a simplified copy of each scan (quadric decimation by ``fast_simplification``);
  the training scans keep at most ``max_faces`` faces.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanimate.data.meshio import READ_SUFFIXES, SCAN_ARRAYS_SUFFIX, Mesh, read_mesh, scan_stem
from scanimate.data.subject_dir import SubjectDir, parse_frame_id
from scanimate.data.units import (
    HEIGHT_RANGE,
    UNITS,
    detect_units,
    detect_up_axis,
    rotation_to_y_up,
)
from scanimate.errors import InputError
from scanimate.mesh.normals import vertex_normals
from scanimate.mesh.sampling import sample_surface
from scanimate.mesh.topology import sort_faces

UP_CHOICES = ("auto", "y", "z", "-y", "-z")
UNIT_CHOICES = ("auto", "m", "cm", "mm")
DEFAULT_SEQUENCE = "scans"


def natural_key(name: str) -> list:
    """Sort key that orders the digit runs of ``name`` as numbers."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


@dataclass(frozen=True)
class ScanFile:
    """One scan file: ``id`` (file stem), ``seq`` (sequence name), ``index`` (frame number)."""

    path: Path
    id: str
    seq: str
    index: int


def find_scans(folder: Path) -> list[ScanFile]:
    """The scans of a folder (not recursive; a subject's ``frames/``,
    :attr:`~scanimate.data.subject_dir.SubjectDir.frames_dir`, when the folder itself has
    none), ordered by sequence, then naturally by name.

    Raises:
        InputError: missing folder, no scan in it, or two scans with one stem.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("not a directory", folder)
    paths = [p for p in folder.iterdir() if p.is_file() and scan_stem(p) is not None]
    if not paths and SubjectDir(folder).frames_dir.is_dir():
        folder = SubjectDir(folder).frames_dir
        paths = [p for p in folder.iterdir() if p.is_file() and scan_stem(p) is not None]
    if not paths:
        looked = ", ".join((*READ_SUFFIXES, SCAN_ARRAYS_SUFFIX))
        raise InputError(f"no scans found (looked for {looked})", folder)
    stems: dict[str, Path] = {}
    for p in sorted(paths):
        stem = scan_stem(p)
        if stem in stems:
            raise InputError(f"two scans named {stem!r} ({stems[stem].name}, {p.name})", p)
        stems[stem] = p
    out = []
    for stem, path in stems.items():
        seq, index = parse_frame_id(stem)
        if seq == stem:  # no frame number: one sequence in name order
            seq, index = DEFAULT_SEQUENCE, -1
        out.append(ScanFile(path, stem, seq, index))
    out.sort(key=lambda s: (natural_key(s.seq), s.index, natural_key(s.id)))
    return out


@dataclass
class Frame:
    """A scan in the fitting world (metres, y up) and its simplified copy for fitting.

    Attributes:
        file: where it came from.
        mesh: the scan (at most ``max_faces`` faces), metres, y up, colours if any.
        points: (P, 3) float32 area-uniform samples of the simplified scan, metres.
        normals: (P, 3) float32 unit normals at ``points`` (interpolated vertex normals).
        height: extent along y, metres.
        floor: the floor height (y, metres) when the scan has a floor patch, else None; floor
            points are removed from ``points``.
    """

    file: ScanFile
    mesh: Mesh
    points: np.ndarray
    normals: np.ndarray
    height: float
    floor: float | None


@dataclass(frozen=True)
class WorldFrame:
    """From a scan file's coordinates to the fitting world: x_world = scale * R x_file."""

    units: str
    up: str
    scale: float
    rotation: np.ndarray  # (3, 3)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) file coordinates -> metres, y up."""
        return (np.asarray(points, dtype=np.float64) @ self.rotation.T) * self.scale

    def to_json(self) -> dict:
        return {"units": self.units, "up": self.up, "scale": self.scale,
                "rotation": np.round(self.rotation, 12).tolist()}


def resolve_world(meshes: Mesh | list[Mesh], units: str = "auto", up: str = "auto"
                  ) -> tuple[WorldFrame, dict]:
    """The :class:`WorldFrame` of a folder's scans, detecting what is ``"auto"``: the up axis
    by a majority of ``meshes`` (a few scans spread over the folder: one crouching or kicking
    pose can mislead the floor test), the units from the first.

    Returns:
        the frame and ``{"units": "detected"|"given", "up": ...}``.
    """
    meshes = [meshes] if isinstance(meshes, Mesh) else list(meshes)
    mesh = meshes[0]
    how = {"units": "given", "up": "given"}
    if up == "auto":
        from collections import Counter

        votes = Counter(detect_up_axis(m.vertices, m.faces) for m in meshes)
        up = max(votes, key=lambda a: (votes[a], a == detect_up_axis(mesh.vertices, mesh.faces)))
        how["up"] = "detected"
    if units == "auto":
        units, scale = detect_units(mesh.vertices, up)
        how["units"] = "detected"
    else:
        scale = UNITS[units]
    return WorldFrame(units, up, float(scale), rotation_to_y_up(up)), how


def read_scan(path: Path) -> Mesh:
    """Read and check one scan (one-line InputError for unreadable, empty or faceless ones)."""
    from scanimate.data.dataset import check_scan

    mesh = read_mesh(path)
    if mesh.n_faces == 0:
        raise InputError(f"the mesh has no faces ({mesh.n_vertices} vertices)", path)
    check_scan(mesh, path)
    return mesh


def simplify(mesh: Mesh, max_faces: int) -> Mesh:
    """The mesh decimated to about ``max_faces`` faces by quadric simplification (colours
    follow the nearest original vertex); unchanged when it already has no more."""
    if mesh.n_faces <= max_faces:
        return mesh
    import fast_simplification

    target = 1.0 - max_faces / mesh.n_faces
    verts, faces = fast_simplification.simplify(
        mesh.vertices.astype(np.float32), mesh.faces.astype(np.int32), target_reduction=target)
    colors = None
    if mesh.colors is not None:
        from pykdtree.kdtree import KDTree

        _, idx = KDTree(mesh.vertices).query(np.asarray(verts, dtype=np.float64), k=1)
        colors = mesh.colors[idx.astype(np.int64)]
    return Mesh(np.asarray(verts, dtype=np.float64), np.asarray(faces, dtype=np.int64), colors)


def find_floor(points: np.ndarray, normals: np.ndarray, slab: float = 0.015,
               min_fraction: float = 0.04, min_extent: float = 0.6) -> float | None:
    """Floor height of a scan, when its lowest slab is a wide flat patch facing up.

    Args:
        points, normals: (P, 3) metres, y up.
        slab: thickness of the bottom slab examined (m).
        min_fraction: the slab must hold at least this share of the points...
        min_extent: ...spread at least this wide (m) in x and z, their normals mostly +y.

    Returns:
        the floor's y (metres) or None.
    """
    y = points[:, 1]
    low = y <= y.min() + slab
    if low.mean() < min_fraction:
        return None
    ext = np.percentile(points[low][:, [0, 2]], 98, axis=0) - np.percentile(
        points[low][:, [0, 2]], 2, axis=0)
    if ext.min() < min_extent or np.mean(np.abs(normals[low, 1]) > 0.9) < 0.8:
        return None
    return float(np.median(y[low]))


def prepare_frame(file: ScanFile, mesh: Mesh, world: WorldFrame, max_faces: int,
                  fit_faces: int, n_points: int, seed: int) -> Frame:
    """Convert a read scan to the fitting world and sample its fitting points. The faces are
    put in sorted order first, so that the simplification, the samples and the fit do not
    depend on the order a tool wrote them in."""
    verts = world.apply(mesh.vertices)
    scan = simplify(Mesh(verts, sort_faces(mesh.faces), mesh.colors), max_faces)
    small = simplify(scan, fit_faces)
    pts, face = sample_surface(small.vertices, small.faces, n_points, seed)
    vn = vertex_normals(small.vertices, small.faces)
    nrm = vn[small.faces[face]].mean(axis=1)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    floor = find_floor(pts, nrm)
    if floor is not None:
        keep = pts[:, 1] > floor + 0.02
        pts, nrm = pts[keep], nrm[keep]
    height = float(np.ptp(pts[:, 1])) if len(pts) else 0.0
    return Frame(file, scan, pts.astype(np.float32), nrm.astype(np.float32), height, floor)


def check_person(frame: Frame) -> str | None:
    """Why a converted scan is not taken for a standing person, or None: among others, its
    height (metres) is outside :data:`~scanimate.data.units.HEIGHT_RANGE` by more than half
    below or a tenth above."""
    lo, hi = HEIGHT_RANGE
    if len(frame.points) < 100:
        return "too few surface points after removing the floor"
    extent = np.ptp(frame.points, axis=0)
    if not lo * 0.5 <= frame.height <= hi * 1.1:
        return f"height {frame.height:.2f} m is not a person's (expected {lo}-{hi} m)"
    if extent[1] < 0.8 * max(extent[0], extent[2]) and extent.max() > 2.5:
        return "the shape is not a standing person's"
    return None
