"""nearest_vertex: the brute-force search (what a GPU runs) finds the KD-tree's vertices."""

import numpy as np
import pytest
import torch
from pykdtree.kdtree import KDTree

from scanimate.mesh.nearest import nearest_vertex, nearest_vertex_brute_force


def test_brute_force_finds_the_kd_trees_nearest_vertices_across_chunks():
    rng = np.random.default_rng(0)
    vertices = torch.as_tensor(rng.uniform(-1, 1, (500, 3)), dtype=torch.float32)
    points = torch.as_tensor(rng.uniform(-1.2, 1.2, (1000, 3)), dtype=torch.float32)
    _, expected = KDTree(vertices.double().numpy()).query(points.double().numpy(), k=1)
    for chunk in (1, 7, 256, 4096):
        got = nearest_vertex_brute_force(points, vertices, chunk=chunk)
        assert got.dtype == torch.int64
        assert np.array_equal(got.numpy(), expected)
    assert np.array_equal(nearest_vertex(points, vertices).numpy(), expected)
    tree = KDTree(vertices.double().numpy())
    assert np.array_equal(nearest_vertex(points, vertices, tree).numpy(), expected)


def test_a_point_on_a_vertex_finds_that_vertex_and_bad_shapes_are_refused():
    vertices = torch.tensor([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert nearest_vertex_brute_force(vertices[[2, 0, 1]], vertices).tolist() == [2, 0, 1]
    with pytest.raises(ValueError):
        nearest_vertex_brute_force(torch.zeros(4, 2), vertices)
    with pytest.raises(ValueError):
        nearest_vertex_brute_force(torch.zeros(4, 3), torch.zeros(0, 3))
