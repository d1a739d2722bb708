"""scripts/between_legs_bound.py's measures on the synthetic skirt scene of
tests/eval/test_between_legs.py, whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from scanimate.eval.between_legs import region_points, sample_reference
from tests.eval.test_between_legs import (
    POINTS,
    legs,
    scene_joints,
    skirt,
    with_legs,
    without_the_cloth_between_the_legs,
)
from tests.script_module import load_script


@pytest.fixture(scope="module")
def bound():
    return load_script("between_legs_bound")


def _arrays(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)


def test_the_region_distances_tell_the_cloth_removed_from_the_cloth_kept(bound):
    reference = with_legs(skirt())
    samples = sample_reference(reference.vertices, reference.faces, POINTS, 0)
    body = legs()
    inside = region_points(*samples, scene_joints(), body.vertices, body.faces)[0]
    dist = bound.region_distances(inside, {
        "same": _arrays(reference),
        "cut": _arrays(with_legs(without_the_cloth_between_the_legs()))})
    same, cut = bound.summary(dist["same"]), bound.summary(dist["cut"])
    assert same["points"] == cut["points"] > 1000
    assert same["within_10mm"] == 1.0 and same["median_mm"] < 0.5
    assert cut["within_10mm"] < 0.05 and cut["median_mm"] > 30.0
    # a pose with the legs far apart puts no reference point in the region: no figure
    apart = scene_joints()
    apart[[1, 4], 0] += 2.0
    outside = region_points(*samples, apart, body.vertices, body.faces)[0]
    empty = bound.region_distances(outside, {"same": _arrays(reference)})
    assert bound.summary(empty["same"]) == {"points": 0}


def test_the_canonical_fit_reads_each_region_point_at_its_scan_vertex(bound):
    reference = with_legs(skirt())
    scan_v, scan_f = _arrays(reference)
    samples = sample_reference(reference.vertices, reference.faces, POINTS, 0)
    shift = np.array([0.0, 0.0, 0.5])  # a "canonical space" the scan is moved into
    canonical = scan_v + shift
    f_same = (canonical, scan_f)
    cut_v, cut_f = _arrays(with_legs(without_the_cloth_between_the_legs()))
    f_cut = (cut_v + shift, cut_f)
    body = legs()
    inside = region_points(*samples, scene_joints(), body.vertices, body.faces)[0]
    near = bound.canonical_fit(inside, scan_v, canonical, scan_f, f_same)
    far = bound.canonical_fit(inside, scan_v, canonical, scan_f, f_cut)
    assert len(near) == len(far) > 1000
    # within the scan's vertex spacing of f's surface where f is the scan ...
    assert np.percentile(near, 90) < 15.0
    # ... and far where f lost the cloth
    assert np.median(far) > 30.0 and float((far <= 10.0).mean()) < 0.1


def test_best_and_nearest_training_scans(bound):
    reference = with_legs(skirt())
    samples = sample_reference(reference.vertices, reference.faces, POINTS, 0)
    body = legs()
    inside = region_points(*samples, scene_joints(), body.vertices, body.faces)[0]
    cut = _arrays(with_legs(without_the_cloth_between_the_legs()))
    # one scan holds the cloth's left half, another its right half: none alone has it all
    v, f = _arrays(reference)
    left = f[v[f].mean(1)[:, 0] < 0.0]
    right = f[v[f].mean(1)[:, 0] >= 0.0]
    dist = bound.region_distances(inside, {"cut": cut, "left": (v, left), "right": (v, right)})
    best, nearest = bound.best_and_nearest(dist)
    shares = {name: float((d <= 10.0).mean()) for name, d in dist.items()}
    assert shares["cut"] < 0.05 and 0.2 < shares["left"] < 0.8 and 0.2 < shares["right"] < 0.8
    assert float((best <= 10.0).mean()) == max(shares.values())
    assert float((nearest <= 10.0).mean()) == 1.0
    assert np.array_equal(nearest, np.minimum.reduce(list(dist.values())))
    empty_best, empty_nearest = bound.best_and_nearest({})
    assert len(empty_best) == len(empty_nearest) == 0


def test_nearest_pose_reads_the_joints_not_the_global_orientation(bound):
    rng = np.random.default_rng(3)
    poses = {name: rng.normal(scale=0.3, size=72) for name in ("a", "b", "c")}
    query = poses["b"].copy()
    query[:3] = [2.0, -1.0, 0.5]  # another global orientation: still b's body pose
    query[3:] += rng.normal(scale=0.01, size=69)
    assert bound.nearest_pose(query, poses) == "b"
    query[3:] = poses["c"][3:]
    assert bound.nearest_pose(query, poses) == "c"


def test_neighbour_mean_averages_the_frames_around_and_needs_both_with_one_topology(
        bound, tmp_path):
    """GT meshes of walk_0000 .. walk_0002 moved 0, 0.1 and 0.3 m along x: the mean of the
    first and the last is 0.15 m; the first and last frames lack a neighbour, and a neighbour
    with another topology gives no mean."""
    box = trimesh.creation.box()
    paths = {}
    for i, shift in enumerate((0.0, 0.1, 0.3)):
        paths[f"walk_{i:04d}"] = tmp_path / f"walk_{i:04d}.ply"
        trimesh.Trimesh(box.vertices + [shift, 0, 0], box.faces).export(paths[f"walk_{i:04d}"])
    other = tmp_path / "odd.ply"
    trimesh.Trimesh(box.vertices, box.faces[:, ::-1]).export(other)

    class Frames:
        units = "m"

        def gt_path(self, fid):
            return paths.get(fid)

    own = (box.vertices + [0.1, 0, 0], box.faces)  # walk_0001's GT, as the caller read it
    mean, faces = bound.neighbour_mean(Frames(), "walk_0001", own)
    np.testing.assert_allclose(mean, box.vertices + [0.15, 0, 0], atol=1e-6)
    np.testing.assert_array_equal(faces, box.faces)
    assert bound.neighbour_mean(Frames(), "walk_0000", own) is None
    assert bound.neighbour_mean(Frames(), "walk_0002", own) is None
    paths["walk_0002"] = other
    assert bound.neighbour_mean(Frames(), "walk_0001", own) is None
