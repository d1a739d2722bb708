"""Face normals, face areas and vertex normals against Python loops over faces."""

import numpy as np
import pytest
import torch

from scanimate.mesh.normals import (
    face_areas,
    face_areas_torch,
    face_normals,
    face_normals_torch,
    vertex_normals,
    vertex_normals_torch,
)
from tests.mesh.shapes import (
    all_shapes,
    cube,
    naive_face_cross,
    naive_unit,
    naive_vertex_normals,
    signed_volume,
    tetrahedron,
)

SHAPES = all_shapes()


def _jittered(v: np.ndarray, seed: int = 0) -> np.ndarray:
    return v + 0.05 * np.random.default_rng(seed).standard_normal(v.shape)


@pytest.mark.parametrize("name", SHAPES)
def test_face_normals_and_areas_match_loops(name):
    v, f = SHAPES[name]
    v = _jittered(v)
    cross = np.array(naive_face_cross(v, f))
    np.testing.assert_allclose(face_normals(v, f, unit=False), cross, atol=1e-14)
    np.testing.assert_allclose(face_normals(v, f, unit=True),
                               [naive_unit(c) for c in cross.tolist()], atol=1e-14)
    np.testing.assert_allclose(face_areas(v, f), 0.5 * np.linalg.norm(cross, axis=1),
                               atol=1e-14)
    tv, tf = torch.as_tensor(v), torch.as_tensor(f)
    np.testing.assert_allclose(face_normals_torch(tv, tf, unit=False).numpy(), cross,
                               atol=1e-14)
    np.testing.assert_allclose(face_normals_torch(tv, tf, unit=True).numpy(),
                               face_normals(v, f, unit=True), atol=1e-14)
    np.testing.assert_allclose(face_areas_torch(tv, tf).numpy(), face_areas(v, f), atol=1e-14)


@pytest.mark.parametrize("name", SHAPES)
def test_vertex_normals_match_loops(name):
    v, f = SHAPES[name]
    v = _jittered(v, 1)
    ref = naive_vertex_normals(v, f)
    got = vertex_normals(v, f)
    assert got.dtype == np.float64 and got.shape == (len(v), 3)
    np.testing.assert_allclose(got, ref, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-14)  # unit, not sums
    got_t = vertex_normals_torch(torch.as_tensor(v), torch.as_tensor(f))
    np.testing.assert_allclose(got_t.numpy(), ref, atol=1e-14)
    got_32 = vertex_normals_torch(torch.as_tensor(v, dtype=torch.float32), torch.as_tensor(f))
    assert got_32.dtype == torch.float32
    np.testing.assert_allclose(got_32.numpy(), ref, atol=1e-6)


def test_unit_and_area_scaled_differ_by_twice_the_area():
    v = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    f = np.array([[0, 1, 2]])
    assert face_normals(v, f, unit=False).tolist() == [[0.0, 0.0, 4.0]]  # |n| = 2 x area 2
    assert face_normals(v, f, unit=True).tolist() == [[0.0, 0.0, 1.0]]
    assert face_areas(v, f).tolist() == [2.0]
    with pytest.raises(TypeError):
        face_normals(v, f)  # the variant has to be named


@pytest.mark.parametrize("name", ["tetrahedron", "cube", "cube2"])
def test_normals_point_outwards_and_follow_the_winding(name):
    v, f = SHAPES[name]
    assert signed_volume(v, f) > 0  # the fixture is outward-oriented
    centre = v.mean(0)
    outward = (v[f].mean(1) - centre)
    assert (np.einsum("fd,fd->f", face_normals(v, f, unit=True), outward) > 0).all()
    assert (np.einsum("vd,vd->v", vertex_normals(v, f), v - centre) > 0).all()
    flipped = f[:, ::-1]
    np.testing.assert_allclose(face_normals(v, flipped, unit=True),
                               -face_normals(v, f, unit=True), atol=1e-15)
    np.testing.assert_allclose(vertex_normals(v, flipped), -vertex_normals(v, f), atol=1e-15)


def test_closed_mesh_normals_sum_to_zero_and_areas_to_the_surface():
    v, f = cube(2, 0.3)
    np.testing.assert_allclose(face_normals(v, f, unit=False).sum(0), 0.0, atol=1e-15)
    assert face_areas(v, f).sum() == pytest.approx(6 * 0.3**2, abs=1e-15)


def test_degenerate_faces_and_unused_vertices_give_zero_not_nan():
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 0.0, 0.0],
                  [5.0, 5.0, 5.0]])
    f = np.array([[0, 1, 2], [0, 1, 3]])  # the second is degenerate (collinear); 4 is unused
    assert face_normals(v, f, unit=True).tolist() == [[0, 0, 1], [0, 0, 0]]
    assert face_areas(v, f).tolist() == [0.5, 0.0]
    n = vertex_normals(v, f)
    assert n[3].tolist() == [0, 0, 0] and n[4].tolist() == [0, 0, 0] and np.isfinite(n).all()
    tv, tf = torch.as_tensor(v), torch.as_tensor(f)
    assert face_normals_torch(tv, tf, unit=True).tolist() == [[0, 0, 1], [0, 0, 0]]
    assert vertex_normals_torch(tv, tf)[4].tolist() == [0, 0, 0]


def test_empty_faces():
    v = np.zeros((3, 3))
    f = np.zeros((0, 3), dtype=np.int64)
    assert face_normals(v, f, unit=True).shape == (0, 3) and face_areas(v, f).shape == (0,)
    assert vertex_normals(v, f).tolist() == [[0, 0, 0]] * 3


def test_torch_forms_are_differentiable():
    v, f = tetrahedron()
    tv = torch.as_tensor(v).requires_grad_(True)
    face_areas_torch(tv, torch.as_tensor(f)).sum().backward()
    assert tv.grad is not None and torch.isfinite(tv.grad).all()
