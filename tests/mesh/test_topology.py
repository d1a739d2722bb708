"""Edges, adjacency, components and non-manifold clean-up against Python loops over faces."""

import numpy as np
import pytest
import torch

from scanimate.mesh.topology import (
    adjacency,
    compact,
    count_nonmanifold_edges,
    drop_nonmanifold_faces,
    face_components,
    face_edges,
    remove_small_components,
    sort_faces,
    unique_edges,
    unique_edges_torch,
)
from tests.mesh.shapes import all_shapes, cube, naive_edge_counts, open_square, tetrahedron

SHAPES = all_shapes()


@pytest.mark.parametrize("name", SHAPES)
def test_unique_edges_match_loops(name):
    _, f = SHAPES[name]
    ref = sorted(naive_edge_counts(f))
    edges = unique_edges(f)
    assert edges.dtype == np.int64 and edges.shape == (len(ref), 2)
    assert [tuple(e) for e in edges.tolist()] == ref  # each edge once, sorted pairs, in order
    t = unique_edges_torch(torch.as_tensor(f))
    assert t.dtype == torch.int64 and t.tolist() == edges.tolist()


def test_shared_edges_are_listed_once():
    v, f = tetrahedron()
    assert len(unique_edges(f)) == 6  # 12 face edges, each shared by two faces
    assert len(unique_edges(cube()[1])) == 18  # V - E + F = 2: 8 - 18 + 12


@pytest.mark.parametrize("name", SHAPES)
def test_face_edges_index_each_face_side(name):
    _, f = SHAPES[name]
    edges, index = face_edges(f)
    assert index.shape == f.shape
    for face, rows in zip(f.tolist(), index.tolist(), strict=True):
        for k in range(3):
            a, b = face[k], face[(k + 1) % 3]
            assert edges[rows[k]].tolist() == [min(a, b), max(a, b)]


def test_adjacency_is_the_symmetric_edge_graph():
    v, f = open_square()
    a = adjacency(f, len(v)).toarray()
    ref = np.zeros((len(v), len(v)))
    for (i, j) in naive_edge_counts(f):
        ref[i, j] = ref[j, i] = 1.0
    np.testing.assert_array_equal(a, ref)


def test_components_compact_and_small_pieces():
    v, f = tetrahedron()
    two = np.concatenate([f, f[:1] + 4])  # a tetrahedron and one stray triangle
    labels = face_components(two, 8)
    assert labels[:4].tolist() == [labels[0]] * 4 and labels[4] != labels[0]
    assert remove_small_components(two, 8, 2).tolist() == f.tolist()
    faces, keep = compact(f[1:] + 2, 8)  # uses vertices 2..5
    assert keep.tolist() == [2, 3, 4, 5] and (faces + 2).tolist() == (f[1:] + 2).tolist()


def test_nonmanifold_fin():
    square = np.array([[0, 1, 2], [0, 2, 3]])
    fin = np.concatenate([square, [[0, 2, 4]]])  # edge (0, 2) now has three faces
    assert count_nonmanifold_edges(square) == 0
    assert count_nonmanifold_edges(fin) == 1
    assert sum(c > 2 for c in naive_edge_counts(fin).values()) == 1
    assert drop_nonmanifold_faces(fin).shape == (0, 3)  # every face on the fin edge goes
    assert drop_nonmanifold_faces(square).tolist() == square.tolist()


@pytest.mark.parametrize("name", SHAPES)
def test_sort_faces_keeps_every_oriented_triangle(name):
    v, f = SHAPES[name]
    rng = np.random.default_rng(3)
    shuffled = np.roll(f[rng.permutation(len(f))], 1, axis=1)  # new order, corners rotated
    out = sort_faces(shuffled)
    assert out.shape == f.shape
    assert (out[:, 0] == out.min(axis=1)).all()  # smallest index first
    assert (np.diff(out[:, 0]) >= 0).all()  # in order of it

    def oriented(faces):  # each triangle as its cyclic rotation starting at its minimum
        start = np.argmin(faces, axis=1)
        rot = np.take_along_axis(faces, (start[:, None] + np.arange(3)) % 3, axis=1)
        return sorted(map(tuple, rot))

    assert oriented(out) == oriented(f)  # the same triangles, each facing the same way
    assert np.array_equal(sort_faces(out), out)
