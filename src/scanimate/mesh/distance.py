"""Distances to a triangle mesh: the closest surface points of a set of points
(:func:`closest_points`, the one closest-point query of the project: the evaluation's
point-to-surface figures, the error colours of the renderer and the viewer) and the signed
distance to a fixed closed mesh, differentiable in the query points (:class:`MeshDistance`).

Both work in the units of their inputs (metres everywhere in the project) and in float64.
Importing this module does not import torch; :class:`MeshDistance` takes and returns tensors.

The geometry stage can learn the clothed surface as a correction of the minimal body's signed
distance (``geometry.prior: body``); :class:`MeshDistance` gives that distance. Its AABB tree
is built once (libigl), so each query costs only the closest-point search (``igl.signed_distance``
rebuilds its tree at every call, about 0.1 s on a 27k-face body).

Sign: the side of the closest point's normal, the angle-weighted vertex normals interpolated
there (the pseudonormal test at a vertex, its smooth blend on a face or an edge). Negative
inside, as the SDF of :mod:`scanimate.nets.sdf`.

Gradient: the distance is written ``(x - c) . n`` with the closest point ``c`` and the unit
direction ``n = sign (x - c) / |x - c|`` held constant, so its value is the signed distance
and its derivative in ``x`` is ``n``, the exact gradient of the distance (away from the medial
axis). On the surface itself (``|x - c|`` below 1e-9 m) ``n`` is the interpolated normal.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import igl
import numpy as np

if TYPE_CHECKING:
    from torch import Tensor


def as_triangle_mesh(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and faces (F, 3) as libigl wants them: C-contiguous float64 and int64.

    Raises:
        ValueError: other shapes, no face, or a face index outside ``0 .. V - 1``.
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise ValueError(f"expected (V, 3) vertices and (F>0, 3) faces, got {v.shape}, {f.shape}")
    if f.min() < 0 or f.max() >= len(v):
        raise ValueError("face indices out of range")
    return v, f


def as_points(points, name: str = "points") -> np.ndarray:
    """Points (N, 3) as a C-contiguous float64 array; ValueError for another shape."""
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} must be (N, 3), got {p.shape}")
    return p


def closest_points(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The closest point of a triangle mesh to each of ``points`` (exact, by libigl's AABB tree).

    Args:
        points: (N, 3) query points (N may be 0).
        vertices: (V, 3) mesh vertices, in the points' units (metres in the project).
        faces: (F, 3) triangles, F > 0, any orientation (the distance is unsigned).

    Returns:
        distances (N,) float64, unsigned, in the inputs' units; the index (N,) int64 of the
        face each closest point lies on; the closest points (N, 3) float64.

    Raises:
        ValueError: points not (N, 3), or a mesh that :func:`as_triangle_mesh` refuses.
    """
    p = as_points(points)
    v, f = as_triangle_mesh(vertices, faces)
    tree = igl.AABB()
    tree.init(v, f)
    return _query(tree, v, f, p)


def _query(tree, v: np.ndarray, f: np.ndarray, p: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`closest_points` on a built tree of the checked mesh ``v``, ``f``."""
    if not len(p):
        return np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    sq, face, closest = tree.squared_distance(v, f, p)
    return (np.sqrt(np.maximum(sq, 0.0)), np.asarray(face, dtype=np.int64).reshape(-1),
            np.asarray(closest, dtype=np.float64).reshape(-1, 3))


class MeshDistance:
    """Signed distance to one mesh.

    Args:
        vertices: (V, 3) vertices (metres).
        faces: (F, 3) triangles, closed and consistently oriented (normals outward).
    """

    def __init__(self, vertices: np.ndarray | Tensor, faces: np.ndarray | Tensor):
        v, f = as_triangle_mesh(_numpy(vertices), _numpy(faces))
        self.vertices, self.faces = v, f
        self._tree = igl.AABB()
        self._tree.init(v, f)
        self.vertex_normals = igl.per_vertex_normals(
            v, f, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE)

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, 3) points -> (M, 3) closest surface points and (M, 3) unit directions ``n``
        (the distance's gradient: from the surface towards the point outside, away from it
        inside)."""
        p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        if not len(p):
            return np.zeros((0, 3)), np.zeros((0, 3))
        _, face, c = _query(self._tree, self.vertices, self.faces, p)
        corners = self.faces[face]  # (M, 3)
        bary = barycentric(c, self.vertices[corners])
        normal = (bary[..., None] * self.vertex_normals[corners]).sum(1)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True).clip(1e-12)
        offset = p - c
        dist = np.linalg.norm(offset, axis=1)
        sign = np.where((offset * normal).sum(1) < 0, -1.0, 1.0)
        on_surface = dist < 1e-9
        direction = np.where(on_surface[:, None], normal,
                             sign[:, None] * offset / dist.clip(1e-12)[:, None])
        return c, direction

    def __call__(self, points: Tensor) -> Tensor:
        """(..., 3) points -> (...) signed distances, differentiable in ``points``."""
        return self.value_and_direction(points)[0]

    def value_and_direction(self, points: Tensor) -> tuple[Tensor, Tensor]:
        """(..., 3) points -> (...) signed distances (differentiable in ``points``, as
        :meth:`__call__`) and (..., 3) their gradient, the unit directions ``n`` (constant)."""
        import torch

        flat = points.reshape(-1, 3)
        c, n = self.closest(flat.detach().cpu().numpy())
        c = torch.as_tensor(c, dtype=points.dtype, device=points.device)
        n = torch.as_tensor(n, dtype=points.dtype, device=points.device)
        d = ((flat - c) * n).sum(-1)
        return d.reshape(points.shape[:-1]), n.reshape(points.shape)


def barycentric(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(M, 3) points in the planes of (M, 3, 3) triangles -> (M, 3) barycentric coordinates
    (degenerate triangles get the centroid's)."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    e0, e1, e2 = b - a, c - a, points - a
    d00, d01, d11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    d20, d21 = (e2 * e0).sum(1), (e2 * e1).sum(1)
    denom = d00 * d11 - d01 * d01
    ok = np.abs(denom) > 1e-30
    safe = np.where(ok, denom, 1.0)
    v = np.where(ok, (d11 * d20 - d01 * d21) / safe, 1.0 / 3.0)
    w = np.where(ok, (d00 * d21 - d01 * d20) / safe, 1.0 / 3.0)
    return np.stack([1.0 - v - w, v, w], axis=1)


def _numpy(x: np.ndarray | Tensor) -> np.ndarray:
    """An array or a tensor (any device) as a numpy array."""
    return x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)
