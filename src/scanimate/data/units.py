"""Length units and up axes: the one place that decides them, for scans and for BVH motions.

Real scans arrive in metres, centimetres or millimetres, with y or z up (sometimes upside
down). These functions look only at the points, so they work on any mesh format:

* :func:`to_metres`: the policy every mesh reader uses (subject folders, their GT meshes):
  a declared "cm" or "mm" is trusted; a declared "m" is trusted unless the bounding-box
  diagonal is over :data:`MM_DIAGONAL` (the unit is then detected, millimetres when detection
  still says metres); "auto" detects. The mesh comes back scaled by :data:`UNITS`.
* :func:`detect_units`: the body's height (the extent along its up axis, else the largest
  extent) must be an adult's (:data:`HEIGHT_RANGE`, 1.0-2.2 m); the unit that puts it in that
  range (or nearest to it, in ratio) wins.
* :func:`detect_up_axis`: the up axis is y or z (x up is not considered): the one along which
  the surface is spread most (standard deviation, area-weighted when faces are given). Extent
  alone fails on a T-pose, whose arm span equals its height; the spread does not, because the
  arms are thin and most of the surface sits near the middle of the span. The sign comes from
  the floor: the end whose slab (the last 8% of the height) has the wider footprint holds the
  feet (two feet, or a floor patch) rather than the top of the head. Hands raised above the
  head defeat this cue.
* :func:`rotation_to_y_up`: the proper rotation taking the detected up axis to +y (for a z-up
  body facing -y, the project's y-up, +z-facing convention).

BVH motions name more units (:data:`BVH_UNITS`: also inches and CMU's cgspeed unit), guessed
from the rest skeleton's hip height by :func:`detect_bvh_units`; a BVH's up axis is read from
its mapped joints by :func:`scanimate.data.retarget.detect_bvh_up_axis`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scanimate.data.meshio import Mesh

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Scan unit name -> metres per unit."""

BVH_UNITS = {**UNITS, "inch": 0.0254, "cgspeed (1/0.45 inch)": 0.0254 / 0.45}
"""BVH unit name -> metres per unit: the scan units and the ones motion-capture files use."""

HEIGHT_RANGE = (1.0, 2.2)
"""Heights (metres) a scanned person is expected to have."""

MM_DIAGONAL = 20.0
"""A mesh declared in metres whose bounding-box diagonal is above this many "metres" is not
(a person in millimetres, usually): :func:`to_metres` detects its unit instead."""

NOMINAL_HIP_HEIGHT = 0.9
"""Hip height (metres) of a standing adult, for :func:`detect_bvh_units`."""

UNIT_TOLERANCE = 1.6
""":func:`detect_bvh_units`: a guess this far (as a factor) from every named unit is
"unknown"."""

UP_AXES = ("y", "z", "-y", "-z")

_ROTATIONS = {
    "y": np.eye(3),
    "-y": np.diag([1.0, -1.0, -1.0]),  # 180 degrees about x
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),  # -90 about x
    "-z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),  # +90 about x
}

FLOOR_SLAB = 0.08
"""Fraction of the height at each end compared by :func:`detect_up_axis`."""


def _points(vertices, faces=None) -> tuple[np.ndarray, np.ndarray]:
    """Sample positions and their weights: face centroids weighted by area, else vertices."""
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    vertices = vertices[np.all(np.isfinite(vertices), axis=1)] if faces is None else vertices
    if faces is not None and len(faces):
        tri = vertices[np.asarray(faces, dtype=np.int64).reshape(-1, 3)]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        ok = np.isfinite(area) & (area > 0)
        if ok.any():
            return tri[ok].mean(axis=1), area[ok] / area[ok].sum()
    if not len(vertices):
        raise ValueError("no finite vertices")
    return vertices, np.full(len(vertices), 1.0 / len(vertices))


def detect_units(vertices, up: str | None = None) -> tuple[str, float]:
    """Guess the length unit of a scanned person's vertices.

    Args:
        vertices: (V, 3) positions in the file's unit.
        up: the up axis if known (``"y"``, ``"-z"``, ...); otherwise the largest bounding-box
            extent is taken as the height (for a T-pose that is the arm span, close enough).

    Returns:
        ``(unit, scale)``: ``"m"``, ``"cm"`` or ``"mm"`` and the factor to metres (1, 0.01,
        0.001). The unit putting the height in :data:`HEIGHT_RANGE` wins, else the nearest one
        in ratio (a 0.6 m object stays metres; a 3,000-unit one is millimetres).

    Raises:
        ValueError: no finite vertex, or all vertices at one point.
    """
    pts = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        raise ValueError("no finite vertices")
    extent = pts.max(axis=0) - pts.min(axis=0)
    height = float(extent["xyz".index(up[-1])] if up else extent.max())
    if height <= 0:
        raise ValueError("all vertices at one point")
    lo, hi = np.log(HEIGHT_RANGE)

    def miss(scale: float) -> float:  # distance in log-ratio from the expected range
        h = np.log(height * scale)
        return max(lo - h, h - hi, 0.0)

    unit = min(UNITS, key=lambda name: (miss(UNITS[name]), -UNITS[name]))
    return unit, UNITS[unit]


def _detect_scan_units(vertices, up: str | None) -> str:
    """:func:`detect_units` of a scan: its height along ``up``, else (or when the scan is flat
    along ``up``) its largest extent."""
    try:
        return detect_units(vertices, up=up)[0]
    except ValueError:  # flat along ``up``
        return detect_units(vertices)[0]


def to_metres(mesh: Mesh, unit: str = "auto", up: str | None = None) -> tuple[Mesh, str]:
    """A scanned person's mesh in metres, and the unit it was found to be in.

    Args:
        mesh: the mesh as read, vertices (V, 3) in the file's unit.
        unit: the declared unit: ``"cm"`` and ``"mm"`` are trusted; ``"m"`` is trusted unless
            the bounding-box diagonal is over :data:`MM_DIAGONAL`, when the unit is detected
            (``"mm"`` if detection still says metres); ``"auto"`` is detected.
        up: the mesh's up axis when known (``"y"``, ``"-z"``, ...): detection then measures the
            height along it; otherwise (or when the mesh is flat along it) the largest extent.

    Returns:
        ``(mesh_in_metres, unit_found)``: ``mesh`` itself when the unit is ``"m"``, else a
        scaled copy (:data:`UNITS`); the unit is ``"m"``, ``"cm"`` or ``"mm"``.

    Raises:
        ValueError: an unknown ``unit``, or (detecting) no finite vertex or all at one point.
    """
    if unit == "auto":
        found = _detect_scan_units(mesh.vertices, up)
    elif unit == "m" and mesh.diagonal() > MM_DIAGONAL:
        found = _detect_scan_units(mesh.vertices, up)
        found = "mm" if found == "m" else found
    elif unit in UNITS:
        found = unit
    else:
        raise ValueError(f"unit must be one of {', '.join(UNITS)} or 'auto', got {unit!r}")
    return (mesh if found == "m" else mesh.scaled(UNITS[found])), found


def detect_up_axis(vertices, faces=None) -> str:
    """Guess which way is up for a scanned standing person.

    Args:
        vertices: (V, 3) positions (any unit).
        faces: (F, 3) triangles; when given, the statistics are area-weighted (vertex density
            of scans varies a lot), else every vertex counts once.

    Returns:
        ``"y"``, ``"z"``, ``"-y"`` or ``"-z"`` (see the module docstring for the rule).

    Raises:
        ValueError: no finite vertex.
    """
    pts, w = _points(vertices, faces)
    centre = w @ pts
    spread = np.sqrt(w @ (pts - centre) ** 2)
    axis = 1 if spread[1] >= spread[2] else 2
    other = [a for a in range(3) if a != axis]
    coord = pts[:, axis]
    lo, hi = coord.min(), coord.max()
    slab = FLOOR_SLAB * (hi - lo)

    def footprint(mask: np.ndarray) -> float:
        if mask.sum() < 3:
            return 0.0
        sub = pts[mask][:, other]
        ext = np.percentile(sub, 98, axis=0) - np.percentile(sub, 2, axis=0)
        return float(ext[0] * ext[1])

    bottom, top = footprint(coord <= lo + slab), footprint(coord >= hi - slab)
    name = "xyz"[axis]
    return name if bottom >= top else f"-{name}"


def rotation_to_y_up(up: str) -> np.ndarray:
    """(3, 3) proper rotation R with ``R @ up_vector = +y`` (apply as ``vertices @ R.T``).

    ``"z"`` is -90 degrees about x (a z-up body facing -y then faces +z); ``"-y"`` and the
    others rotate about x too, so x (left-right) is kept where possible.
    """
    if up not in _ROTATIONS:
        raise ValueError(f"up axis must be one of {', '.join(UP_AXES)}, got {up!r}")
    return _ROTATIONS[up].copy()


UP_CLEAR_RATIO = 1.3
""":func:`up_axis_is_clear`: how much more the surface must spread along one of y / z."""


def up_axis_is_clear(vertices, faces=None, min_ratio: float = UP_CLEAR_RATIO) -> bool:
    """Whether :func:`detect_up_axis` has a clear choice between y and z: the surface spreads
    at least ``min_ratio`` times more along one than the other (a standing person: about 3 or
    more; a sphere or a crouching blob: about 1, where the detected axis means nothing).

    Raises:
        ValueError: no finite vertex.
    """
    pts, w = _points(vertices, faces)
    spread = np.sqrt(w @ (pts - w @ pts) ** 2)
    lo, hi = sorted((float(spread[1]), float(spread[2])))
    return hi >= min_ratio * lo and hi > 0


def detect_bvh_units(points: np.ndarray, hip: np.ndarray) -> tuple[str, float]:
    """A BVH file's unit guessed from its rest skeleton's hip height, and that height.

    Args:
        points: (N, 3) rest joints and end sites, file units, already rotated y up.
        hip: (3,) rest hip midpoint (or pelvis), same axes and units.

    Returns:
        A key of :data:`BVH_UNITS` (the one whose factor is nearest, in ratio, to putting the
        hip :data:`NOMINAL_HIP_HEIGHT` m high), or ``"unknown"`` when none is within
        :data:`UNIT_TOLERANCE` or the hip is not above the lowest point; the hip height above
        the lowest rest point (file units).
    """
    height = float(hip[1] - points[:, 1].min())
    if not height > 1e-9:
        return "unknown", height
    guess = NOMINAL_HIP_HEIGHT / height
    name, metres = min(BVH_UNITS.items(), key=lambda kv: abs(np.log(guess / kv[1])))
    return (name if abs(np.log(guess / metres)) <= np.log(UNIT_TOLERANCE) else "unknown"), height
