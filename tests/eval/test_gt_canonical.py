"""The GT canonical mesh follows the run's canonical pose."""

import json

import numpy as np
import torch

from scanimate.body import load_body_model
from scanimate.body.skeleton import vitruvian_pose
from scanimate.data.dataset import SubjectDataset
from scanimate.eval.gt_canonical import declared_canonical_pose, gt_canonical_in


def _skeleton(ds):
    body = load_body_model(ds.meta["body_model"])
    _, joints = body.shape(np.asarray(ds.meta["betas"]), dtype=torch.float64)
    return joints[0].numpy(), body.parents


def test_the_declared_pose_gives_the_written_mesh_and_the_rest_mesh_rebuilds_it(tiny_subject):
    ds = SubjectDataset(tiny_subject)
    joints, parents = _skeleton(ds)
    declared = declared_canonical_pose(ds)
    hip = json.loads((tiny_subject / "subject.json").read_text())["canonical_pose"]["hip_degrees"]
    np.testing.assert_allclose(declared, vitruvian_pose(hip))
    written, weights = ds.gt_canonical()
    same, _ = gt_canonical_in(ds, declared, joints, parents)
    assert same is not None and np.array_equal(same.vertices, written.vertices)
    # a pose a hair away takes the rest-mesh path, and lands on the written mesh
    rebuilt, w = gt_canonical_in(ds, vitruvian_pose(hip + 1e-6), joints, parents)
    assert np.array_equal(w, weights)
    np.testing.assert_allclose(rebuilt.vertices, written.vertices, atol=2e-5)
    assert np.array_equal(rebuilt.faces, written.faces)


def test_straight_legs_move_the_legs_only(tiny_subject):
    ds = SubjectDataset(tiny_subject)
    joints, parents = _skeleton(ds)
    written, weights = ds.gt_canonical()
    straight, _ = gt_canonical_in(ds, vitruvian_pose(0.0), joints, parents)
    moved = np.linalg.norm(straight.vertices - written.vertices, axis=1)
    rest = ds.gt_rest()
    # straight legs are the rest pose's legs: the feet sit under the hips, as in gt/rest.ply
    feet = rest.vertices[:, 1] < np.percentile(rest.vertices[:, 1], 3)
    np.testing.assert_allclose(straight.vertices[feet], rest.vertices[feet], atol=2e-3)
    assert moved[feet].min() > 0.05
    head = rest.vertices[:, 1] > np.percentile(rest.vertices[:, 1], 95)
    assert moved[head].max() < 1e-6


def test_no_rest_mesh_no_gt_in_another_pose(tiny_subject, tmp_path):
    import shutil

    copy = tmp_path / "s"
    shutil.copytree(tiny_subject, copy)
    (copy / "gt" / "rest.ply").unlink()
    ds = SubjectDataset(copy)
    joints, parents = _skeleton(ds)
    assert gt_canonical_in(ds, vitruvian_pose(0.0), joints, parents) is None
    assert gt_canonical_in(ds, declared_canonical_pose(ds), joints, parents) is not None
