"""Signed distance to a fixed closed triangle mesh on the tensors' device: the twin of
:class:`scanimate.mesh.distance.MeshDistance` in pure PyTorch.

:class:`MeshDistance` searches an AABB tree (libigl) on the host, so a query from GPU tensors
goes through the CPU and back. :class:`TorchMeshDistance` gives the same signed distance with
torch operations only, on whatever device its tensors live (CPU or CUDA, unchanged code), so
the geometry stage's body prior can run on a GPU without a host round trip.

Search: brute force over all triangles, cost O(points x faces), in chunks of
``point_chunk x face_chunk`` (point, triangle) pairs; for each point the smallest squared
distance over the chunks is kept, so peak memory is bounded by the chunk (about 18 values of
the search dtype per pair: 2048 x 4096 pairs in float32, the default off the CPU, take about
600 MiB), not by the mesh. The closest point on one triangle is the standard region test
(Ericson, *Real-Time Collision Detection*, 5.1.5): vertex, edge or face Voronoi region from
signs of dot products and of the projection's barycentric weights, vectorised with
``torch.where``. A degenerate triangle (zero area, or a needle whose height is below
sqrt(eps) of its longest edge) is searched as its three edges instead, so no NaN appears.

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

import copy
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor


def _reciprocal(x: Tensor) -> Tensor:
    """``1 / x`` where ``x`` is positive, else 0 (a ratio over a zero length is then 0)."""
    ok = x > 0
    return torch.where(ok, 1 / torch.where(ok, x, torch.ones_like(x)), torch.zeros_like(x))


@dataclass(frozen=True)
class _Triangles:
    """Per-face constants of the search, each (3, F) or (F,), on one device in one dtype."""

    a: Tensor  # (3, F) first corner
    ab: Tensor  # (3, F) b - a
    ac: Tensor  # (3, F) c - a
    ac_n: Tensor  # (3, F) (c - a) x n / |n|^2, with n = (b - a) x (c - a)
    n_ab: Tensor  # (3, F) n x (b - a) / |n|^2
    ab2: Tensor  # (F,) |b - a|^2
    abac: Tensor  # (F,) (b - a) . (c - a)
    ac2: Tensor  # (F,) |c - a|^2
    inv_ab2: Tensor  # (F,) 1 / |b - a|^2 (0 for a zero-length edge)
    inv_ac2: Tensor  # (F,) 1 / |c - a|^2
    inv_bc2: Tensor  # (F,) 1 / |c - b|^2
    degenerate: Tensor  # (F,) bool: searched as three edges, not by the region test

    @staticmethod
    def build(vertices: Tensor, faces: Tensor) -> _Triangles:
        """From (V, 3) vertices and (F, 3) int64 faces (same device)."""
        a, b, c = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
        ab, ac, bc = b - a, c - a, c - b
        n = torch.cross(ab, ac, dim=1)
        nn = (n * n).sum(1)
        ab2, ac2, bc2 = (ab * ab).sum(1), (ac * ac).sum(1), (bc * bc).sum(1)
        longest2 = torch.maximum(torch.maximum(ab2, ac2), bc2)
        # |n| = twice the area = longest edge x height: degenerate when the height is below
        # tol x the longest edge (a needle, a collapsed edge or a point)
        tol = torch.finfo(vertices.dtype).eps ** 0.5
        degenerate = nn <= (tol * longest2) ** 2
        inv_nn = torch.where(degenerate, 0.0, _reciprocal(nn))[:, None]
        return _Triangles(
            a=a.T.contiguous(), ab=ab.T.contiguous(), ac=ac.T.contiguous(),
            ac_n=(torch.cross(ac, n, dim=1) * inv_nn).T.contiguous(),
            n_ab=(torch.cross(n, ab, dim=1) * inv_nn).T.contiguous(),
            ab2=ab2, abac=(ab * ac).sum(1), ac2=ac2, inv_ab2=_reciprocal(ab2),
            inv_ac2=_reciprocal(ac2), inv_bc2=_reciprocal(bc2), degenerate=degenerate)

    def __len__(self) -> int:
        return self.ab2.shape[0]

    def take(self, index: Tensor) -> _Triangles:
        """The faces ``index`` (a 1-D int64 tensor) as their own set."""
        return _Triangles(**{k: getattr(self, k)[..., index] for k in self.__dataclass_fields__})

    def to(self, device: torch.device | str) -> _Triangles:
        return _Triangles(**{k: getattr(self, k).to(device) for k in self.__dataclass_fields__})


def _offsets(points: Tensor, tri: _Triangles, sl: slice) -> list[Tensor]:
    """Three (P, Fc) components of ``p - a`` for (P, 3) points and the faces ``sl``."""
    return [points[:, k, None] - tri.a[k, None, sl] for k in range(3)]


def _dot(u: list[Tensor], w: Tensor) -> Tensor:
    """(P, Fc) dot products of three (P, Fc) components ``u`` with (3, Fc) per-face ``w``."""
    out = u[0] * w[0]
    out += u[1] * w[1]
    out += u[2] * w[2]
    return out


def _ratio(num: Tensor, inv: Tensor) -> Tensor:
    """``num x inv`` clamped to [0, 1]."""
    return (num * inv).clamp_(0, 1)


def _squared(ap: list[Tensor], tri: _Triangles, sl: slice, v: Tensor, w: Tensor) -> Tensor:
    """(P, Fc) squared distances |p - (a + v ab + w ac)|^2, component by component (no
    cancellation between large terms)."""
    out = None
    for k in range(3):
        r = ap[k] - v * tri.ab[k, sl]
        r -= w * tri.ac[k, sl]
        r *= r
        out = r if out is None else out.add_(r)
    return out


def _triangle_weights(points: Tensor, tri: _Triangles,
                      sl: slice = slice(None)) -> tuple[Tensor, Tensor, Tensor]:
    """Region-based closest points of (P, 3) points on the faces ``sl``: (P, Fc) barycentric
    weights ``v`` of b and ``w`` of c (the closest point is ``a + v (b - a) + w (c - a)``) and
    (P, Fc) squared distances. Exact for non-degenerate triangles."""
    ap = _offsets(points, tri, sl)
    ab2, abac, ac2 = tri.ab2[sl], tri.abac[sl], tri.ac2[sl]
    d1, d2 = _dot(ap, tri.ab[:, sl]), _dot(ap, tri.ac[:, sl])  # ab . ap, ac . ap
    d3, d4 = d1 - ab2, d2 - abac  # ab . bp, ac . bp
    d5, d6 = d1 - abac, d2 - ac2  # ab . cp, ac . cp
    # the projection's barycentric weights: vb = n . (ap x ac) / |n|^2, vc = n . (ab x ap) / ..
    vb, vc = _dot(ap, tri.ac_n[:, sl]), _dot(ap, tri.n_ab[:, sl])
    va = 1 - vb - vc
    # regions, in order of precedence: vertex a, vertex b, edge ab, vertex c, edge ac, edge bc,
    # face; the closest point's weights in each
    in_a = (d1 <= 0) & (d2 <= 0)
    in_b = (d3 >= 0) & (d4 <= d3)
    in_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    in_c = (d6 >= 0) & (d5 <= d6)
    in_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    in_bc = (va <= 0) & (d4 >= d3) & (d5 >= d6)
    w_bc = _ratio(d4 - d3, tri.inv_bc2[sl])  # (p - b) . (c - b) / |c - b|^2
    del d3, d4, d5, d6, va
    v = torch.where(in_bc, 1 - w_bc, vb.clamp_(0, 1))
    v = torch.where(in_c | in_ac, 0.0, v)
    v = torch.where(in_ab, _ratio(d1, tri.inv_ab2[sl]), v)
    v = torch.where(in_b, 1.0, v)
    v = torch.where(in_a, 0.0, v)
    w = torch.where(in_bc, w_bc, vc.clamp_(0, 1))
    del vb, vc, w_bc, in_bc
    w = torch.where(in_ac, _ratio(d2, tri.inv_ac2[sl]), w)
    w = torch.where(in_c, 1.0, w)
    w = torch.where(in_a | in_b | in_ab, 0.0, w)
    del d1, d2, in_a, in_b, in_ab, in_c, in_ac
    return v, w, _squared(ap, tri, sl, v, w)


def _edge_weights(points: Tensor, tri: _Triangles,
                  sl: slice = slice(None)) -> tuple[Tensor, Tensor, Tensor]:
    """As :func:`_triangle_weights`, searching only the three edges of each face (exact for a
    degenerate triangle, which is the union of its edges)."""
    ap = _offsets(points, tri, sl)
    d1, d2 = _dot(ap, tri.ab[:, sl]), _dot(ap, tri.ac[:, sl])
    t_ab, t_ac = _ratio(d1, tri.inv_ab2[sl]), _ratio(d2, tri.inv_ac2[sl])
    # on bc: (p - b) . (c - b) = (ac . ap - ab . ap) - (ab . ac - |ab|^2)
    t_bc = _ratio((d2 - d1) - (tri.abac[sl] - tri.ab2[sl]), tri.inv_bc2[sl])
    zero = torch.zeros_like(d1)
    v, w = t_ab, zero
    sq = _squared(ap, tri, sl, v, w)
    for cv, cw in ((zero, t_ac), (1 - t_bc, t_bc)):
        csq = _squared(ap, tri, sl, cv, cw)
        nearer = csq < sq
        v, w, sq = torch.where(nearer, cv, v), torch.where(nearer, cw, w), torch.minimum(csq, sq)
    return v, w, sq


def default_chunks(device: torch.device | str) -> tuple[int, int]:
    """(point_chunk, face_chunk) for a search on ``device``: small cache-sized chunks on the
    CPU, large ones elsewhere (fewer kernel launches), about 2^17 and 2^23 pairs."""
    return (256, 512) if torch.device(device).type == "cpu" else (2048, 4096)


def _check_chunk(name: str, value: int) -> int:
    if int(value) != value or int(value) < 1:
        raise ValueError(f"{name} must be a positive integer, got {value}")
    return int(value)


class _Passes:
    """A mesh's faces split for the search: the regular ones (region test) and the degenerate
    ones (three edges), each with its original face indices (None for all faces, in order)."""

    def __init__(self, tri: _Triangles):
        degenerate = torch.nonzero(tri.degenerate).reshape(-1)
        if not len(degenerate):
            self.passes = [(tri, _triangle_weights, None)]
        else:
            regular = torch.nonzero(~tri.degenerate).reshape(-1)
            self.passes = [(tri.take(regular), _triangle_weights, regular),
                           (tri.take(degenerate), _edge_weights, degenerate)]
        self.tri = tri

    def to(self, device: torch.device | str) -> _Passes:
        return _Passes(self.tri.to(device))


def _search(points: Tensor, mesh: _Passes, point_chunk: int,
            face_chunk: int) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Nearest triangle of each of (M, 3) points (the mesh's dtype and device): (M, 3) closest
    points, (M,) int64 face indices, (M, 3) barycentric weights of the face's corners there and
    (M,) squared distances (m^2). Ties go to the lowest face index (regular faces first)."""
    point_chunk = _check_chunk("point_chunk", point_chunk)
    face_chunk = _check_chunk("face_chunk", face_chunk)
    tri = mesh.tri
    out_face, out_v, out_w, out_sq = [], [], [], []
    with torch.no_grad():
        for p0 in range(0, len(points), point_chunk):
            p = points[p0:p0 + point_chunk]
            best_sq = torch.full((len(p),), torch.inf, dtype=p.dtype, device=p.device)
            best_face = torch.zeros(len(p), dtype=torch.int64, device=p.device)
            best_v, best_w = torch.zeros_like(best_sq), torch.zeros_like(best_sq)
            for subset, weights, index in mesh.passes:
                for f0 in range(0, len(subset), face_chunk):
                    v, w, sq = weights(p, subset, slice(f0, f0 + face_chunk))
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
        closest = (tri.a[:, face] + v * tri.ab[:, face] + w * tri.ac[:, face]).T
        weights = torch.stack([1 - v - w, v, w], dim=1)
        return closest.contiguous(), face, weights, torch.cat(out_sq)


def closest_points_on_triangles(points: Tensor, a: Tensor, b: Tensor,
                                c: Tensor) -> tuple[Tensor, Tensor]:
    """Closest point of each of (M, 3) points on each of T triangles with corners (T, 3)
    ``a``, ``b``, ``c`` (metres), densely: (M, T, 3) closest points and (M, T) squared
    distances (m^2), in the promoted dtype on the points' device. Memory is O(M x T); for the
    nearest point on a whole mesh use :func:`closest_point_search`. Degenerate triangles are
    searched as their three edges (no NaN)."""
    dtype = torch.promote_types(points.dtype, a.dtype)
    p = points.to(dtype).reshape(-1, 3)
    a, b, c = (x.to(dtype=dtype, device=p.device).reshape(-1, 3) for x in (a, b, c))
    tri = _Triangles.build(torch.cat([a, b, c]),
                           torch.arange(3 * len(a), device=p.device).reshape(3, -1).T)
    with torch.no_grad():
        v, w, sq = _triangle_weights(p, tri)
        if bool(tri.degenerate.any()):
            ev, ew, esq = _edge_weights(p, tri)
            degenerate = tri.degenerate[None]
            v, w = torch.where(degenerate, ev, v), torch.where(degenerate, ew, w)
            sq = torch.where(degenerate, esq, sq)
        closest = a + v[..., None] * (b - a) + w[..., None] * (c - a)
    return closest, sq


def closest_point_search(points: Tensor, vertices: Tensor, faces: Tensor,
                         point_chunk: int | None = None,
                         face_chunk: int | None = None) -> tuple[Tensor, Tensor]:
    """Nearest point of a triangle mesh to each of (M, 3) points (metres), by brute force over
    all (F, 3) faces of (V, 3) ``vertices`` in chunks of ``point_chunk x face_chunk`` pairs
    (defaults: :func:`default_chunks` of the points' device). Peak memory is about
    18 x point_chunk x face_chunk values of the points' dtype, on the points' device, whatever
    M and F. Returns (M, 3) closest points (the points' dtype) and (M,) int64 indices of their
    faces; ties go to the lowest face index, so the result does not depend on the chunk
    sizes."""
    p = points.reshape(-1, 3)
    default = default_chunks(p.device)
    v = torch.as_tensor(vertices).to(dtype=p.dtype, device=p.device)
    f = torch.as_tensor(faces).to(dtype=torch.int64, device=p.device)
    closest, face, _, _ = _search(p, _Passes(_Triangles.build(v, f)),
                                  default[0] if point_chunk is None else point_chunk,
                                  default[1] if face_chunk is None else face_chunk)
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
        point_chunk, face_chunk: the search's chunk sizes (see :func:`closest_point_search`;
            by default :func:`default_chunks` of the device the search runs on).

    Attributes ``vertices`` (V, 3), ``faces`` (F, 3) int64 and ``vertex_normals`` (V, 3)
    (angle-weighted, unit) are tensors on :attr:`device`.
    """

    def __init__(self, vertices: np.ndarray | Tensor, faces: np.ndarray | Tensor,
                 device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32,
                 point_chunk: int | None = None, face_chunk: int | None = None):
        if not dtype.is_floating_point:
            raise ValueError(f"dtype must be floating point, got {dtype}")
        v = _tensor(vertices).to(dtype=dtype, device=device)
        f = _tensor(faces).to(dtype=torch.int64, device=device)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or not len(f):
            raise ValueError(f"need (V, 3) vertices and (F, 3) faces, got {tuple(v.shape)}, "
                             f"{tuple(f.shape)}")
        if int(f.min()) < 0 or int(f.max()) >= len(v):
            raise ValueError(f"faces index vertices outside [0, {len(v)})")
        self.vertices, self.faces = v.contiguous(), f.contiguous()
        self.point_chunk = None if point_chunk is None else _check_chunk("point_chunk",
                                                                          point_chunk)
        self.face_chunk = None if face_chunk is None else _check_chunk("face_chunk", face_chunk)
        self.vertex_normals = angle_weighted_vertex_normals(self.vertices, self.faces)
        self._mesh = _Passes(_Triangles.build(self.vertices, self.faces))
        #: |x - c| below this (metres) counts as on the surface, where the direction is the
        #: interpolated normal (MeshDistance's 1e-9 m in float64; float32 rounds c coarser)
        self.surface_tolerance = 1e-9 if dtype == torch.float64 else 1e-6

    @property
    def device(self) -> torch.device:
        """Where the mesh's tensors live and the search runs."""
        return self.vertices.device

    def to(self, device: torch.device | str) -> TorchMeshDistance:
        """A copy with the mesh's tensors on ``device`` (``self`` is left as it is)."""
        out = copy.copy(self)
        out.vertices, out.faces = self.vertices.to(device), self.faces.to(device)
        out.vertex_normals = self.vertex_normals.to(device)
        out._mesh = self._mesh.to(device)
        return out

    def closest(self, points: Tensor) -> tuple[Tensor, Tensor]:
        """(M, 3) points (metres) -> (M, 3) closest surface points and (M, 3) unit directions
        ``n`` (the distance's gradient: from the surface towards the point outside, away from
        it inside), in the mesh's dtype on the points' device (the search runs on the mesh's
        device: points elsewhere are copied there and back). Not differentiable."""
        with torch.no_grad():
            p = _tensor(points).reshape(-1, 3).to(dtype=self.vertices.dtype,
                                                  device=self.device)
            default = default_chunks(self.device)
            c, face, weights, _ = _search(
                p, self._mesh, default[0] if self.point_chunk is None else self.point_chunk,
                default[1] if self.face_chunk is None else self.face_chunk)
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


def _tensor(x: np.ndarray | Tensor) -> Tensor:
    return x.detach() if isinstance(x, Tensor) else torch.as_tensor(np.asarray(x))
