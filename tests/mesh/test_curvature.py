"""Mean curvature and concave regions against a loop over edges."""

import numpy as np
import pytest
import torch
import trimesh

from scanimate.mesh.curvature import concave_vertices, mean_curvature
from scanimate.mesh.normals import vertex_normals_torch
from scanimate.mesh.topology import unique_edges_torch
from tests.mesh.shapes import cube, open_square


def _sphere(radius: float):
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    v = torch.as_tensor(np.asarray(mesh.vertices))
    f = torch.as_tensor(np.asarray(mesh.faces), dtype=torch.int64)
    return v, f


def _naive_curvature(v, n, edges):
    total, count = [0.0] * len(v), [0] * len(v)
    for a, b in edges.tolist():
        dx, dn = (v[b] - v[a]).tolist(), (n[b] - n[a]).tolist()
        k = sum(x * y for x, y in zip(dx, dn, strict=True)) / max(sum(x * x for x in dx), 1e-12)
        for i in (a, b):
            total[i] += k
            count[i] += 1
    return torch.tensor([t / max(c, 1) for t, c in zip(total, count, strict=True)],
                        dtype=v.dtype)


def test_matches_loop_on_a_cube():
    v, f = cube(2)
    v = torch.as_tensor(v + 0.02 * np.random.default_rng(0).standard_normal(v.shape))
    f = torch.as_tensor(f)
    n, edges = vertex_normals_torch(v, f), unique_edges_torch(f)
    torch.testing.assert_close(mean_curvature(v, n, edges), _naive_curvature(v, n, edges),
                               atol=1e-12, rtol=0)


def test_sphere_curvature_is_one_over_radius_with_the_normals_sign():
    v, f = _sphere(0.5)
    n, edges = vertex_normals_torch(v, f), unique_edges_torch(f)
    c = mean_curvature(v, n, edges)
    assert torch.allclose(c, torch.full_like(c, 2.0), rtol=0.05)  # 1 / 0.5 m
    assert torch.allclose(mean_curvature(v, -n, edges), -c)


@pytest.mark.parametrize("radius, inward, concave", [
    (0.05, True, True),  # a 5 cm hollow: c = -20 /m <= -14 /m
    (0.2, True, False),  # a 20 cm hollow: too shallow
    (0.05, False, False),  # a bump
])
def test_concave_vertices(radius, inward, concave):
    v, f = _sphere(radius)
    n = vertex_normals_torch(v, f)
    out = concave_vertices(v, -n if inward else n, unique_edges_torch(f), threshold=0.2)
    assert out.dtype == torch.bool and out.shape == (len(v),)
    assert bool(out.all()) if concave else not bool(out.any())


def test_duplicated_edges_would_change_the_average():
    v, f = open_square()
    v = torch.as_tensor(v + 0.1 * np.random.default_rng(1).standard_normal(v.shape))
    f = torch.as_tensor(f)
    n, edges = vertex_normals_torch(v, f), unique_edges_torch(f)
    assert len(edges) == 16  # the 24 face sides, interior ones counted once
    c = mean_curvature(v, n, edges)
    torch.testing.assert_close(c, _naive_curvature(v, n, edges), atol=1e-12, rtol=0)
    sides = torch.cat([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]).sort(dim=1).values
    assert not torch.allclose(c, mean_curvature(v, n, sides))  # interior edges would weigh 2


def test_the_curvature_normalisation_is_read():
    """A 20 cm hollow (c = -5 /m) is not concave with the defaults (H = 0.25), but is with a
    scale of 5 /m (H = -0.5) or an offset of -0.3 (H = -0.55)."""
    v, f = _sphere(0.2)
    n, edges = -vertex_normals_torch(v, f), unique_edges_torch(f)
    assert not concave_vertices(v, n, edges).any()
    assert concave_vertices(v, n, edges, scale=5.0).all()
    assert concave_vertices(v, n, edges, offset=-0.3).all()


def test_posed_scans_take_the_curvature_keys_from_the_config(body_subject):
    from scanimate.config import load_config
    from tests.runs import skinning_setup

    cfg = load_config("fast")
    *_, default = skinning_setup(body_subject, cfg)
    cfg.skinning.curvature_offset = -10.0  # every vertex concave
    *_, shifted = skinning_setup(body_subject, cfg)
    assert default[0].concave_faces.float().mean() < 0.5
    assert shifted[0].concave_faces.all()
