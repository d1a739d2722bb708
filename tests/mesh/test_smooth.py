"""Umbrella smoothing against a loop over each vertex's neighbours."""

import numpy as np

from scanimate.mesh.smooth import laplacian_smooth, smoothing_operator
from tests.mesh.shapes import naive_edge_counts, open_square


def _naive_step(values, faces, n, alpha, mask):
    neighbours = {i: set() for i in range(n)}
    for a, b in naive_edge_counts(faces):
        neighbours[a].add(b)
        neighbours[b].add(a)
    out = values.copy()
    for i in range(n):
        avg = values[sorted(neighbours[i])].mean(0) if neighbours[i] else values[i]
        out[i] = values[i] + alpha * mask[i] * (avg - values[i])
    return out


def test_matches_loop_and_keeps_convex_rows():
    v, f = open_square()
    n = len(v) + 1  # one isolated vertex, which stays put
    rng = np.random.default_rng(0)
    w = rng.random((n, 4))
    w /= w.sum(1, keepdims=True)
    mask = rng.random(n)
    op = smoothing_operator(f, n)
    np.testing.assert_allclose(op.sum(1), 1.0)
    got = laplacian_smooth(w, op, 3, alpha=0.5, mask=mask)
    ref = w
    for _ in range(3):
        ref = _naive_step(ref, f, n, 0.5, mask)
    np.testing.assert_allclose(got, ref, atol=1e-14)
    np.testing.assert_allclose(got.sum(1), 1.0, atol=1e-14)
    assert np.array_equal(got[-1], w[-1])
    flat = laplacian_smooth(w[:, 0], op, 3, alpha=0.5, mask=mask)
    np.testing.assert_allclose(flat, got[:, 0], atol=1e-15)
    assert np.array_equal(laplacian_smooth(w, op, 2, mask=np.zeros(n)), w)
