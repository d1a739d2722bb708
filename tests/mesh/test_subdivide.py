"""Midpoint subdivision: topology, orientation and the interpolation matrix."""

import numpy as np
import pytest

from scanimate.mesh.boundary import boundary_edges, boundary_loop_count
from scanimate.mesh.normals import face_areas, face_normals
from scanimate.mesh.subdivide import subdivide, subdivide_n
from tests.mesh.shapes import signed_volume, tetrahedron, two_holes


def test_subdivision_matrix_interpolates():
    faces = np.array([[0, 1, 2]])
    new_faces, s = subdivide(faces, 3)
    assert new_faces.shape == (4, 3) and s.shape == (6, 3)
    assert np.allclose(s.sum(1), 1.0)
    points = s @ np.eye(3)
    assert sorted(map(tuple, points[3:].tolist())) == sorted(
        [(0.5, 0.5, 0.0), (0.0, 0.5, 0.5), (0.5, 0.0, 0.5)])


@pytest.mark.parametrize("shape", [tetrahedron, lambda: two_holes()[:2]])
def test_each_face_splits_into_four_with_its_orientation(shape):
    v, f = shape()
    new_faces, s = subdivide(f, len(v))
    nv = s @ v
    assert len(new_faces) == 4 * len(f)
    for k, face in enumerate(f.tolist()):  # loop: the 4 children of face k
        kids = new_faces[[k, k + len(f), k + 2 * len(f), k + 3 * len(f)]]
        np.testing.assert_allclose(face_areas(nv, kids), face_areas(v, f[[k]])[0] / 4,
                                   atol=1e-15)
        parent_n = face_normals(v, f[[k]], unit=True)[0]
        np.testing.assert_allclose(face_normals(nv, kids, unit=True), [parent_n] * 4,
                                   atol=1e-14)
        assert sorted(set(kids[:3].reshape(-1).tolist()) & set(face)) == sorted(face)
    assert boundary_loop_count(new_faces) == boundary_loop_count(f)
    assert len(boundary_edges(new_faces)) == 2 * len(boundary_edges(f))
    assert signed_volume(nv, new_faces) == pytest.approx(signed_volume(v, f))


def test_subdivide_n_composes():
    v, f = tetrahedron()
    f2, s2 = subdivide_n(f, len(v), 2)
    f1, s1 = subdivide(f, len(v))
    f11, s11 = subdivide(f1, s1.shape[0])
    assert np.array_equal(f2, f11)
    np.testing.assert_allclose((s2 @ v), s11 @ (s1 @ v), atol=1e-15)
    f0, s0 = subdivide_n(f, len(v), 0)
    assert np.array_equal(f0, f) and np.array_equal(s0.toarray(), np.eye(len(v)))
