"""Skinning figures: weight error, canonicalisation error on constructed canonical scans, and
the evenly spaced frame subset of ``scanimate eval-skinning --frames``."""

import numpy as np
import pytest
import torch
import trimesh

from scanimate.data.dataset import select_frames
from scanimate.errors import ConfigError
from scanimate.eval.skinning import canonicalisation_stats, weight_l1
from scanimate.eval.skinning_command import evaluate_run
from scanimate.models.canonicalize import CanonicalScan


def test_weight_l1_known_values():
    a = np.eye(24)[[0, 1, 2]]
    assert weight_l1(a, a) == 0.0
    assert weight_l1(a, np.eye(24)[[3, 4, 5]]) == pytest.approx(2.0)
    half = 0.5 * (np.eye(24)[[0]] + np.eye(24)[[1]])
    assert weight_l1(half, np.eye(24)[[0]]) == pytest.approx(1.0)


def _scan(vertices, faces, keep):
    f = torch.as_tensor(faces)
    return CanonicalScan("s", torch.as_tensor(vertices), f, torch.as_tensor(keep), None,
                         torch.zeros(len(vertices), 24), torch.ones(len(faces)))


def test_canonicalisation_error_of_a_shifted_surface():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    same = canonicalisation_stats([_scan(v, f, np.ones(len(f), bool))], v, f)
    assert same.mean_mm == pytest.approx(0.0, abs=1e-6) and same.kept_area == 1.0
    grown = canonicalisation_stats([_scan(v * (0.31 / 0.3), f, np.ones(len(f), bool))], v, f)
    # vertices 1 cm outside a sphere whose flat facets lie slightly inside the true radius
    assert 9.9 < grown.mean_mm < 10.5 and 9.9 < grown.p95_mm < 10.6
    keep = np.zeros(len(f), bool)
    keep[: len(f) // 2] = True
    half = canonicalisation_stats([_scan(v, f, keep)], v, f)
    assert half.kept_area == pytest.approx(0.5)


def test_spaced_frames(tmp_path):
    items = list(range(10))
    assert select_frames(items, None) == items and select_frames(items, 20) == items
    assert select_frames(items, 2) == [0, 9]
    picks = select_frames(items, 4)
    assert picks[0] == 0 and picks[-1] == 9 and len(picks) == 4
    # the same frames listed in another order: the same ones kept, in the order given
    names = [f"{m}_{i:04d}" for m in ("walk", "squat", "arms") for i in range(5)]
    by_name = select_frames(sorted(names), 4)
    by_motion = select_frames(names, 4)
    assert sorted(by_motion) == by_name and len(by_name) == 4
    assert by_motion == [n for n in names if n in by_name]
    with pytest.raises(ConfigError):
        evaluate_run(tmp_path, frames=0)


def test_gt_weights_floor_returns_the_gt_weights_at_gt_vertices():
    from scanimate.eval.skinning import gt_weights_fn

    rng = np.random.default_rng(0)
    verts = torch.as_tensor(rng.normal(size=(50, 3)), dtype=torch.float32)
    w = rng.dirichlet(np.ones(24), size=50)
    out = gt_weights_fn(verts, w)(verts[None])
    assert out.shape == (1, 50, 24)
    assert torch.allclose(out[0], torch.as_tensor(w, dtype=torch.float32))


def test_table_names_the_baseline_for_what_it_is():
    """The no-learning column is the nearest-body-vertex weights, whatever the run is called;
    the learned column carries the run's name."""
    from scanimate.eval.skinning import BASELINE_LABEL, format_table

    stats = {"mean_mm": 1.5, "p95_mm": 4.0, "kept_area": 0.9}
    figures = {"forward_weight_l1": {"learned": 0.1, "baseline": 0.3},
               "canonicalisation": {"learned": stats, "baseline": {**stats, "mean_mm": 2.5}}}
    lines = format_table({"learned": figures, "other run": figures}).splitlines()
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    assert header == ["figure", "learned", "nearest body vertex", "other run"]
    assert BASELINE_LABEL == "nearest body vertex"
    forward = [c.strip() for c in lines[2].strip("|").split("|")]
    assert forward == ["forward weight L1 (GT canonical surface)", "0.100", "0.300", "0.100"]
    assert not any("learned baseline" in line for line in lines)
    mean = next(line for line in lines if line.startswith("| canonicalisation error mean"))
    assert "| 1.500 | 2.500 | 1.500 |" in mean
