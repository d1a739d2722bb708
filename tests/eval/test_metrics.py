import numpy as np
import pytest
import trimesh

from scanimate.eval.metrics import (
    chamfer,
    normal_error,
    s2m_distance,
    surface_report,
)
from scanimate.mesh.normals import face_normals
from scanimate.mesh.sampling import sample_surface as sample_points


def sample_surface(v, f, n, seed):
    """Area-weighted points and the unit normals of their faces."""
    points, face = sample_points(v, f, n, seed)
    return points, face_normals(v, f, unit=True)[face]

RADIUS = 0.3  # metres, about a torso


def icosphere(radius: float, subdivisions: int = 5) -> tuple[np.ndarray, np.ndarray]:
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def test_samples_lie_on_the_surface_with_outward_normals():
    v, f = icosphere(RADIUS, 3)
    points, normals = sample_surface(v, f, 5000, seed=0)
    assert points.shape == (5000, 3) and normals.shape == (5000, 3)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    radial = points / np.linalg.norm(points, axis=1, keepdims=True)
    assert (np.einsum("nd,nd->n", normals, radial) > 0.98).all()
    # inscribed polyhedron: inside the sphere, by at most the faceting sagitta
    r = np.linalg.norm(points, axis=1)
    assert r.max() <= RADIUS + 1e-12 and r.min() > 0.98 * RADIUS
    # uniform over area: the mean of a unit-sphere-like sample is near the centre
    assert np.linalg.norm(points.mean(0)) < 0.02 * RADIUS
    again, _ = sample_surface(v, f, 5000, seed=0)
    assert np.array_equal(points, again)


def test_mesh_against_itself_is_zero():
    mesh = trimesh.creation.torus(major_radius=0.3, minor_radius=0.1)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    points, normals = sample_surface(v, f, 20000, seed=1)
    assert s2m_distance(points, v, f).max() < 1e-6
    mean, per_point = normal_error(normals, points, v, f)
    assert mean < 1e-6 and per_point.shape == (20000,)
    assert chamfer(v, f, v, f, n=5000) < 1e-6


def test_sphere_one_centimetre_larger_is_ten_millimetres():
    v_in, f_in = icosphere(RADIUS)
    v_out, f_out = icosphere(RADIUS + 0.01)
    points, normals = sample_surface(v_in, f_in, 20000, seed=2)
    d = s2m_distance(points, v_out, f_out)
    assert abs(d.mean() * 1000 - 10.0) < 0.3
    mean, _ = normal_error(normals, points, v_out, f_out)
    assert mean < 1e-3  # same directions up to the faceting
    assert abs(chamfer(v_in, f_in, v_out, f_out, n=20000) * 1000 - 10.0) < 0.3
    report = surface_report(v_in, f_in, v_out, f_out, n=20000)
    assert abs(report.s2m_mm - 10.0) < 0.3 and abs(report.chamfer_mm - 10.0) < 0.3
    assert report.as_dict()["num_points"] == 20000


def test_flipped_normals_give_two():
    v, f = icosphere(RADIUS, 3)
    points, normals = sample_surface(v, f, 2000, seed=3)
    mean, per_point = normal_error(-normals, points, v, f)
    assert abs(mean - 2.0) < 1e-6 and np.allclose(per_point, 2.0)
    # flipping the predicted mesh's winding instead does the same
    mean_faces, _ = normal_error(normals, points, v, f[:, ::-1])
    assert abs(mean_faces - 2.0) < 1e-6


def test_bad_inputs_raise():
    v, f = icosphere(RADIUS, 1)
    with pytest.raises(ValueError):
        s2m_distance(np.zeros((4, 2)), v, f)
    with pytest.raises(ValueError):
        s2m_distance(np.zeros((4, 3)), v, f + len(v))
    with pytest.raises(ValueError):
        normal_error(np.zeros((3, 3)), np.zeros((4, 3)), v, f)


def test_the_report_is_the_three_metrics_on_the_same_samples():
    mesh = trimesh.creation.torus(major_radius=0.3, minor_radius=0.1)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    rng = np.random.default_rng(4)
    bent = v + 0.004 * np.sin(7 * v[:, [1, 2, 0]]) + 0.001 * rng.standard_normal(v.shape)
    report = surface_report(v, f, bent, f, n=3000, seed=5)
    points, face = sample_points(v, f, 3000, 5)
    normals = face_normals(v, f[face], unit=True)
    s2m = s2m_distance(points, bent, f)
    assert report.s2m_mm == pytest.approx(1000 * s2m.mean(), rel=1e-12)
    assert report.normal_error == pytest.approx(normal_error(normals, points, bent, f)[0],
                                                rel=1e-12)
    assert report.normal_error > 1e-4  # the bend tilts the normals: not a trivial zero
    back = s2m_distance(sample_points(bent, f, 3000, 6)[0], v, f)
    assert report.chamfer_mm == pytest.approx(500 * (s2m.mean() + back.mean()), rel=1e-12)
