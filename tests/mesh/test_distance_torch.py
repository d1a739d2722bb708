"""TorchMeshDistance against MeshDistance (libigl), and its brute-force search on its own."""

import igl
import numpy as np
import pytest
import torch
import trimesh

from scanimate.mesh.distance import MeshDistance
from scanimate.mesh.distance_torch import (
    TorchMeshDistance,
    angle_weighted_vertex_normals,
    closest_point_search,
    closest_points_on_triangles,
    default_chunks,
)


def rotation(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def meshes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Closed, outward-oriented meshes (metres): a sphere, a tilted box with unequal sides and
    a torus (not convex, with a hole)."""
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    box = trimesh.creation.box(extents=(0.4, 0.25, 0.15))
    torus = trimesh.creation.torus(major_radius=0.3, minor_radius=0.1, major_sections=24,
                                   minor_sections=12)
    out = {"sphere": (sphere.vertices, sphere.faces),
           "box": (box.vertices @ rotation(0).T + [0.05, -0.02, 0.1], box.faces),
           "torus": (torus.vertices @ rotation(1).T, torus.faces)}
    return {k: (np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64))
            for k, (v, f) in out.items()}


def queries(v: np.ndarray, f: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Points around the mesh, rounded to float32: uniform in and around its box, within 1 mm
    of the surface, on its vertices and on its edges' midpoints. Also returns a mask of the
    near, on-vertex and on-edge ones."""
    rng = np.random.default_rng(seed)
    lo, hi = v.min(0), v.max(0)
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    box = centre + half * rng.uniform(-1.3, 1.3, (1500, 3))
    far = centre + 2.0 * half.max() * rng.standard_normal((100, 3))
    mesh = trimesh.Trimesh(v, f, process=False)
    on, face = trimesh.sample.sample_surface(mesh, 1000, seed=seed)
    near = on + rng.uniform(-1e-3, 1e-3, (len(on), 1)) * mesh.face_normals[face]
    edges = mesh.edges_unique
    mid = (v[edges[:, 0]] + v[edges[:, 1]]) / 2
    points = np.concatenate([box, far, near, v, mid[:300]])
    close = np.zeros(len(points), dtype=bool)
    close[len(box) + len(far):] = True
    return points.astype(np.float32).astype(np.float64), close


def libigl_reference(name: str, seed: int):
    """A test mesh, query points (and which lie near the surface), MeshDistance on it and its
    answers (closest points, directions, signed distances)."""
    v, f = meshes()[name]
    x, close = queries(v, f, seed=seed)
    ref = MeshDistance(v, f)
    c_ref, n_ref = ref.closest(x)
    return v, f, x, close, ref, (c_ref, n_ref, ref(torch.as_tensor(x)).numpy())


@pytest.mark.parametrize("name", ["sphere", "box", "torus"])
def test_float64_search_has_the_semantics_of_mesh_distance(name):
    v, f, x, _, ref, (c_ref, n_ref, d_ref) = libigl_reference(name, seed=10)
    dist = TorchMeshDistance(v, f, dtype=torch.float64)
    c, n = dist.closest(torch.as_tensor(x))
    d = dist(torch.as_tensor(x)).numpy()
    assert (d_ref < -1e-3).sum() > 100 and (d_ref > 1e-3).sum() > 1000
    np.testing.assert_allclose(d, d_ref, atol=1e-12)
    # within rounding of the surface several faces are as near: the nearest point may move,
    # by less than the distance
    assert (np.linalg.norm(c.numpy() - c_ref, axis=1) <= 1e-12 + 0.2 * np.abs(d_ref)).all()
    away = np.abs(d_ref) > 1e-4
    np.testing.assert_allclose(n.numpy()[away], n_ref[away], atol=1e-9)
    assert ((n.numpy() * n_ref).sum(1) > 0.99).all()
    np.testing.assert_allclose(dist.vertex_normals.numpy(), ref.vertex_normals, atol=1e-12)


@pytest.mark.parametrize("name", ["sphere", "box", "torus"])
def test_float32_matches_mesh_distance(name):
    v, f, x, close, ref, (c_ref, n_ref, d_ref) = libigl_reference(name, seed=20)
    dist = TorchMeshDistance(v, f)
    assert dist.vertices.dtype == torch.float32
    c, n = (t.double().numpy() for t in dist.closest(torch.as_tensor(x, dtype=torch.float32)))
    d = dist(torch.as_tensor(x, dtype=torch.float32)).double().numpy()

    np.testing.assert_allclose(d, d_ref, atol=1e-5)
    # far from the surface the nearest point is ill-conditioned (others lie within float32's
    # rounding of the same distance): where it moved, it must be on the mesh and as near
    moved = np.linalg.norm(c - c_ref, axis=1) > 1e-5
    assert moved.mean() < 0.01 and not moved[close & (np.abs(d_ref) < 2e-3)].any()
    np.testing.assert_allclose(np.linalg.norm(x - c, axis=1)[moved], np.abs(d_ref[moved]),
                               atol=1e-6)
    assert np.abs(ref(torch.as_tensor(c[moved])).numpy()).max(initial=0) < 1e-6
    np.testing.assert_allclose(c[~moved], c_ref[~moved], atol=1e-5)
    away = ~moved & (np.abs(d_ref) > 1e-4)
    assert away.sum() > 1000
    np.testing.assert_allclose(n[away], n_ref[away], atol=2e-3)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(dist.vertex_normals.numpy(), ref.vertex_normals, atol=1e-6)


def test_angle_weighted_normals_match_libigl_on_an_irregular_mesh():
    rng = np.random.default_rng(3)
    sphere = trimesh.creation.icosphere(subdivisions=2)
    v = sphere.vertices * rng.uniform(0.8, 1.2, (len(sphere.vertices), 1))
    f = np.asarray(sphere.faces, dtype=np.int64)
    expected = igl.per_vertex_normals(v, f, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE)
    got = angle_weighted_vertex_normals(torch.as_tensor(v), torch.as_tensor(f)).numpy()
    np.testing.assert_allclose(got, expected, atol=1e-12)
    area_weighted = igl.per_vertex_normals(v, f, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA)
    assert np.abs(area_weighted - expected).max() > 1e-3  # the weighting is told apart


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_gradient_is_the_returned_direction_and_the_distance_slope(dtype):
    v, f = meshes()["torus"]
    dist = TorchMeshDistance(v, f, dtype=dtype)
    rng = np.random.default_rng(4)
    x = torch.as_tensor(rng.uniform(-0.45, 0.45, (2, 100, 3)), dtype=dtype)
    x.requires_grad_(True)
    d, n = dist.value_and_direction(x)
    assert d.shape == (2, 100) and n.shape == (2, 100, 3) and d.dtype == dtype
    (grad,) = torch.autograd.grad(d.sum(), x)
    torch.testing.assert_close(grad, n, rtol=0, atol=1e-7)
    torch.testing.assert_close(dist(x), d)
    # the direction is the distance's derivative (away from the surface and the medial axis)
    x64 = x.detach().double()
    keep = (d.detach().abs() > 5e-3).reshape(-1)
    eps = 1e-4
    dist64 = TorchMeshDistance(v, f, dtype=torch.float64)
    for axis in range(3):
        step = torch.zeros(3, dtype=torch.float64)
        step[axis] = eps
        fd = (dist64(x64 + step) - dist64(x64 - step)) / (2 * eps)
        slope = fd.reshape(-1)[keep]
        along = n.detach().double().reshape(-1, 3)[keep, axis]
        assert (slope - along).abs().quantile(0.95) < 1e-3


def test_on_surface_direction_is_the_outward_normal_and_dtype_follows_the_points():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    dist = TorchMeshDistance(torch.as_tensor(sphere.vertices), torch.as_tensor(sphere.faces))
    x = torch.as_tensor(np.asarray(sphere.vertices[:40]), dtype=torch.float32)
    d, n = dist.value_and_direction(x)
    assert d.abs().max() < 1e-6
    torch.testing.assert_close(n, x / x.norm(dim=1, keepdim=True), rtol=0, atol=1e-2)
    out = dist(torch.zeros(2, 5, 3, dtype=torch.float64))
    assert out.shape == (2, 5) and out.dtype == torch.float64 and out.max() < -0.29
    assert dist(torch.zeros(0, 3)).shape == (0,)
    c, n = dist.closest(torch.zeros(0, 3))
    assert c.shape == n.shape == (0, 3)


def test_chunk_sizes_do_not_change_the_result():
    v, f = meshes()["torus"]
    v = np.concatenate([v, (v[f[0, 0]] + v[f[0, 1]])[None] / 2])
    f = np.concatenate([f, [[f[0, 0], f[0, 1], len(v) - 1], [5, 5, 5]]])  # 2 degenerate faces
    x = torch.as_tensor(queries(v, f[:-2], seed=5)[0][::12], dtype=torch.float32)
    vt, ft = torch.as_tensor(v, dtype=torch.float32), torch.as_tensor(f)
    assert len(x) % 13 and len(f) % 97 and len(f) % 64
    c0, face0 = closest_point_search(x, vt, ft)
    assert c0.shape == (len(x), 3) and face0.dtype == torch.int64
    for point_chunk, face_chunk in [(13, 97), (64, 64), (100, 1000), (len(x), len(f)),
                                    (5000, 3)]:
        c, face = closest_point_search(x, vt, ft, point_chunk, face_chunk)
        assert torch.equal(c, c0) and torch.equal(face, face0)
    d0 = TorchMeshDistance(v, f)(x)
    assert torch.equal(TorchMeshDistance(v, f, point_chunk=7, face_chunk=33)(x), d0)
    # the face found holds the closest point, and it is the nearest of all faces
    _, sq = closest_points_on_triangles(x, vt[ft[:, 0]], vt[ft[:, 1]], vt[ft[:, 2]])
    torch.testing.assert_close(((x - c0) ** 2).sum(1), sq.min(1).values, rtol=1e-5, atol=1e-9)
    torch.testing.assert_close(sq[torch.arange(len(x)), face0], sq.min(1).values)
    with pytest.raises(ValueError, match="face_chunk"):
        closest_point_search(x, vt, ft, 8, 0)
    assert default_chunks("cpu")[0] * default_chunks("cpu")[1] <= 2**20


def segment_reference(p: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> np.ndarray:
    """(M,) squared distances of (M, 3) points to the segment s0 s1 (float64)."""
    e = s1 - s0
    length2 = e @ e
    t = np.clip((p - s0) @ e / length2, 0, 1) if length2 > 0 else np.zeros(len(p))
    return (((s0 + t[:, None] * e) - p) ** 2).sum(1)


def degenerate_triangles() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    a, b = np.array([0.1, 0.2, 0.0]), np.array([0.5, -0.1, 0.3])
    up = np.cross(b - a, [0.0, 0.0, 1.0])
    up /= np.linalg.norm(up)
    return [(a, b, a + 2.5 * (b - a)),  # collinear, c beyond b
            (a, a + 0.4 * (b - a), b),  # collinear, c between
            (a, a, b),  # an edge collapsed
            (b, b, b),  # a point
            ((a + b) / 2 + 1e-9 * up + 0.2, a + 0.2, b + 0.2)]  # a needle 1e-9 m high,
    # apex first (its long edge is bc), away from the others


def test_degenerate_triangles_are_searched_as_their_edges():
    tris = degenerate_triangles()
    rng = np.random.default_rng(6)
    p = np.concatenate([rng.uniform(-1, 1, (300, 3)),
                        tris[-1][0] + 0.01 * rng.standard_normal((100, 3))])
    expected = np.stack([np.minimum.reduce([segment_reference(p, ta, tb),
                                            segment_reference(p, tb, tc),
                                            segment_reference(p, ta, tc)])
                         for ta, tb, tc in tris], 1)
    corners = [torch.as_tensor(np.stack([t[k] for t in tris])) for k in range(3)]
    closest, sq = closest_points_on_triangles(torch.as_tensor(p), *corners)
    assert torch.isfinite(closest).all() and torch.isfinite(sq).all()
    np.testing.assert_allclose(sq.numpy(), expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(((closest.numpy() - p[:, None]) ** 2).sum(-1), expected,
                               rtol=0, atol=1e-15)
    # in a mesh, with regular faces around (a tetrahedron), in chunks of two faces
    tet = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) - 0.3
    tet_f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    v = np.concatenate([tet] + [np.stack(t) for t in tris])
    f = np.concatenate([tet_f, 4 + np.arange(3 * len(tris)).reshape(-1, 3)])
    found, face = closest_point_search(torch.as_tensor(p), torch.as_tensor(v),
                                       torch.as_tensor(f), point_chunk=64, face_chunk=2)
    regular, *_ = igl.point_mesh_squared_distance(p, tet, tet_f)
    best = np.minimum(expected.min(1), regular)
    np.testing.assert_allclose(((found.numpy() - p) ** 2).sum(1), best, rtol=0, atol=1e-15)
    assert (face.numpy()[expected.min(1) < regular - 1e-9] >= 4).all()


def test_degenerate_faces_in_a_mesh_give_no_nan():
    v, f = meshes()["sphere"]
    i, j = f[0, 0], f[0, 1]
    extra_v = np.concatenate([v, (v[i] + v[j])[None] / 2])
    extra_f = np.concatenate([f, [[i, j, len(v)], [7, 7, 7], [j, j, i]]])
    dist = TorchMeshDistance(extra_v, extra_f)
    rng = np.random.default_rng(7)
    near_edge = (v[i] + v[j]) / 2 + 0.01 * rng.standard_normal((200, 3))
    x = np.concatenate([rng.uniform(-0.4, 0.4, (300, 3)), near_edge, v[[i, j, 7]]])
    xt = torch.as_tensor(x, dtype=torch.float32)
    d, n = dist.value_and_direction(xt)
    c, _ = dist.closest(xt)
    assert torch.isfinite(d).all() and torch.isfinite(n).all() and torch.isfinite(c).all()
    assert torch.isfinite(dist.vertex_normals).all()
    # the degenerate faces lie on the surface, so the distances are the clean mesh's
    d_ref = MeshDistance(v, f)(torch.as_tensor(x)).numpy()
    np.testing.assert_allclose(np.abs(d.numpy()), np.abs(d_ref), atol=1e-5)
    sure = np.abs(d_ref) > 1e-3
    assert (np.sign(d.numpy()[sure]) == np.sign(d_ref[sure])).all()


def voronoi_cases() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The triangle (0,0,0), (1,0,0), (0,1,0) and a point above each of its 7 regions (one
    per vertex, one per edge, the face), with its closest point worked out by hand."""
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    cases = [((-0.5, -0.2, 0.3), (0.0, 0.0, 0.0)),  # vertex a
             ((1.6, -0.3, -0.2), (1.0, 0.0, 0.0)),  # vertex b
             ((-0.1, 1.7, 0.4), (0.0, 1.0, 0.0)),  # vertex c
             ((0.3, -0.8, 0.5), (0.3, 0.0, 0.0)),  # edge ab
             ((-0.6, 0.45, -0.1), (0.0, 0.45, 0.0)),  # edge ac
             ((0.9, 0.7, 0.2), (0.6, 0.4, 0.0)),  # edge bc: (x + y - 1) / 2 off the line
             ((0.2, 0.25, -0.7), (0.2, 0.25, 0.0))]  # face
    points = np.array([p for p, _ in cases])
    return tri, points, np.array([c for _, c in cases])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_closest_point_in_each_voronoi_region(dtype):
    tri, points, expected = voronoi_cases()
    for seed in range(3):  # the same cases moved, turned, scaled and reordered
        turn, scale, shift = rotation(seed + 10), 0.1 * (seed + 1), np.array([0.2, -1.0, 0.5])
        order = np.roll(np.arange(3), seed)
        t = tri[order] @ turn.T * scale + shift
        p, e = points @ turn.T * scale + shift, expected @ turn.T * scale + shift
        tt, pt = torch.as_tensor(t, dtype=dtype), torch.as_tensor(p, dtype=dtype)
        closest, sq = closest_points_on_triangles(pt, tt[:1], tt[1:2], tt[2:])
        tol = 1e-6 if dtype == torch.float32 else 1e-12
        np.testing.assert_allclose(closest[:, 0].numpy(), e, atol=tol)
        np.testing.assert_allclose(sq[:, 0].numpy(), ((p - e) ** 2).sum(1), atol=tol)
        found, face = closest_point_search(pt, tt, torch.tensor([[0, 1, 2]]))
        np.testing.assert_allclose(found.numpy(), e, atol=tol)
        assert (face == 0).all()


def test_closest_points_match_dense_sampling_of_random_triangles():
    rng = np.random.default_rng(8)
    k = 150  # samples per side: spacing 1/150 of an edge
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    weights = np.stack([i[keep], j[keep]], 1) / k  # (S, 2) weights of b and c
    regions = set()
    for _ in range(6):
        t = rng.standard_normal((3, 3))
        t[2] = t[0] + 0.3 * (t[1] - t[0]) + 0.5 * rng.standard_normal(3)  # often obtuse
        samples = t[0] + weights @ (t[1:] - t[0])
        p = t.mean(0) + 1.5 * rng.standard_normal((60, 3))
        closest, sq = closest_points_on_triangles(torch.as_tensor(p), *(
            torch.as_tensor(t[k_:k_ + 1]) for k_ in range(3)))
        c, sq = closest[:, 0].numpy(), sq[:, 0].numpy()
        sampled = ((p[:, None] - samples[None]) ** 2).sum(-1).min(1)
        assert (sq <= sampled + 1e-12).all()
        np.testing.assert_allclose(np.sqrt(sq), np.sqrt(sampled), atol=0.02)
        # the point found lies on the triangle; note which region it is in
        bary = np.linalg.lstsq(np.stack([t[1] - t[0], t[2] - t[0]], 1), (c - t[0]).T,
                               rcond=None)[0].T
        full = np.column_stack([1 - bary.sum(1), bary])
        assert (full > -1e-9).all()
        np.testing.assert_allclose(t[0] + bary @ (t[1:] - t[0]), c, atol=1e-12)
        for w in full:
            regions.add(tuple(bool(x > 1e-9) for x in w))
    assert len(regions) == 7


def test_to_returns_a_copy_with_the_same_results_and_bad_meshes_are_rejected():
    v, f = meshes()["box"]
    dist = TorchMeshDistance(v, f)
    other = dist.to("cpu")
    assert other is not dist and other.device == torch.device("cpu")
    x = torch.rand(50, 3) - 0.5
    assert torch.equal(other(x), dist(x))
    with pytest.raises(ValueError, match="faces"):
        TorchMeshDistance(np.zeros((3, 3)), np.zeros((0, 3), dtype=int))
    with pytest.raises(ValueError):
        TorchMeshDistance(np.zeros((3, 2)), np.array([[0, 1, 2]]))
    with pytest.raises(ValueError, match="outside"):
        TorchMeshDistance(np.zeros((3, 3)), np.array([[0, 1, 3]]))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_cuda_matches_cpu():
    v, f = meshes()["torus"]
    x = torch.as_tensor(queries(v, f, seed=9)[0], dtype=torch.float32)
    cpu = TorchMeshDistance(v, f)
    gpu = cpu.to("cuda")
    d, n = gpu.value_and_direction(x.cuda())
    assert d.device.type == "cuda"
    torch.testing.assert_close(d.cpu(), cpu(x), rtol=0, atol=1e-6)
    c_gpu, _ = gpu.closest(x)  # points on the host: the answer comes back there
    assert c_gpu.device.type == "cpu"
