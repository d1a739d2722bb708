"""The skirt: a separate tube from the waist to below the knees, bridging the two legs.

A skirt is not an offset of the legs. In the rest pose (T-pose) the body is cut at the waist
height ``y_top`` and at a height ``y_cut`` inside the skirt; the leg and pelvis surface between
the two cuts is dropped. The waist cut's boundary loop (M vertices, sorted by angle ``phi``
around the pelvis axis) becomes ring 0 of a tube of K more rings at heights
y_top > y_1 > ... > y_K = y_hem, sampled at the M angles and their midpoints (2M). Ring k's
radius in direction phi is

    r_k(phi) = max(r_{k-1}(phi) + tan(flare) dy,  R_k(phi) + margin(y_k)),

with R_k the body's radial extent at height y_k (convex in angle: a +-0.25 rad max filter,
both legs together) and margin growing linearly from ``ease`` at the waist to ``hem_ease`` at
the hem. So the skirt is fitted at the waist, hangs from the widest part of the hips and flares
slightly. The legs below ``y_cut`` stay in the surface (seen through the open hem).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanimate.errors import InputError
from scanimate.mesh.boundary import boundary_edges


@dataclass(frozen=True)
class SkirtShape:
    """Where the skirt sits, metres (rest space)."""

    y_top: float
    y_hem: float
    y_cut: float
    ease: float
    hem_ease: float
    flare_degrees: float = 7.0


def drop_band(
    vertices: np.ndarray, faces: np.ndarray, armness: np.ndarray, shape: SkirtShape
) -> np.ndarray:
    """(F,) bool: faces kept after removing the body between ``y_cut`` and ``y_top``.

    Args:
        vertices: (V, 3) rest vertices; faces: (F, 3); armness: (V,) in [0, 1] (arms are kept).
    """
    cy = vertices[faces, 1].mean(1)
    arm = armness[faces].max(1) > 0.5
    return ~((cy > shape.y_cut) & (cy < shape.y_top) & ~arm)


def waist_loop(
    vertices: np.ndarray, faces: np.ndarray, centre: np.ndarray, y_mid: float
) -> tuple[np.ndarray, np.ndarray]:
    """The boundary loop of the cut torso above ``y_mid``, ordered by angle.

    Args:
        vertices: (V, 3); faces: (F, 3) the kept faces; centre: (2,) pelvis (x, z).

    Returns:
        loop: (M,) vertex indices; phi: (M,) their angles atan2(z - cz, x - cx), increasing.

    Raises:
        InputError: the cut does not leave one simple loop (body too coarse or odd shape).
    """
    boundary = boundary_edges(faces)
    upper = boundary[(vertices[boundary, 1] > y_mid).all(1)]
    ids, deg = np.unique(upper.reshape(-1), return_counts=True)
    if len(ids) < 8 or (deg != 2).any():
        raise InputError("skirt: the waist cut does not give one simple boundary loop")
    phi = np.arctan2(vertices[ids, 2] - centre[1], vertices[ids, 0] - centre[0])
    order = np.argsort(phi, kind="stable")
    return ids[order], phi[order]


def radial_extent(
    points: np.ndarray, centre: np.ndarray, phi: np.ndarray, window: float = 0.25
) -> np.ndarray:
    """(M,) largest distance from the axis among ``points`` (N, 3) within +-window of phi."""
    if not len(points):
        return np.zeros(len(phi))
    dx, dz = points[:, 0] - centre[0], points[:, 2] - centre[1]
    bins = 360
    idx = np.floor((np.arctan2(dz, dx) + np.pi) / (2 * np.pi) * bins).astype(int) % bins
    best = np.zeros(bins)
    np.maximum.at(best, idx, np.hypot(dx, dz))
    half = max(1, int(round(window / (2 * np.pi) * bins)))
    spread = np.max([np.roll(best, s) for s in range(-half, half + 1)], axis=0)
    q = np.floor((phi + np.pi) / (2 * np.pi) * bins).astype(int) % bins
    return spread[q]


def ring_heights(shape: SkirtShape, spacing: float) -> np.ndarray:
    """(K,) ring heights below the waist, from y_top - spacing down to y_hem (metres)."""
    k = max(2, int(np.ceil((shape.y_top - shape.y_hem) / spacing)))
    return np.linspace(shape.y_top, shape.y_hem, k + 1)[1:]


def double_angles(phi: np.ndarray) -> np.ndarray:
    """(2M,) the M angles with the (circular) midpoints between neighbours interleaved."""
    nxt = np.roll(phi, -1)
    nxt[-1] += 2.0 * np.pi
    mid = 0.5 * (phi + nxt)
    mid = np.where(mid > np.pi, mid - 2.0 * np.pi, mid)
    return np.stack([phi, mid], axis=1).reshape(-1)


def tube_rings(
    ring0: np.ndarray,
    phi: np.ndarray,
    centre: np.ndarray,
    heights: np.ndarray,
    body_points: np.ndarray,
    shape: SkirtShape,
) -> np.ndarray:
    """Vertices of rings 1..K, (K, 2M, 3) metres, at the angles :func:`double_angles` (phi).

    Rings below the waist carry twice the waist loop's samples, as the skirt widens.

    Args:
        ring0: (M, 3) clothed positions of the waist loop; phi: (M,) their angles.
        centre: (2,) axis (x, z); heights: (K,) ring heights, decreasing.
        body_points: (N, 3) rest body vertices the skirt must enclose (no arms).
    """
    r0 = np.hypot(ring0[:, 0] - centre[0], ring0[:, 2] - centre[1])
    r_prev = np.stack([r0, 0.5 * (r0 + np.roll(r0, -1))], axis=1).reshape(-1)
    angles = double_angles(phi)
    y_prev = shape.y_top
    flare = np.tan(np.deg2rad(shape.flare_degrees))
    depth = max(shape.y_top - shape.y_hem, 1e-6)
    rings = []
    for y in heights:
        band = body_points[np.abs(body_points[:, 1] - y) < 0.015]
        frac = (shape.y_top - y) / depth
        margin = shape.ease + (shape.hem_ease - shape.ease) * frac
        extent = radial_extent(band, centre, angles) + margin
        r = np.maximum(r_prev + flare * (y_prev - y), extent)
        rings.append(np.stack([centre[0] + r * np.cos(angles), np.full_like(r, y),
                               centre[1] + r * np.sin(angles)], axis=1))
        r_prev, y_prev = r, y
    return np.stack(rings)


def tube_faces(loop: np.ndarray, n_rings: int, first_new: int) -> np.ndarray:
    """Triangles joining ring 0 (the M body vertices ``loop``) and K new rings of 2M vertices.

    New ring k (1..K) vertex j has index ``first_new + (k - 1) 2M + j``; vertex 2m lies below
    loop vertex m. All triangles share one orientation (fix it with :func:`orient_outwards`).

    Returns:
        (3 M + 4 M (K - 1), 3) int64 faces.
    """
    m = len(loop)
    idx = first_new + np.arange(n_rings * 2 * m).reshape(n_rings, 2 * m)
    t, t1 = loop, np.roll(loop, -1)
    q = idx[0]
    even, odd, even1 = q[0::2], q[1::2], np.roll(q[0::2], -1)
    first = np.concatenate([np.stack([t, t1, odd], 1), np.stack([t, odd, even], 1),
                            np.stack([t1, even1, odd], 1)])
    a, d = idx[:-1], idx[1:]
    b, c = np.roll(a, -1, axis=1), np.roll(d, -1, axis=1)
    rest = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                           np.stack([a, c, d], -1).reshape(-1, 3)])
    return np.concatenate([first, rest]).astype(np.int64)


def orient_outwards(vertices: np.ndarray, faces: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Flip all ``faces`` (a tube) if most of their normals point towards the axis."""
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    radial = tri.mean(1) - np.array([centre[0], 0.0, centre[1]])
    radial[:, 1] = 0.0
    return faces if (normal * radial).sum(1).mean() > 0 else faces[:, ::-1].copy()


def dots_colors(
    points: np.ndarray, centre: np.ndarray, colors: tuple, spacing: float = 0.055
) -> np.ndarray:
    """(N, 3) polka dots on the tube, laid out in (arc length, height) at rest (metres)."""
    base, accent = (np.asarray(c, dtype=np.float64) for c in colors)
    phi = np.arctan2(points[:, 2] - centre[1], points[:, 0] - centre[0])
    s = phi * 0.2  # arc length on a 20 cm cylinder, so dots do not stretch with the flare
    row = np.floor(points[:, 1] / spacing)
    shift = 0.5 * spacing * (row % 2)
    ds = (s + shift) % spacing - 0.5 * spacing
    dy = points[:, 1] % spacing - 0.5 * spacing
    dot = np.hypot(ds, dy) < 0.3 * spacing
    return np.where(dot[:, None], accent, base)
