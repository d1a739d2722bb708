"""Signed distance to a fixed closed triangle mesh on the tensors' device: the twin of
:class:`scanimate.mesh.distance.MeshDistance` in pure PyTorch.

:class:`MeshDistance` searches an AABB tree (libigl) on the host, so a query from GPU tensors
goes through the CPU and back. :class:`TorchMeshDistance` gives the same signed distance with
torch operations only, on whatever device its tensors live (CPU or CUDA, unchanged code), so
the geometry stage's body prior can run on a GPU without a host round trip.

Search: brute force over all triangles, cost O(points x faces), in chunks of
``point_chunk x face_chunk`` (point, triangle) pairs; for each point the chunk's smallest
squared distance is kept, so peak memory is bounded by the chunk (about 16 values of the
search dtype per pair, e.g. 1024 x 2048 pairs in float32 is about 128 MiB), not by the mesh.
The closest point on one triangle is the standard region test (Ericson, *Real-Time Collision
Detection*, 5.1.5): vertex, edge or face Voronoi region from signs of dot and triple products,
vectorised with ``torch.where``. A degenerate (zero-area or needle) triangle is also searched
as its three edges, whose closest point is kept when nearer, so no NaN appears.

Semantics, as :class:`MeshDistance`: the closest point ``c``; the sign from the angle-weighted
vertex normals interpolated at ``c`` with its barycentric coordinates (negative inside); the
direction ``n = sign (x - c) / |x - c|``, or the interpolated normal on the surface itself;
the value ``d = (x - c) . n``, differentiable in ``x`` with ``c`` and ``n`` constant (so its
gradient is ``n``). Lengths in metres. Differences: the search runs in the mesh's dtype
(float32 by default), and "on the surface" means ``|x - c|`` below a tolerance fitting that
dtype (1e-6 m for float32, 1e-9 m as :class:`MeshDistance` for float64). On a degenerate
triangle the normal is interpolated with the weights the search found, not recomputed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

#: Default chunk sizes of the brute-force search, in points and in faces.
POINT_CHUNK = 1024
FACE_CHUNK = 2048


@dataclass(frozen=True)
class _Triangles:
    """Per-face constants of the search, each (3, F) or (F,) on one device in one dtype."""

    a: Tensor  # (3, F) first corner
    ab: Tensor  # (3, F) b - a
    ac: Tensor  # (3, F) c - a
    ac_n: Tensor  # (3, F) (c - a) x n, with n = (b - a) x (c - a)
    n_ab: Tensor  # (3, F) n x (b - a)
    nn: Tensor  # (F,) |n|^2
    ab2: Tensor  # (F,) |b - a|^2
    ac2: Tensor  # (F,) |c - a|^2
    abac: Tensor  # (F,) (b - a) . (c - a)
    bc2: Tensor  # (F,) |c - b|^2
    degenerate: Tensor  # (D,) int64 indices of the degenerate faces

    @staticmethod
    def build(vertices: Tensor, faces: Tensor) -> _Triangles:
        """From (V, 3) vertices and (F, 3) int64 faces (same device)."""
        a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
        ab, ac, bc = b - a, c - a, c - b
        n = torch.cross(ab, ac, dim=1)
        nn = (n * n).sum(1)
        ab2, ac2, bc2 = (ab * ab).sum(1), (ac * ac).sum(1), (bc * bc).sum(1)
        longest2 = torch.maximum(torch.maximum(ab2, ac2), bc2)
        # |n| = 2 area = longest edge x height: a triangle whose height is below tol x its
        # longest edge (or of zero size) is degenerate
        tol = torch.finfo(vertices.dtype).eps ** 0.5
        degenerate = torch.nonzero(nn <= (tol * longest2) ** 2).reshape(-1)
        return _Triangles(
            a=a.T.contiguous(), ab=ab.T.contiguous(), ac=ac.T.contiguous(),
            ac_n=torch.cross(ac, n, dim=1).T.contiguous(),
            n_ab=torch.cross(n, ab, dim=1).T.contiguous(),
            nn=nn, ab2=ab2, ac2=ac2, abac=(ab * ac).sum(1), bc2=bc2, degenerate=degenerate)

    def take(self, index: Tensor) -> _Triangles:
        """The faces ``index`` (any 1-D int64 tensor) as their own set."""
        return _Triangles(
            a=self.a[:, index], ab=self.ab[:, index], ac=self.ac[:, index],
            ac_n=self.ac_n[:, index], n_ab=self.n_ab[:, index], nn=self.nn[index],
            ab2=self.ab2[index], ac2=self.ac2[index], abac=self.abac[index],
            bc2=self.bc2[index], degenerate=self.degenerate[:0])

    def to(self, device: torch.device | str) -> _Triangles:
        return _Triangles(**{k: getattr(self, k).to(device) for k in self.__dataclass_fields__})


def _safe_ratio(num: Tensor, den: Tensor) -> Tensor:
    """``num / den`` clamped to [0, 1], 0 where ``den`` is not positive."""
    ok = den > 0
    return torch.where(ok, num / torch.where(ok, den, torch.ones_like(den)), 0.0).clamp(0, 1)


def _offsets(points: Tensor, tri: _Triangles, lo: int, hi: int) -> list[Tensor]:
    """Three (P, Fc) components of ``p - a`` for points (P, 3) and faces ``lo:hi``."""
    return [points[:, k, None] - tri.a[k, None, lo:hi] for k in range(3)]


def _dot(u: list[Tensor], w: Tensor) -> Tensor:
    """(P, Fc) dot products of three (P, Fc) components ``u`` with (3, Fc) per-face ``w``."""
    return u[0] * w[0] + u[1] * w[1] + u[2] * w[2]


def _squared(ap: list[Tensor], tri: _Triangles, lo: int, hi: int, v: Tensor, w: Tensor) -> Tensor:
    """(P, Fc) squared distances |p - (a + v ab + w ac)|^2, component by component."""
    out = torch.zeros_like(v)
    for k in range(3):
        r = ap[k] - v * tri.ab[k, lo:hi] - w * tri.ac[k, lo:hi]
        out += r * r
    return out


def _triangle_weights(points: Tensor, tri: _Triangles, lo: int = 0,
                      hi: int | None = None) -> tuple[Tensor, Tensor, Tensor]:
    """Region-based closest points of (P, 3) points on faces ``lo:hi``: (P, Fc) barycentric
    weights ``v`` of b and ``w`` of c (the closest point is ``a + v (b - a) + w (c - a)``) and
    (P, Fc) squared distances."""
    ap = _offsets(points, tri, lo, hi)
    sl = slice(lo, hi)
    ab2, ac2, abac, bc2 = tri.ab2[sl], tri.ac2[sl], tri.abac[sl], tri.bc2[sl]
    d1, d2 = _dot(ap, tri.ab[:, sl]), _dot(ap, tri.ac[:, sl])  # ab . ap, ac . ap
    d3, d4 = d1 - ab2, d2 - abac  # ab . bp, ac . bp
    d5, d6 = d1 - abac, d2 - ac2  # ab . cp, ac . cp
    # twice the signed sub-areas times |n|: vb = n . (ap x ac), vc = n . (ab x ap), va the rest
    vb, vc = _dot(ap, tri.ac_n[:, sl]), _dot(ap, tri.n_ab[:, sl])
    nn = tri.nn[sl]
    va = nn - vb - vc
    # face region: the projection (weights clamped, so any round-off stays on the triangle)
    vb_c, vc_c = vb.clamp_min(0), vc.clamp_min(0)
    total = va.clamp_min(0) + vb_c + vc_c
    v, w = _safe_ratio(vb_c, total), _safe_ratio(vc_c, total)
    # the other regions, in reverse order of precedence (A, B, AB, C, AC, BC, face)
    in_bc = (va <= 0) & (d4 >= d3) & (d5 >= d6)
    w_bc = _safe_ratio(d4 - d3, bc2)
    v, w = torch.where(in_bc, 1 - w_bc, v), torch.where(in_bc, w_bc, w)
    in_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    v, w = torch.where(in_ac, 0.0, v), torch.where(in_ac, _safe_ratio(d2, ac2), w)
    in_c = (d6 >= 0) & (d5 <= d6)
    v, w = torch.where(in_c, 0.0, v), torch.where(in_c, 1.0, w)
    in_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    v, w = torch.where(in_ab, _safe_ratio(d1, ab2), v), torch.where(in_ab, 0.0, w)
    in_b = (d3 >= 0) & (d4 <= d3)
    v, w = torch.where(in_b, 1.0, v), torch.where(in_b, 0.0, w)
    in_a = (d1 <= 0) & (d2 <= 0)
    v, w = torch.where(in_a, 0.0, v), torch.where(in_a, 0.0, w)
    return v, w, _squared(ap, tri, lo, hi, v, w)


def _edge_weights(points: Tensor, tri: _Triangles, lo: int = 0,
                  hi: int | None = None) -> tuple[Tensor, Tensor, Tensor]:
    """As :func:`_triangle_weights`, searching only the three edges of each face (exact for a
    degenerate triangle, which is the union of its edges)."""
    ap = _offsets(points, tri, lo, hi)
    sl = slice(lo, hi)
    d1, d2 = _dot(ap, tri.ab[:, sl]), _dot(ap, tri.ac[:, sl])
    t_ab, t_ac = _safe_ratio(d1, tri.ab2[sl]), _safe_ratio(d2, tri.ac2[sl])
    # on bc: (p - b) . (c - b) = (ac . ap - ab . ap) - (ab . ac - |ab|^2)
    t_bc = _safe_ratio((d2 - d1) - (tri.abac[sl] - tri.ab2[sl]), tri.bc2[sl])
    zero = torch.zeros_like(d1)
    candidates = [(t_ab, zero), (zero, t_ac), (1 - t_bc, t_bc)]
    v, w = candidates[0]
    sq = _squared(ap, tri, lo, hi, v, w)
    for cv, cw in candidates[1:]:
        csq = _squared(ap, tri, lo, hi, cv, cw)
        nearer = csq < sq
        v, w, sq = torch.where(nearer, cv, v), torch.where(nearer, cw, w), torch.minimum(csq, sq)
    return v, w, sq


def _check_chunk(name: str, value: int) -> int:
    if int(value) < 1:
        raise ValueError(f"{name} must be a positive integer, got {value}")
    return int(value)


def _search(points: Tensor, tri: _Triangles, point_chunk: int = POINT_CHUNK,
            face_chunk: int = FACE_CHUNK) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Nearest triangle of each of (M, 3) points (the mesh's dtype and device): (M, 3) closest
    points, (M,) int64 face indices, (M, 3) barycentric weights of the face's corners there and
    (M,) squared distances (m^2). Ties go to the lowest face index (of the regular pass)."""
    point_chunk, face_chunk = _check_chunk("point_chunk", point_chunk), \
        _check_chunk("face_chunk", face_chunk)
    passes = [(tri, _triangle_weights, None)]
    if len(tri.degenerate):
        passes.append((tri.take(tri.degenerate), _edge_weights, tri.degenerate))
    num_faces = tri.nn.shape[0]
    out_face, out_v, out_w, out_sq = [], [], [], []
    with torch.no_grad():
        for p0 in range(0, len(points), point_chunk):
            p = points[p0:p0 + point_chunk]
            best_sq = torch.full((len(p),), torch.inf, dtype=p.dtype, device=p.device)
            best_face = torch.zeros(len(p), dtype=torch.int64, device=p.device)
            best_v, best_w = torch.zeros_like(best_sq), torch.zeros_like(best_sq)
            for subset, weights, index in passes:
                count = subset.nn.shape[0]
                for f0 in range(0, count, face_chunk):
                    f1 = min(f0 + face_chunk, count)
                    v, w, sq = weights(p, subset, f0, f1)
                    chunk_sq, arg = sq.min(dim=1)
                    nearer = chunk_sq < best_sq
                    face = arg + f0 if index is None else index[arg + f0]
                    best_sq = torch.where(nearer, chunk_sq, best_sq)
                    best_face = torch.where(nearer, face, best_face)
                    best_v = torch.where(nearer, v.gather(1, arg[:, None])[:, 0], best_v)
                    best_w = torch.where(nearer, w.gather(1, arg[:, None])[:, 0], best_w)
            out_face.append(best_face)
            out_v.append(best_v)
            out_w.append(best_w)
            out_sq.append(best_sq)
        if not out_face:
            empty = points.new_zeros((0, 3))
            return empty, torch.zeros(0, dtype=torch.int64, device=points.device), empty, \
                points.new_zeros(0)
        face, v, w = torch.cat(out_face), torch.cat(out_v), torch.cat(out_w)
        face = face.clamp(0, num_faces - 1)
        closest = (tri.a[:, face] + v * tri.ab[:, face] + w * tri.ac[:, face]).T
        weights = torch.stack([1 - v - w, v, w], dim=1)
        return closest.contiguous(), face, weights, torch.cat(out_sq)


def closest_points_on_triangles(points: Tensor, a: Tensor, b: Tensor,
                                c: Tensor) -> tuple[Tensor, Tensor]:
    """Closest point of each of (M, 3) points on each of T triangles (corners (T, 3) ``a``,
    ``b``, ``c``), densely: (M, T, 3) closest points and (M, T) squared distances (m^2).
    Memory is O(M x T); for a whole mesh use :func:`closest_point_search`. Degenerate triangles
    are searched as their edges too (no NaN)."""
    dtype = torch.promote_types(points.dtype, a.dtype)
    p = points.to(dtype).reshape(-1, 3)
    a, b, c = (x.to(dtype=dtype, device=p.device).reshape(-1, 3) for x in (a, b, c))
    count = len(a)
    tri = _Triangles.build(torch.cat([a, b, c]),
                           torch.arange(3 * count, device=p.device).reshape(3, count).T)
    with torch.no_grad():
        v, w, sq = _triangle_weights(p, tri)
        if len(tri.degenerate):
            dv, dw, dsq = _edge_weights(p, tri.take(tri.degenerate))
            index = tri.degenerate
            nearer = dsq < sq[:, index]
            v[:, index] = torch.where(nearer, dv, v[:, index])
            w[:, index] = torch.where(nearer, dw, w[:, index])
            sq[:, index] = torch.minimum(dsq, sq[:, index])
        closest = a + v[..., None] * (b - a) + w[..., None] * (c - a)
    return closest, sq


def closest_point_search(points: Tensor, vertices: Tensor, faces: Tensor,
                         point_chunk: int = POINT_CHUNK,
                         face_chunk: int = FACE_CHUNK) -> tuple[Tensor, Tensor]:
    """Nearest point of a triangle mesh to each of (M, 3) points (metres), by brute force over
    all (F, 3) faces of (V, 3) ``vertices`` in chunks of ``point_chunk x face_chunk`` pairs
    (peak memory about 16 x point_chunk x face_chunk values of the points' dtype, on the
    points' device). Returns (M, 3) closest points (the points' dtype) and (M,) int64 indices
    of their faces; ties go to the lowest face index, so the result does not depend on the
    chunk sizes."""
    p = points.reshape(-1, 3)
    v = torch.as_tensor(vertices).to(dtype=p.dtype, device=p.device)
    f = torch.as_tensor(faces).to(dtype=torch.int64, device=p.device)
    closest, face, _, _ = _search(p, _Triangles.build(v, f), point_chunk, face_chunk)
    return closest, face


def angle_weighted_vertex_normals(vertices: Tensor, faces: Tensor) -> Tensor:
    """(V, 3) unit vertex normals of (V, 3) vertices and (F, 3) int64 faces: each face's unit
    normal weighted by its corner angle at the vertex, summed and normalised (libigl's
    ``PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE``). Degenerate faces add nothing; a vertex with
    no weight gets (0, 0, 0)."""
    corners = [vertices[faces[:, k]] for k in range(3)]
    cross = torch.cross(corners[1] - corners[0], corners[2] - corners[0], dim=1)
    unit = torch.nn.functional.normalize(cross, dim=1, eps=1e-30)
    out = torch.zeros_like(vertices)
    for k in range(3):
        e1 = corners[(k + 1) % 3] - corners[k]
        e2 = corners[(k + 2) % 3] - corners[k]
        angle = torch.atan2(torch.cross(e1, e2, dim=1).norm(dim=1), (e1 * e2).sum(1))
        out.index_add_(0, faces[:, k], angle[:, None] * unit)
    return torch.nn.functional.normalize(out, dim=1, eps=1e-30)


class TorchMeshDistance:
    """Signed distance to one mesh, on one device (the interface of :class:`MeshDistance`).

    Args:
        vertices: (V, 3) vertices (metres), tensor or array.
        faces: (F, 3) triangles, closed and consistently oriented (normals outward).
        device: where the mesh's tensors live and the search runs.
        dtype: the search's floating dtype (float32 unless float64 is asked for).
        point_chunk, face_chunk: the search's chunk sizes (see :func:`closest_point_search`).

    Attributes ``vertices`` (V, 3), ``faces`` (F, 3) int64 and ``vertex_normals`` (V, 3) are
    tensors on ``device``.
    """

    def __init__(self, vertices: np.ndarray | Tensor, faces: np.ndarray | Tensor,
                 device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32,
                 point_chunk: int = POINT_CHUNK, face_chunk: int = FACE_CHUNK):
        if not dtype.is_floating_point:
            raise ValueError(f"dtype must be floating point, got {dtype}")
        v = torch.as_tensor(np.asarray(vertices) if not isinstance(vertices, Tensor)
                            else vertices.detach()).to(dtype=dtype, device=device)
        f = torch.as_tensor(np.asarray(faces) if not isinstance(faces, Tensor)
                            else faces.detach()).to(dtype=torch.int64, device=device)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or not len(f):
            raise ValueError(f"need (V, 3) vertices and (F, 3) faces, got {tuple(v.shape)}, "
                             f"{tuple(f.shape)}")
        if int(f.min()) < 0 or int(f.max()) >= len(v):
            raise ValueError(f"faces index vertices outside [0, {len(v)})")
        self.vertices, self.faces = v.contiguous(), f.contiguous()
        self.point_chunk = _check_chunk("point_chunk", point_chunk)
        self.face_chunk = _check_chunk("face_chunk", face_chunk)
        self.vertex_normals = angle_weighted_vertex_normals(self.vertices, self.faces)
        self._triangles = _Triangles.build(self.vertices, self.faces)
        #: |x - c| below this (metres) counts as on the surface: the direction is the normal
        self.surface_tolerance = 1e-9 if dtype == torch.float64 else 1e-6

    @property
    def device(self) -> torch.device:
        return self.vertices.device

    def to(self, device: torch.device | str) -> TorchMeshDistance:
        """A copy with the mesh's tensors on ``device``."""
        out = object.__new__(TorchMeshDistance)
        out.__dict__.update(self.__dict__)
        out.vertices, out.faces = self.vertices.to(device), self.faces.to(device)
        out.vertex_normals = self.vertex_normals.to(device)
        out._triangles = self._triangles.to(device)
        return out

    def closest(self, points: Tensor) -> tuple[Tensor, Tensor]:
        """(M, 3) points (metres) -> (M, 3) closest surface points and (M, 3) unit directions
        ``n`` (the distance's gradient: from the surface towards the point outside, away from
        it inside), in the mesh's dtype on the points' device (the search runs on the mesh's
        device; points elsewhere are moved there and back). Not differentiable."""
        with torch.no_grad():
            p = torch.as_tensor(points).detach().reshape(-1, 3).to(
                dtype=self.vertices.dtype, device=self.device)
            c, face, weights, _ = _search(p, self._triangles, self.point_chunk,
                                          self.face_chunk)
            normal = (weights[..., None] * self.vertex_normals[self.faces[face]]).sum(1)
            normal = normal / normal.norm(dim=1, keepdim=True).clamp_min(1e-12)
            offset = p - c
            dist = offset.norm(dim=1, keepdim=True)
            inside = (offset * normal).sum(1, keepdim=True) < 0
            sign = 1 - 2 * inside.to(offset.dtype)
            direction = torch.where(dist < self.surface_tolerance, normal,
                                    sign * offset / dist.clamp_min(1e-12))
        device = points.device if isinstance(points, Tensor) else self.device
        return c.to(device), direction.to(device)

    def __call__(self, points: Tensor) -> Tensor:
        """(..., 3) points -> (...) signed distances (metres), differentiable in ``points``."""
        return self.value_and_direction(points)[0]

    def value_and_direction(self, points: Tensor) -> tuple[Tensor, Tensor]:
        """(..., 3) points -> (...) signed distances (metres; differentiable in ``points``, as
        :meth:`__call__`) and (..., 3) their gradient, the unit directions ``n`` (constant), in
        the points' dtype on their device."""
        flat = points.reshape(-1, 3)
        c, n = self.closest(flat.detach())
        c, n = c.to(points.dtype), n.to(points.dtype)
        d = ((flat - c) * n).sum(-1)
        return d.reshape(points.shape[:-1]), n.reshape(points.shape)
