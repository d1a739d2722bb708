"""The numpy twin of body.lbs against the torch functions (and the shapes its docstrings give)."""

import numpy as np
import pytest
import torch

from scanimate.body import lbs, lbs_numpy
from scanimate.body.skeleton import PARENTS


def _setup(batch=2, n=40, seed=0):
    rng = np.random.default_rng(seed)
    joints = rng.normal(0, 0.3, (24, 3))
    pose = rng.normal(0, 0.4, (batch, 72))
    points = rng.normal(0, 0.5, (n, 3))
    logits = rng.normal(0, 2, (n, 24))
    weights = np.exp(logits) / np.exp(logits).sum(1, keepdims=True)
    return joints, pose, points, weights


def _t(x):
    return torch.tensor(np.array(x), dtype=torch.float64)


def test_axis_angle_to_matrix_matches_torch():
    rng = np.random.default_rng(1)
    aa = np.concatenate([rng.normal(0, 1.5, (50, 3)), np.zeros((1, 3)), [[1e-13, 0, 0]],
                         [[np.pi, 0, 0]]])
    got = lbs_numpy.axis_angle_to_matrix(aa)
    assert got.shape == (53, 3, 3) and got.dtype == np.float64
    np.testing.assert_allclose(got, lbs.axis_angle_to_matrix(_t(aa)).numpy(), atol=1e-12)
    assert np.array_equal(got[50], np.eye(3)) and np.array_equal(got[51], np.eye(3))
    assert lbs_numpy.axis_angle_to_matrix(aa[:6].reshape(2, 3, 3)).shape == (2, 3, 3, 3)
    # right-handed: +90 degrees about z takes x to y
    np.testing.assert_allclose(lbs_numpy.axis_angle_to_matrix(np.array([0, 0, np.pi / 2]))
                               @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)


def test_forward_kinematics_offsets_matches_torch_forward_kinematics():
    joints, pose, _, _ = _setup(batch=3)
    rotations = lbs_numpy.axis_angle_to_matrix(pose.reshape(3, 24, 3))
    offsets = joints - joints[np.maximum(PARENTS, 0)]  # O_j = J_j - J_parent, O_0 = J_0
    offsets[0] = joints[0]
    world_rot, world_pos = lbs_numpy.forward_kinematics_offsets(
        rotations, np.broadcast_to(offsets, (3, 24, 3)), PARENTS)
    assert world_rot.shape == (3, 24, 3, 3) and world_pos.shape == (3, 24, 3)
    transforms, posed = lbs.forward_kinematics(_t(rotations), _t(joints), PARENTS)
    np.testing.assert_allclose(world_rot, transforms[..., :3, :3].numpy(), atol=1e-12)
    np.testing.assert_allclose(world_pos, posed.numpy(), atol=1e-12)
    # at rest the world rotations are the identity and the positions the rest joints
    eye = np.broadcast_to(np.eye(3), (1, 24, 3, 3))
    rest_rot, rest_pos = lbs_numpy.forward_kinematics_offsets(eye, offsets[None], PARENTS)
    assert np.array_equal(rest_rot[0], np.broadcast_to(np.eye(3), (24, 3, 3)))
    np.testing.assert_allclose(rest_pos[0], joints, atol=1e-15)


@pytest.mark.parametrize("batched", [False, True])
def test_lbs_matches_torch(batched):
    joints, pose, points, weights = _setup()
    transforms, _ = lbs.pose_transforms(_t(pose), _t(joints), PARENTS)
    t = transforms.numpy()
    x = np.broadcast_to(points, (2,) + points.shape) if batched else points
    w = np.broadcast_to(weights, (2,) + weights.shape) if batched else weights
    got = lbs_numpy.lbs(x, w, t)
    assert got.shape == (2, len(points), 3) and got.dtype == np.float64
    ref = lbs.lbs(_t(x), _t(w), transforms).numpy()
    np.testing.assert_allclose(got, ref, atol=1e-12)
    for i in range(0, len(points), 9):  # loop reference: (sum_j w_j T_j) x
        m = sum(weights[i, j] * t[1, j] for j in range(24))
        np.testing.assert_allclose(got[1, i], m[:3, :3] @ points[i] + m[:3, 3], atol=1e-12)


def test_lbs_at_rest_is_the_input_up_to_rounding():
    _, _, points, weights = _setup()
    eye = np.broadcast_to(np.eye(4), (1, 24, 4, 4))
    np.testing.assert_allclose(lbs_numpy.lbs(points, weights, eye)[0], points, atol=1e-15)


def test_apply_global_matches_torch():
    rng = np.random.default_rng(3)
    points = rng.normal(0, 0.5, (2, 30, 3))
    orient, root, transl = rng.normal(0, 1, (2, 3)), rng.normal(0, 0.1, (2, 3)), \
        rng.normal(0, 1, (2, 3))
    got = lbs_numpy.apply_global(points, orient, root, transl)
    assert got.shape == (2, 30, 3)
    ref = lbs.apply_global(_t(points), _t(orient), _t(root), _t(transl)).numpy()
    np.testing.assert_allclose(got, ref, atol=1e-12)
    back = lbs.remove_global(_t(got), _t(orient), _t(root), _t(transl)).numpy()
    np.testing.assert_allclose(back, points, atol=1e-12)
