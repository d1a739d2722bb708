"""The fit's rotation error split into twist about the bone and swing, and into a constant
and a varying part."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from scanimate.eval.fit_metrics import bone_axes, rotation_angle_deg, twist_and_swing_deg


def test_twist_about_the_bone_and_swing_across_it_are_told_apart():
    axes = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    eye = np.broadcast_to(np.eye(3), (3, 3, 3))
    twist_only = Rotation.from_rotvec([0, np.radians(30), 0]).as_matrix()
    swing_only = Rotation.from_rotvec([np.radians(20), 0, 0]).as_matrix()
    both = swing_only @ twist_only
    b = np.stack([twist_only, swing_only, both])
    twist, swing = twist_and_swing_deg(eye, b, axes)
    assert np.allclose(twist, [30, 0, 30], atol=1e-6)
    assert np.allclose(swing, [0, 20, 20], atol=1e-6)
    # from any common start the split is that of the relative rotation
    start = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    t2, s2 = twist_and_swing_deg(np.broadcast_to(start, (3, 3, 3)), start @ b, axes)
    assert np.allclose(t2, twist, atol=1e-6) and np.allclose(s2, swing, atol=1e-6)
    assert (rotation_angle_deg(eye, b) <= twist + swing + 1e-6).all()


def test_bone_axes_point_to_the_first_child_or_away_from_the_parent():
    joints = np.array([[0.0, 0, 0], [0, 1, 0], [0, 1, 2], [3, 0, 0]])
    parents = np.array([-1, 0, 1, 0])
    axes = bone_axes(joints, parents)
    assert np.allclose(axes, [[0, 1, 0], [0, 0, 1], [0, 0, 1], [1, 0, 0]])


def test_a_constant_rotation_error_is_told_apart_from_one_that_varies():
    """Joint 0 is off by the same 12 degrees in every frame (plus nothing); joint 1 by a
    different 5-degree turn in each frame about random axes around no common offset."""
    from scipy.spatial.transform import Rotation

    from scanimate.eval.fit_metrics import constant_and_varying_deg

    rng = np.random.default_rng(0)
    n = 40
    truth = Rotation.random(n * 2, random_state=1).as_matrix().reshape(n, 2, 3, 3)
    offset = Rotation.from_rotvec([0.0, np.radians(12.0), 0.0]).as_matrix()
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    turns = Rotation.from_rotvec(np.radians(5.0) * axes).as_matrix()
    fit = truth.copy()
    fit[:, 0] = truth[:, 0] @ offset.T  # fit^T truth = offset in every frame
    fit[:, 1] = truth[:, 1] @ np.transpose(turns, (0, 2, 1))
    constant, varying = constant_and_varying_deg(fit, truth)
    assert constant[0] == pytest.approx(12.0, abs=1e-6) and varying[0] < 1e-6
    assert constant[1] < 2.0 and varying[1] == pytest.approx(5.0, abs=1.0)
