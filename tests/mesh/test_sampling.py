"""Area-weighted surface sampling against loop references of the documented draws."""

import numpy as np
import pytest
import torch

from scanimate.mesh.normals import face_areas, face_areas_torch
from scanimate.mesh.sampling import sample_faces_torch, sample_surface, sample_surface_torch
from tests.mesh.shapes import cube, open_square, tetrahedron

# one face of area 0.5 and one of area 4.5 in the plane z = 0
TWO = (np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0],
                 [2.0, 0.0, 0.0], [5.0, 0.0, 0.0], [2.0, 3.0, 0.0]]),
       np.array([[0, 1, 2], [3, 4, 5]]))


def _barycentric(p, a, b, c):
    """Barycentric coordinates of p in the triangle (a, b, c), by least squares."""
    m = np.stack([b - a, c - a], axis=1)
    u, w = np.linalg.lstsq(m, p - a, rcond=None)[0]
    return np.array([1 - u - w, u, w])


def test_numpy_samples_match_a_loop_over_the_draws():
    v, f = tetrahedron()
    points, face = sample_surface(v, f, 200, seed=4)
    assert points.shape == (200, 3) and points.dtype == np.float64 and face.dtype == np.int64
    areas = face_areas(v, f)
    rng = np.random.default_rng(4)
    ref_face = rng.choice(len(f), size=200, p=areas / areas.sum())
    u, w = rng.random(200), rng.random(200)
    for i in range(200):
        s = np.sqrt(u[i])
        a, b, c = v[f[ref_face[i]]]
        ref = (1 - s) * a + s * (1 - w[i]) * b + s * w[i] * c
        assert face[i] == ref_face[i]
        np.testing.assert_allclose(points[i], ref, atol=1e-15)
    again, _ = sample_surface(v, f, 200, seed=4)
    assert np.array_equal(points, again)


def test_torch_draws_match_a_loop_over_the_draws():
    v, f = cube()
    tv, tf = torch.as_tensor(v, dtype=torch.float32), torch.as_tensor(f)
    areas = face_areas_torch(tv, tf)
    points, face = sample_surface_torch(tv, tf, areas, 300, torch.Generator().manual_seed(2))
    g = torch.Generator().manual_seed(2)
    ref_face = torch.multinomial(areas, 300, replacement=True, generator=g)
    u = torch.rand(300, 2, generator=g)
    assert torch.equal(face, ref_face) and points.dtype == torch.float32
    _, bary = sample_faces_torch(areas, 300, torch.Generator().manual_seed(2))
    for i in range(300):
        a, b = u[i].tolist()
        if a + b > 1:
            a, b = 1 - a, 1 - b
        assert bary[i].tolist() == pytest.approx([1 - a - b, a, b], abs=1e-7)
        x0, x1, x2 = tv[tf[ref_face[i]]]
        torch.testing.assert_close(points[i], x0 + a * (x1 - x0) + b * (x2 - x0), atol=1e-6,
                                   rtol=0)


def test_same_generator_state_same_points_and_it_advances():
    v, f = open_square()
    tv, tf = torch.as_tensor(v), torch.as_tensor(f)
    areas = face_areas_torch(tv, tf)
    g1, g2 = torch.Generator().manual_seed(9), torch.Generator().manual_seed(9)
    first, _ = sample_surface_torch(tv, tf, areas, 50, g1)
    again, _ = sample_surface_torch(tv, tf, areas, 50, g2)
    assert torch.equal(first, again)
    second, _ = sample_surface_torch(tv, tf, areas, 50, g1)
    assert not torch.equal(first, second)


@pytest.mark.parametrize("form", ["numpy", "torch"])
def test_points_lie_in_their_face_in_proportion_to_area(form):
    v, f = TWO
    n = 20000
    if form == "numpy":
        points, face = sample_surface(v, f, n, seed=0)
    else:
        tv, tf = torch.as_tensor(v), torch.as_tensor(f)
        points, face = sample_surface_torch(tv, tf, face_areas_torch(tv, tf), n,
                                            torch.Generator().manual_seed(0))
        points, face = points.numpy(), face.numpy()
    assert abs((face == 1).mean() - 0.9) < 0.01  # area 4.5 of 5
    for i in range(0, n, 97):
        bary = _barycentric(points[i], *v[f[face[i]]])
        assert (bary > -1e-12).all() and bary.sum() == pytest.approx(1.0)
    # uniform inside a face: the mean of many samples is the centroid
    big = points[face == 1]
    np.testing.assert_allclose(big.mean(0), v[f[1]].mean(0), atol=0.03)


def test_barycentric_weights_are_inside_and_sum_to_one():
    face, bary = sample_faces_torch(torch.tensor([1.0, 0.0, 3.0]), 1000,
                                    torch.Generator().manual_seed(1))
    assert face.dtype == torch.int64 and bary.shape == (1000, 3)
    assert (face != 1).all()  # zero weight, never drawn
    assert (bary >= 0).all() and torch.allclose(bary.sum(1), torch.ones(1000))


def test_zero_area_raises():
    v = np.zeros((3, 3))
    with pytest.raises(ValueError, match="zero area"):
        sample_surface(v, np.array([[0, 1, 2]]), 10, seed=0)
