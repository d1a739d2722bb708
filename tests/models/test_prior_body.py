"""The prior's body turned at its end joints to meet canonical scans."""

import numpy as np
import pytest
import torch

from scanimate.body import load_body_model
from scanimate.body.skeleton import JOINT_INDEX, vitruvian_pose
from scanimate.models.prior_body import (
    fit_end_rotations,
    joint_indices,
    prior_pose,
    segment_vertices,
)


@pytest.fixture(scope="module")
def body():
    return load_body_model("anny24-small")


def test_segment_vertices_are_the_joint_and_everything_below_it(body):
    label = np.asarray(body.weights).argmax(1)
    hand = segment_vertices(body.weights, body.parents, [JOINT_INDEX["left_wrist"]])
    assert hand.any() and np.isin(label[hand], [20, 22]).all()
    assert hand.sum() == np.isin(label, [20, 22]).sum()
    with pytest.raises(ValueError, match="unknown joint"):
        joint_indices(["head", "tail"])


def test_prior_pose_turns_only_the_named_joints():
    pose = vitruvian_pose()
    turned = prior_pose(pose, [15], torch.tensor([[0.3, 0.0, 0.0]])).numpy()
    assert np.allclose(np.delete(turned, range(45, 48)), np.delete(pose, range(45, 48)),
                       atol=1e-6)
    assert not np.allclose(turned[45:48], pose[45:48], atol=1e-3)


def test_a_turned_head_and_foot_are_found_again(body):
    """Points on the canonical body whose head and left foot are turned: the fit turns the
    prior's body by about those angles, and its segments come to lie on the points."""
    pose = vitruvian_pose()
    joints = joint_indices(["head", "left_foot"])
    truth = torch.tensor([[0.25, 0.05, 0.0], [0.0, 0.2, 0.1]])
    with torch.no_grad():
        points = body.forward(prior_pose(pose, joints, truth)[None]).vertices[0].numpy()
    found, summary = fit_end_rotations(body, torch.zeros(10), pose, points, joints,
                                       iterations=200, lr=0.02)
    assert summary["kept"]
    assert summary["median_after_mm"] < 0.2 * summary["median_before_mm"]
    for k, j in enumerate(joints):
        from scipy.spatial.transform import Rotation as R

        want = R.from_rotvec(pose[3 * j:3 * j + 3]) * R.from_rotvec(truth[k].numpy())
        got = R.from_rotvec(found[3 * j:3 * j + 3])
        assert np.degrees((want.inv() * got).magnitude()) < 3.0
    # nothing to gain: points on the unturned body keep the canonical pose
    with torch.no_grad():
        flat = body.forward(torch.as_tensor(pose, dtype=torch.float32)[None]).vertices[0]
    same, summary = fit_end_rotations(body, torch.zeros(10), pose, flat.numpy(), joints,
                                      iterations=20)
    assert np.allclose(same, pose, atol=0.02) and summary["median_before_mm"] < 1e-3
