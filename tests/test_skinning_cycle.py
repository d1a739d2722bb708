"""scripts/skinning_cycle.py's per-vertex figures, on arrays whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from tests.script_module import load_script


@pytest.fixture(scope="module")
def cycle():
    return load_script("skinning_cycle")


def test_only_kept_vertices_in_the_region_count_each_at_its_own_error(cycle):
    v = np.zeros((6, 3))
    reposed = v.copy()
    reposed[:, 0] = [0.001, 0.020, 0.003, 0.5, 0.5, 0.040]  # metres
    kept = np.array([[0, 1, 2], [1, 2, 5]])  # vertices 3 and 4 are in no kept face
    inside = np.array([True, True, True, True, True, False])  # 5 is outside the region
    err = cycle.cycle_errors(v, reposed, kept, inside)
    assert sorted(err.round(6)) == [1.0, 3.0, 20.0]
    s = cycle.frame_summary(err)
    assert s == {"vertices": 3, "median_mm": pytest.approx(3.0),
                 "within_10mm": pytest.approx(2 / 3)}
    assert cycle.frame_summary(np.zeros(0)) == {"vertices": 0}


def test_the_pooled_share_weights_frames_by_their_vertices(cycle):
    frames = {"a": {"vertices": 30, "median_mm": 1.0, "within_10mm": 1.0},
              "b": {"vertices": 10, "median_mm": 200.0, "within_10mm": 0.2},
              "c": {"vertices": 5, "median_mm": 0.0, "within_10mm": 1.0},  # too few: left out
              "d": {"vertices": 0}}
    total = cycle.pooled(frames)
    assert total["frames"] == 2 and total["vertices"] == 40
    assert total["within_10mm"] == pytest.approx((30 + 2) / 40)
    assert total["frames_below_half"] == 1
