"""A virtual body scanner: new topology every frame, holes where no camera sees, noise.

For one frame, given the clean posed ground-truth mesh (world space, metres):

1. **Re-meshing.** The GT mesh is refined by midpoint subdivision until its edges are below
   ``dense_edge * cell`` (the topology and interpolation matrix are computed once per subject,
   :func:`dense_topology`), then **vertex clustering** on a grid of ``cell`` metres whose origin
   is shifted by a random per-frame offset: each occupied cell becomes one vertex (the mean of
   its points and colours), faces are re-indexed, degenerate faces dropped, faces on the same
   three cells cancelled by orientation (:func:`cancel_duplicates`), and faces on non-manifold
   edges (shared by 3+ faces, where clustering folded the surface)
   removed; the small holes this leaves (at most ``fill_edges`` boundary edges) are closed
   with triangle fans, so the holes that remain are the scanner's.
2. **Visibility.** Cameras stand on rings around the subject (``azimuths`` per ring, ring
   heights ``heights`` above the lowest GT point, at ``distance`` from its vertical axis). A
   scan vertex is seen when some camera lies in front of it (cos of the angle between the
   vertex normal and the direction to the camera above ``min_cos``) and the segment from the
   vertex (lifted max(``ray_offset``, 0.4 ``cell``) along its normal, since cell means sit
   slightly inside convex parts) to the camera hits no GT triangle (embree occlusion
   queries through embreex, the engine trimesh uses). Faces with an unseen corner are
   removed, then components of fewer than ``min_component`` faces. Soles, the crotch, the
   armpits and finger gaps end up as holes.
3. **Noise.** Gaussian position noise of ``noise`` metres per coordinate; colours get a
   per-frame gain N(1, gain_noise) and per-vertex Gaussian noise ``color_noise``, clipped to
   [0, 1].

Random numbers come only from the generator passed in (seeded per frame by the caller).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from scanimate.mesh.boundary import fill_small_holes
from scanimate.mesh.normals import vertex_normals
from scanimate.mesh.subdivide import subdivide_n
from scanimate.mesh.topology import compact, drop_nonmanifold_faces, remove_small_components


@dataclass(frozen=True)
class ScannerConfig:
    """Scanner settings; lengths in metres."""

    cell: float = 0.005
    noise: float = 0.001
    color_noise: float = 0.02
    gain_noise: float = 0.03
    azimuths: int = 8
    heights: tuple[float, ...] = (0.3, 0.8, 1.3, 1.8, 2.3)
    distance: float = 2.2
    min_cos: float = 0.25
    ray_offset: float = 0.002
    min_component: int = 30
    dense_edge: float = 0.6
    fill_edges: int = 10

    @property
    def n_cameras(self) -> int:
        return self.azimuths * len(self.heights)


def dense_topology(
    faces: np.ndarray, n_vertices: int, edge_length: float, cfg: ScannerConfig
) -> tuple[np.ndarray, sp.csr_matrix]:
    """Refinement of the GT topology used for re-meshing: (F', 3) faces and (V', V) matrix."""
    target = cfg.dense_edge * cfg.cell
    times = max(0, int(np.ceil(np.log2(max(edge_length / target, 1.0)))))
    return subdivide_n(faces, n_vertices, times)


def cluster(
    points: np.ndarray, colors: np.ndarray, faces: np.ndarray, cell: float, offset: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertex clustering on a grid.

    Args:
        points: (N, 3) dense vertices; colors: (N, 3); faces: (F, 3) dense faces.
        cell: grid spacing; offset: (3,) grid shift in [0, cell).

    Returns:
        vertices: (V, 3) cell means; colors: (V, 3) cell means; faces: (F', 3) re-indexed,
        through :func:`cancel_duplicates`.
    """
    origin = points.min(0) - offset
    q = np.floor((points - origin) / cell).astype(np.int64)
    dims = q.max(0) + 1
    keys = (q[:, 0] * dims[1] + q[:, 1]) * dims[2] + q[:, 2]
    _, inv = np.unique(keys, return_inverse=True)
    n = int(inv.max()) + 1
    counts = np.bincount(inv, minlength=n).astype(np.float64)
    verts = np.stack([np.bincount(inv, points[:, c], n) for c in range(3)], 1) / counts[:, None]
    cols = np.stack([np.bincount(inv, colors[:, c], n) for c in range(3)], 1) / counts[:, None]
    return verts, cols, cancel_duplicates(inv[faces], n)


def cancel_duplicates(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Drop degenerate faces and cancel faces on the same 3 vertices by orientation.

    Faces on one vertex triple are counted +1 or -1 by orientation; a net 0 (a fold: two
    triangles back to back) removes them all, otherwise one face of the majority orientation
    is kept (the first in input order).

    Args:
        faces: (F, 3) int64; n_vertices: V.

    Returns:
        (F', 3) faces in input order.
    """
    f = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
              & (faces[:, 0] != faces[:, 2])]
    s = np.sort(f, axis=1)
    code = (s[:, 0] * n_vertices + s[:, 1]) * n_vertices + s[:, 2]
    # orientation: +1 when the face, rotated to start at its smallest index, reads (lo, mid, hi)
    k = np.argmin(f, axis=1)
    rot = np.take_along_axis(f, (np.arange(3)[None, :] + k[:, None]) % 3, axis=1)
    sign = np.where(rot[:, 1] < rot[:, 2], 1, -1)
    uniq, inv = np.unique(code, return_inverse=True)
    net = np.bincount(inv, weights=sign, minlength=len(uniq))
    keep_sign = np.sign(net)[inv]
    candidate = (keep_sign != 0) & (sign == keep_sign)
    idx = np.nonzero(candidate)[0]
    _, first = np.unique(inv[idx], return_index=True)
    return f[np.sort(idx[first])]


def camera_positions(points: np.ndarray, cfg: ScannerConfig) -> np.ndarray:
    """(C, 3) camera centres on rings around the subject's vertical axis (metres)."""
    lo, hi = points.min(0), points.max(0)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * np.hypot(hi[0] - lo[0], hi[2] - lo[2])
    dist = max(cfg.distance, 1.5 * radius)
    cams = []
    for ring, height in enumerate(cfg.heights):
        shift = 0.5 * (ring % 2) * 2.0 * np.pi / cfg.azimuths
        for k in range(cfg.azimuths):
            a = 2.0 * np.pi * k / cfg.azimuths + shift
            cams.append([centre[0] + dist * np.cos(a), lo[1] + height,
                         centre[2] + dist * np.sin(a)])
    return np.asarray(cams)


def visible(
    vertices: np.ndarray,
    normals: np.ndarray,
    occluder,
    cameras: np.ndarray,
    cfg: ScannerConfig,
) -> np.ndarray:
    """(V,) bool: seen by at least one camera.

    Args:
        vertices: (V, 3) scan vertices; normals: (V, 3) unit normals.
        occluder: an :class:`Occluder` of the GT mesh.
        cameras: (C, 3) camera centres.
    """
    seen = np.zeros(len(vertices), dtype=bool)
    origins = vertices + max(cfg.ray_offset, 0.4 * cfg.cell) * normals
    for cam in cameras:
        todo = np.nonzero(~seen)[0]
        if not len(todo):
            break
        to_cam = cam - vertices[todo]
        dist = np.linalg.norm(to_cam, axis=1)
        direction = to_cam / dist[:, None]
        facing = (direction * normals[todo]).sum(1) > cfg.min_cos
        cand = todo[facing]
        if not len(cand):
            continue
        blocked = occluder.blocked(origins[cand], direction[facing], dist[facing])
        seen[cand[~blocked]] = True
    return seen


class Occluder:
    """Occlusion queries against a triangle mesh: embree (embreex) when installed, else
    trimesh's pure-python ray tracer. Coordinates are rescaled to a ~100-unit box for float32
    precision, as trimesh does.

    Args:
        vertices: (V, 3) metres; faces: (F, 3).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        self.origin = vertices.min(0)
        self.scale = 100.0 / max(float(np.ptp(vertices, axis=0).max()), 1e-9)
        try:
            from embreex import rtcore_scene
            from embreex.mesh_construction import TriangleMesh
        except ImportError:  # pragma: no cover - slow fallback
            import trimesh

            self.scene = None
            self.fallback = trimesh.ray.ray_triangle.RayMeshIntersector(
                trimesh.Trimesh(vertices, faces, process=False, validate=False))
            return
        self.scene = rtcore_scene.EmbreeScene()
        TriangleMesh(scene=self.scene, vertices=self._scaled(vertices),
                     indices=np.ascontiguousarray(faces, dtype=np.int32))

    def _scaled(self, points: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray((points - self.origin) * self.scale, dtype=np.float32)

    def blocked(self, origins: np.ndarray, directions: np.ndarray,
                lengths: np.ndarray) -> np.ndarray:
        """(N,) bool: the segment origin + t direction, 0 < t < length, hits the mesh.

        Args:
            origins: (N, 3); directions: (N, 3) unit; lengths: (N,) metres.
        """
        if self.scene is None:  # pragma: no cover
            return self.fallback.intersects_any(origins, directions)
        hit = self.scene.run(self._scaled(origins), np.ascontiguousarray(directions, np.float32),
                             dists=np.ascontiguousarray(lengths * self.scale, np.float32),
                             query="OCCLUDED")
        return hit != -1


def scan(
    gt_vertices: np.ndarray,
    gt_faces: np.ndarray,
    gt_colors: np.ndarray,
    dense_faces: np.ndarray,
    dense_matrix: sp.csr_matrix,
    cfg: ScannerConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scan one frame.

    Args:
        gt_vertices: (V, 3) clean posed GT mesh, world space, metres; gt_faces: (F, 3);
        gt_colors: (V, 3) in [0, 1].
        dense_faces, dense_matrix: from :func:`dense_topology`.
        cfg: scanner settings.
        rng: this frame's generator.

    Returns:
        vertices (S, 3) metres, faces (T, 3), colors (S, 3) in [0, 1].
    """
    dense = dense_matrix @ gt_vertices
    dense_col = dense_matrix @ gt_colors
    offset = rng.uniform(0.0, cfg.cell, size=3)
    verts, cols, faces = cluster(dense, dense_col, dense_faces, cfg.cell, offset)
    faces = fill_small_holes(drop_nonmanifold_faces(faces), cfg.fill_edges)
    faces, keep = compact(faces, len(verts))
    verts, cols = verts[keep], cols[keep]
    normals = vertex_normals(verts, faces)
    seen = visible(verts, normals, Occluder(gt_vertices, gt_faces),
                   camera_positions(gt_vertices, cfg), cfg)
    faces = faces[seen[faces].all(1)]
    faces = remove_small_components(faces, len(verts), cfg.min_component)
    faces, keep = compact(faces, len(verts))
    verts, cols = verts[keep], cols[keep]
    noise_rng, color_rng = rng.spawn(2)
    verts = verts + noise_rng.normal(0.0, cfg.noise, size=verts.shape) if cfg.noise > 0 else verts
    gain = 1.0 + cfg.gain_noise * color_rng.normal()
    cols = cols * gain + color_rng.normal(0.0, cfg.color_noise, size=cols.shape)
    return verts, faces, np.clip(cols, 0.0, 1.0)
