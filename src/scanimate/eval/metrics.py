"""Surface metrics of docs/method.md#evaluation: point-to-surface distance, normal error,
Chamfer distance.

The closest points come from :func:`scanimate.mesh.distance.closest_points`.

Units: every function takes and returns **metres** (the project's unit); only the report
helpers (:func:`surface_report`, :class:`SurfaceReport`) convert distances to millimetres.
Normals are unit vectors; a mesh's face normal follows its winding (counter-clockwise seen from
outside = outward). ``D_n = 1 - cos`` is 0 for equal normals and 2 for opposite ones.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from scanimate.mesh.distance import as_points, as_triangle_mesh, closest_points
from scanimate.mesh.normals import face_normals
from scanimate.mesh.sampling import sample_surface

MM_PER_M = 1000.0


def _surface_samples(
    vertices: np.ndarray, faces: np.ndarray, n: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` area-weighted points (n, 3) of :func:`scanimate.mesh.sampling.sample_surface` and
    the unit normals (n, 3) of the faces they lie on."""
    v, f = as_triangle_mesh(vertices, faces)
    points, face = sample_surface(v, f, n, seed)
    return points, face_normals(v, f[face], unit=True)


def s2m_distance(
    ref_points: np.ndarray, pred_vertices: np.ndarray, pred_faces: np.ndarray
) -> np.ndarray:
    """D_s2m per point: distance (metres) from each reference point to the predicted mesh.

    Args:
        ref_points: (N, 3) points sampled on the reference surface, metres.
        pred_vertices: (V, 3) predicted mesh vertices, metres.
        pred_faces: (F, 3) predicted faces.

    Returns:
        (N,) unsigned distances, metres; D_s2m is their mean.
    """
    return closest_points(ref_points, pred_vertices, pred_faces)[0]


def normal_error(
    ref_normals: np.ndarray,
    ref_points: np.ndarray,
    pred_vertices: np.ndarray,
    pred_faces: np.ndarray,
) -> tuple[float, np.ndarray]:
    """D_n: 1 - cos between each reference normal and the predicted face normal at the closest
    point of the predicted mesh.

    Args:
        ref_normals: (N, 3) reference normals (normalised here).
        ref_points: (N, 3) reference points, metres.
        pred_vertices, pred_faces: the predicted mesh.

    Returns:
        mean D_n (float, in [0, 2]) and the per-point values (N,).
    """
    if len(ref_normals) != len(ref_points):
        raise ValueError(f"{len(ref_normals)} normals for {len(ref_points)} points")
    _, face, _ = closest_points(ref_points, pred_vertices, pred_faces)
    return _normal_error_on(ref_normals, face, pred_vertices, pred_faces)


def _normal_error_on(ref_normals: np.ndarray, face: np.ndarray, pred_vertices: np.ndarray,
                     pred_faces: np.ndarray) -> tuple[float, np.ndarray]:
    """:func:`normal_error` with the predicted faces (N,) closest to the points known."""
    n_ref = as_points(ref_normals, "ref_normals")
    n_ref = n_ref / np.maximum(np.linalg.norm(n_ref, axis=1, keepdims=True), 1e-12)
    v, f = as_triangle_mesh(pred_vertices, pred_faces)
    n_pred = face_normals(v, f[face], unit=True)
    per_point = 1.0 - np.einsum("nd,nd->n", n_ref, n_pred)
    per_point = np.clip(per_point, 0.0, 2.0)
    return float(per_point.mean()), per_point


def chamfer(
    a_vertices: np.ndarray,
    a_faces: np.ndarray,
    b_vertices: np.ndarray,
    b_faces: np.ndarray,
    n: int = 100_000,
    seed: int = 0,
) -> float:
    """Two-way point-to-surface Chamfer distance, metres.

    ``n`` points are sampled on each mesh; the result is the mean of the mean a->b and the mean
    b->a point-to-mesh distances (not squared).
    """
    pa, _ = sample_surface(*as_triangle_mesh(a_vertices, a_faces), n, seed)
    pb, _ = sample_surface(*as_triangle_mesh(b_vertices, b_faces), n, seed + 1)
    a_to_b = s2m_distance(pa, b_vertices, b_faces).mean()
    b_to_a = s2m_distance(pb, a_vertices, a_faces).mean()
    return float(0.5 * (a_to_b + b_to_a))


@dataclass
class SurfaceReport:
    """Errors of a predicted mesh against a reference mesh, distances in millimetres."""

    s2m_mm: float
    """Mean distance from reference samples to the predicted mesh (D_s2m)."""
    normal_error: float
    """Mean 1 - cos between reference and predicted normals (D_n), dimensionless."""
    chamfer_mm: float
    """Two-way Chamfer distance."""
    num_points: int
    """Points sampled per mesh."""

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def surface_report(
    ref_vertices: np.ndarray,
    ref_faces: np.ndarray,
    pred_vertices: np.ndarray,
    pred_faces: np.ndarray,
    n: int = 100_000,
    seed: int = 0,
) -> SurfaceReport:
    """D_s2m, D_n and Chamfer of a predicted mesh against a reference, in mm (meshes in metres).

    The reference samples of D_s2m and D_n are the same ``n`` points (seeded); Chamfer adds
    ``n`` samples on the prediction.
    """
    points, normals = _surface_samples(ref_vertices, ref_faces, n, seed)
    s2m, face, _ = closest_points(points, pred_vertices, pred_faces)  # D_s2m and D_n share it
    d_n, _ = _normal_error_on(normals, face, pred_vertices, pred_faces)
    pred_points, _ = sample_surface(*as_triangle_mesh(pred_vertices, pred_faces), n, seed + 1)
    back = s2m_distance(pred_points, ref_vertices, ref_faces)
    return SurfaceReport(
        s2m_mm=float(s2m.mean() * MM_PER_M),
        normal_error=d_n,
        chamfer_mm=float(0.5 * (s2m.mean() + back.mean()) * MM_PER_M),
        num_points=n,
    )
