"""scripts/cloth_repeatability.py: twins found by pose and motion, and a body moved by its root."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.script_module import load_script


@pytest.fixture(scope="module")
def rep():
    return load_script("cloth_repeatability")


def test_twins_need_the_same_pose_and_the_same_motion(rep):
    rng = np.random.default_rng(0)
    pose = rng.normal(size=(5, 92))
    motion = rng.normal(size=(5, 184))
    pose[3], motion[3] = pose[1] + 1e-3, motion[1]  # 1 and 3: twins
    pose[4] = pose[0]  # 0 and 4: the same pose, moved differently
    pairs = rep.twin_pairs(pose, motion, pose_tol=0.02, motion_tol=0.05)
    assert [(a, b) for a, b, _, _ in pairs] == [(1, 3), (3, 1)]
    assert pairs[0][2] == pytest.approx(1e-3 * np.sqrt(92)) and pairs[0][3] == 0.0
    loose = rep.twin_pairs(pose, motion, pose_tol=0.02, motion_tol=1e9)
    assert {(a, b) for a, b, _, _ in loose} == {(1, 3), (3, 1), (0, 4), (4, 0)}


def test_move_root_puts_one_body_where_the_other_is(rep):
    rng = np.random.default_rng(1)
    local = rng.normal(size=(50, 3))
    rot_a, rot_b = Rotation.from_rotvec([0.3, 1.2, -0.4]), Rotation.from_rotvec([0, -2.0, 0.5])
    pelvis_a, pelvis_b = np.array([0.1, 0.9, 2.0]), np.array([-1.5, 1.0, 0.3])
    body_a = rot_a.apply(local) + pelvis_a
    body_b = rot_b.apply(local) + pelvis_b
    moved = rep.move_root(body_b, rot_b.as_matrix(), pelvis_b, rot_a.as_matrix(), pelvis_a)
    assert np.abs(moved - body_a).max() < 1e-12
    assert np.abs(body_b - body_a).max() > 1.0


def test_share_and_median(rep):
    assert rep.share_and_median(np.zeros(0)) == {"points": 0}
    out = rep.share_and_median(np.array([1.0, 5.0, 12.0, 40.0]))
    assert out == {"points": 4, "within_10mm": 0.5, "within_20mm": 0.75, "median_mm": 8.5}


def test_summarize_pools_only_the_pairs_asked_for(rep):
    dists = [np.array([1.0, 2.0]), np.array([50.0, 60.0, 70.0])]
    rows = [rep.share_and_median(d) for d in dists]
    assert rep.summarize(rows, dists, []) == {"pairs": 0}
    first = rep.summarize(rows, dists, [0])
    assert first["within_10mm"] == 1.0 and first["mean_share"] == 1.0 and first["pairs"] == 1
    both = rep.summarize(rows, dists, range(2))
    assert both["within_10mm"] == pytest.approx(0.4) and both["mean_share"] == 0.5
    assert both["median_mm"] == 50.0 and both["points"] == 5
