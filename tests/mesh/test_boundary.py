"""Boundary edges, vertices and loops against Python loops over faces; hole filling."""

import numpy as np
import pytest
import torch

from scanimate.mesh.boundary import (
    boundary_cycles,
    boundary_edges,
    boundary_loop_count,
    boundary_vertex_mask,
    boundary_vertex_mask_torch,
    fill_small_holes,
)
from tests.mesh.shapes import (
    all_shapes,
    naive_edge_counts,
    naive_loop_count,
    open_square,
    signed_volume,
    tetrahedron,
    two_holes,
)

SHAPES = all_shapes()
LOOPS = {"tetrahedron": 0, "cube": 0, "cube2": 0, "open_square": 1, "two_holes": 2}


@pytest.mark.parametrize("name", SHAPES)
def test_boundary_matches_loops(name):
    v, f = SHAPES[name]
    ref = sorted(e for e, c in naive_edge_counts(f).items() if c == 1)
    edges = boundary_edges(f)
    assert edges.dtype == np.int64 and edges.shape == (len(ref), 2)
    assert [tuple(e) for e in edges.tolist()] == ref
    assert boundary_loop_count(f) == naive_loop_count(ref) == LOOPS[name]
    on_rim = {i for e in ref for i in e}
    mask = boundary_vertex_mask(f, len(v))
    assert mask.dtype == bool and mask.tolist() == [i in on_rim for i in range(len(v))]
    mask_t = boundary_vertex_mask_torch(torch.as_tensor(f), len(v))
    assert mask_t.dtype == torch.bool and mask_t.tolist() == mask.tolist()


def test_open_square_rim():
    v, f = open_square()
    assert len(boundary_edges(f)) == 8
    assert np.nonzero(~boundary_vertex_mask(f, len(v)))[0].tolist() == [4]  # the centre


def test_nonmanifold_edges_are_not_boundary():
    fin = np.array([[0, 1, 2], [0, 2, 3], [0, 2, 4]])  # (0, 2) on three faces
    assert [0, 2] not in boundary_edges(fin).tolist()
    assert len(boundary_edges(fin)) == 6


def test_holes_touching_at_a_vertex_are_one_loop():
    v, f = open_square()
    bowtie = f[[0, 1, 6, 7]]  # two quads meeting only at vertex 4
    assert boundary_loop_count(bowtie) == 1
    assert len(boundary_cycles(bowtie)) == 2  # ... but two simple cycles through vertex 4


def test_cycles_follow_the_face_winding_and_fill_closes_holes():
    v, f, removed = two_holes()
    cycles = boundary_cycles(f)
    assert sorted(len(c) for c in cycles) == [4, 4]
    directed = {(a, b) for face in f.tolist()
                for a, b in zip(face, face[1:] + face[:1], strict=True)}
    for c in cycles:
        assert all((c[i], c[(i + 1) % len(c)]) in directed for i in range(len(c)))
    filled = fill_small_holes(f, 8)
    assert len(filled) == len(f) + 4 and filled[: len(f)].tolist() == f.tolist()
    assert len(boundary_edges(filled)) == 0
    assert signed_volume(v, filled) == pytest.approx(1.0)  # consistently outward
    assert fill_small_holes(f, 3).tolist() == f.tolist()  # 4-edge holes are above the limit


def test_empty_and_closed():
    empty = np.zeros((0, 3), dtype=np.int64)
    assert boundary_edges(empty).shape == (0, 2) and boundary_loop_count(empty) == 0
    assert boundary_cycles(empty) == [] and not boundary_vertex_mask(empty, 3).any()
    assert boundary_loop_count(tetrahedron()[1]) == 0
