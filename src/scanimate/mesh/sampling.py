"""Area-weighted random points on triangle meshes.

Uniform sampling over a surface: pick a face with probability proportional to its area, then a
uniform point inside it. Both forms return the points and the index of the face each point lies
on (so callers can look up face normals, colours, ...). Positions are in the vertices' units.

  * :func:`sample_surface` (numpy, float64) draws from ``np.random.default_rng(seed)``: the
    face by ``rng.choice`` and the point by the square-root map
    ``(1 - sqrt(u), sqrt(u) (1 - w), sqrt(u) w)``. The evaluation metrics use it.
  * :func:`sample_faces_torch` / :func:`sample_surface_torch` draw from a ``torch.Generator``:
    ``torch.multinomial`` on the given face weights, then ``(u, w) = torch.rand(n, 2)``
    reflected into the triangle (``u + w > 1 -> (1 - u, 1 - w)``). For a given generator state
    the draws are fixed, so training runs repeat bit for bit.

The two streams are different: the same seed gives different points in numpy and torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from scanimate.mesh.normals import face_areas

if TYPE_CHECKING:
    import torch
    from torch import Tensor


def sample_surface(
    vertices: np.ndarray, faces: np.ndarray, n: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points uniformly distributed over the surface (area-weighted).

    Args:
        vertices: (V, 3) positions; faces: (F, 3) int indices, F >= 1.
        n: number of points.
        seed: seed of ``np.random.default_rng``.

    Returns:
        points (n, 3) float64 and face (n,) int64, the face each point lies on.

    Raises:
        ValueError: the mesh has zero total area.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    areas = face_areas(v, f)
    if areas.sum() <= 0:
        raise ValueError("the mesh has zero area")
    rng = np.random.default_rng(seed)
    face = rng.choice(len(f), size=n, p=areas / areas.sum())
    u, w = rng.random(n), rng.random(n)
    su = np.sqrt(u)
    bary = np.stack([1.0 - su, su * (1.0 - w), su * w], axis=1)
    points = np.einsum("nk,nkd->nd", bary, v[f[face]])
    return points, face.astype(np.int64)


def sample_faces_torch(
    weights: Tensor, n: int, generator: torch.Generator
) -> tuple[Tensor, Tensor]:
    """Random faces and uniform barycentric coordinates inside them.

    Draws, in this order, ``torch.multinomial(weights, n, replacement=True)`` and
    ``torch.rand(n, 2)`` from ``generator``.

    Args:
        weights: (F,) non-negative face weights (the face areas for uniform sampling).
        n: number of samples.
        generator: the random stream (advanced by the draws).

    Returns:
        face (n,) int64 and bary (n, 3) barycentric weights (each row sums to 1; corner 0
        weighs ``1 - u - w``, corner 1 ``u``, corner 2 ``w``).
    """
    import torch

    face = torch.multinomial(weights, n, replacement=True, generator=generator)
    u = torch.rand(n, 2, generator=generator)
    flip = u.sum(1) > 1
    u[flip] = 1 - u[flip]
    return face, torch.stack([1 - u[:, 0] - u[:, 1], u[:, 0], u[:, 1]], dim=1)


def sample_surface_torch(
    vertices: Tensor, faces: Tensor, areas: Tensor, n: int, generator: torch.Generator
) -> tuple[Tensor, Tensor]:
    """``n`` area-weighted points on a mesh, the draws of :func:`sample_faces_torch`.

    A point is ``x0 + u (x1 - x0) + w (x2 - x0)`` with the corners ``x0, x1, x2`` of its face.

    Args:
        vertices: (V, 3); faces: (F, 3) int64.
        areas: (F,) face areas (:func:`scanimate.mesh.normals.face_areas_torch`), passed in
            so that callers that sample often compute them once.
        n: number of points.
        generator: the random stream.

    Returns:
        points (n, 3) in the vertices' dtype, and face (n,) int64.
    """
    face, bary = sample_faces_torch(areas, n, generator)
    return barycentric_points(vertices, faces, face, bary), face


def barycentric_points(vertices: Tensor, faces: Tensor, face: Tensor, bary: Tensor) -> Tensor:
    """Points ``x0 + u (x1 - x0) + w (x2 - x0)`` of (n,) faces of a mesh ((V, 3) vertices,
    (F, 3) faces) at (n, 3) barycentric weights ``(1 - u - w, u, w)`` -> (n, 3), on the
    vertices' device (the draws of :func:`sample_faces_torch` give such faces and weights)."""
    corners = vertices[faces[face]]  # (n, 3, 3)
    return corners[:, 0] + bary[:, 1:2] * (corners[:, 1] - corners[:, 0]) + bary[:, 2:] * (
        corners[:, 2] - corners[:, 0]
    )
