import igl
import numpy as np
import pytest
import torch
import trimesh

from scanimate.mesh.distance import MeshDistance, barycentric, closest_points


def torus_mesh() -> trimesh.Trimesh:
    return trimesh.creation.torus(major_radius=0.5, minor_radius=0.15, major_sections=48,
                                  minor_sections=24)


def test_matches_libigl_pseudonormal_distance():
    mesh = torus_mesh()
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64)
    rng = np.random.default_rng(0)
    near = v[rng.integers(0, len(v), 3000)] + 0.03 * rng.standard_normal((3000, 3))
    far = rng.uniform(-0.9, 0.9, (2000, 3))
    points = np.concatenate([near, far, v[:50]])
    expected, *_ = igl.signed_distance(points, v, f,
                                       sign_type=igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL)
    got = MeshDistance(v, f)(torch.as_tensor(points)).numpy()
    np.testing.assert_allclose(got, expected, atol=1e-12)
    # inside the tube is negative, the hole and far away positive
    assert (got[expected < -1e-3] < 0).all()
    assert MeshDistance(v, f)(torch.tensor([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0]])).tolist() == \
        pytest.approx([-0.15, 0.35], abs=2e-3)


def test_gradient_is_the_unit_direction_and_matches_finite_differences():
    mesh = torus_mesh()
    dist = MeshDistance(mesh.vertices, mesh.faces)
    rng = np.random.default_rng(1)
    x = torch.as_tensor(rng.uniform(-0.8, 0.8, (200, 3))).requires_grad_(True)
    (grad,) = torch.autograd.grad(dist(x).sum(), x)
    np.testing.assert_allclose(grad.norm(dim=1).numpy(), 1.0, atol=1e-9)
    eps = 1e-6
    for axis in range(3):
        step = torch.zeros(3, dtype=torch.float64)
        step[axis] = eps
        fd = (dist(x.detach() + step) - dist(x.detach() - step)) / (2 * eps)
        np.testing.assert_allclose(fd.numpy(), grad[:, axis].numpy(), atol=1e-4)


def test_on_surface_gradient_is_the_outward_normal():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    dist = MeshDistance(sphere.vertices, sphere.faces)
    x = torch.as_tensor(np.asarray(sphere.vertices[:20])).requires_grad_(True)
    d = dist(x)
    (grad,) = torch.autograd.grad(d.sum(), x)
    assert d.abs().max() < 1e-12
    expected = x.detach() / x.detach().norm(dim=1, keepdim=True)
    np.testing.assert_allclose(grad.numpy(), expected.numpy(), atol=1e-2)


def test_shapes_dtype_and_device_follow_the_input():
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    dist = MeshDistance(torch.as_tensor(sphere.vertices), torch.as_tensor(sphere.faces))
    out = dist(torch.zeros(2, 5, 3, dtype=torch.float32))
    assert out.shape == (2, 5) and out.dtype == torch.float32
    assert out.max() < -0.95
    assert dist(torch.zeros(0, 3)).shape == (0,)


def test_barycentric_recovers_the_weights():
    rng = np.random.default_rng(2)
    tri = rng.standard_normal((100, 3, 3))
    w = rng.dirichlet(np.ones(3), 100)
    p = (w[..., None] * tri).sum(1)
    np.testing.assert_allclose(barycentric(p, tri), w, atol=1e-8)


def test_rejects_bad_meshes():
    with pytest.raises(ValueError, match="faces"):
        MeshDistance(np.zeros((3, 3)), np.zeros((0, 3), dtype=int))
    with pytest.raises(ValueError):
        MeshDistance(np.zeros((3, 2)), np.array([[0, 1, 2]]))


def test_closest_points_contract_on_a_sphere():
    """Unsigned distances in the inputs' units, the face each closest point lies on, the points
    themselves; the same as libigl's one-off query."""
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    rng = np.random.default_rng(3)
    directions = rng.standard_normal((500, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = rng.uniform(0.05, 0.6, 500)
    points = directions * radii[:, None]
    dist, face, closest = closest_points(points, v, f)
    assert dist.shape == (500,) and face.shape == (500,) and closest.shape == (500, 3)
    assert dist.dtype == np.float64 and face.dtype == np.int64 and closest.dtype == np.float64
    # inside and outside alike, about |r - 0.3| (the facets lie within 1 mm of the sphere)
    np.testing.assert_allclose(dist, np.abs(radii - 0.3), atol=1e-3)
    np.testing.assert_allclose(np.linalg.norm(points - closest, axis=1), dist, atol=1e-12)
    bary = barycentric(closest, v[f[face]])
    assert (bary > -1e-9).all()  # each closest point is on the face it names
    sq, ref_face, _ = igl.point_mesh_squared_distance(points, v, f)
    np.testing.assert_allclose(dist, np.sqrt(sq), atol=1e-12)
    assert (face == ref_face).mean() > 0.99  # ties on shared edges may name either face
    empty = closest_points(np.zeros((0, 3)), v, f)
    assert [a.shape for a in empty] == [(0,), (0,), (0, 3)]


def test_closest_points_rejects_bad_input():
    v, f = np.eye(3), np.array([[0, 1, 2]])
    with pytest.raises(ValueError, match="points must be"):
        closest_points(np.zeros((4, 2)), v, f)
    with pytest.raises(ValueError, match="out of range"):
        closest_points(np.zeros((4, 3)), v, np.array([[0, 1, 3]]))
    with pytest.raises(ValueError, match="faces"):
        closest_points(np.zeros((4, 3)), v, np.zeros((0, 3), dtype=int))


def test_importing_the_module_does_not_import_torch():
    import subprocess
    import sys

    code = ("import sys, scanimate.mesh.distance, scanimate.eval.metrics; "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"
