"""The fit's rotation error split into twist about the bone and swing."""

import numpy as np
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
