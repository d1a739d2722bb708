"""Guess a raw scan's length unit and up axis from its geometry (pure numpy functions).

Real scans arrive in metres, centimetres or millimetres, with y or z up (sometimes upside
down). These functions look only at the points, so they work on any mesh format:

* :func:`detect_units`: the body's height (the extent along its up axis, else the largest
  extent) must be an adult's 1.0-2.2 m; the unit that puts it in that range (or nearest to
  it, in ratio) wins.
* :func:`detect_up_axis`: the up axis is y or z (x up is not considered): the one along which
  the surface is spread most (standard deviation, area-weighted when faces are given). Extent
  alone fails on a T-pose, whose arm span equals its height; the spread does not, because the
  arms are thin and most of the surface sits near the middle of the span. The sign comes from
  the floor: the end whose slab (the last 8% of the height) has the wider footprint holds the
  feet (two feet, or a floor patch) rather than the top of the head. Hands raised above the
  head defeat this cue.
* :func:`rotation_to_y_up`: the proper rotation taking the detected up axis to +y (for a z-up
  body facing -y, the project's y-up, +z-facing convention).
"""

from __future__ import annotations

import numpy as np

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Unit name -> metres per unit."""

HEIGHT_RANGE = (1.0, 2.2)
"""Heights (metres) a scanned person is expected to have."""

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
