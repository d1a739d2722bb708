"""Face normals, face areas and vertex normals of triangle meshes.

Shape names: ``V`` vertices, ``F`` faces. ``vertices`` are (V, 3) positions (metres unless a
caller says otherwise; areas are then m^2), ``faces`` (F, 3) integer indices. A face's normal
follows its winding: counter-clockwise seen from outside gives an outward normal, the direction
of ``(x1 - x0) x (x2 - x0)``. That cross product is the *area-scaled* normal: its length is
twice the face's area. A *unit* normal is it divided by its length; a degenerate (zero-area)
face gets the zero vector, never NaN.

Two forms of each operation:
  * numpy (no suffix): any float input, computed and returned in float64;
  * torch (``_torch`` suffix): tensors in and out, in the vertices' dtype and on their device,
    differentiable. Unit vectors come from ``torch.nn.functional.normalize`` (a length below
    1e-12 is divided by 1e-12, so a zero vector stays zero).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from torch import Tensor


def _unit_rows(x: np.ndarray) -> np.ndarray:
    """Rows of (N, 3) ``x`` divided by their length; zero rows stay zero."""
    length = np.linalg.norm(x, axis=1, keepdims=True)
    return np.divide(x, length, out=np.zeros_like(x), where=length > 0)


def face_normals(vertices: np.ndarray, faces: np.ndarray, *, unit: bool) -> np.ndarray:
    """(F, 3) float64 face normals: unit vectors (zero for degenerate faces) when ``unit``,
    else area-scaled (length = 2 x area)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return _unit_rows(cross) if unit else cross


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) float64 triangle areas, in square units of the vertices (m^2 for metres)."""
    return 0.5 * np.linalg.norm(face_normals(vertices, faces, unit=False), axis=1)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) float64 unit vertex normals: the sum of the area-scaled normals of the faces
    around each vertex, normalised (so larger faces weigh more). A vertex no face uses, or
    whose faces cancel, gets (0, 0, 0)."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    fn = face_normals(vertices, f, unit=False)
    n = len(vertices)
    out = np.zeros((n, 3))
    flat = f.reshape(-1)
    for c in range(3):
        out[:, c] = np.bincount(flat, weights=np.repeat(fn[:, c], 3), minlength=n)
    return _unit_rows(out)


def face_normals_torch(vertices: Tensor, faces: Tensor, *, unit: bool) -> Tensor:
    """(F, 3) face normals of (V, 3) vertices and (F, 3) int64 faces: unit when ``unit``
    (zero for degenerate faces), else area-scaled (length = 2 x area)."""
    import torch

    v0, v1, v2 = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    cross = torch.cross(v1 - v0, v2 - v0, dim=-1)
    return torch.nn.functional.normalize(cross, dim=-1) if unit else cross


def face_areas_torch(vertices: Tensor, faces: Tensor) -> Tensor:
    """(F,) triangle areas of (V, 3) vertices and (F, 3) int64 faces (m^2 for metres)."""
    return 0.5 * face_normals_torch(vertices, faces, unit=False).norm(dim=-1)


def vertex_normals_torch(vertices: Tensor, faces: Tensor) -> Tensor:
    """(V, 3) unit area-weighted vertex normals, as :func:`vertex_normals` (unused vertices get
    (0, 0, 0)), of (V, 3) vertices and (F, 3) int64 faces."""
    import torch

    fn = face_normals_torch(vertices, faces, unit=False)
    normals = torch.zeros_like(vertices)
    for k in range(3):
        normals.index_add_(0, faces[:, k], fn)
    return torch.nn.functional.normalize(normals, dim=-1)
