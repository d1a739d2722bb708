"""The run's refined training poses: where a frame's refinement starts."""

import numpy as np
import pytest

from scanimate.errors import InputError
from scanimate.models.frame_poses import FramePoses


def _poses() -> FramePoses:
    """Training frames walk_0000, walk_0004 and run_0002; corrections 0.1, 0.3 and -0.2 on
    every pose column, 1, 3 and -2 cm on every translation column."""
    ids = ["walk_0000", "walk_0004", "run_0002"]
    rng = np.random.default_rng(0)
    fit_pose = rng.normal(0.0, 0.3, (3, 72))
    fit_transl = rng.normal(0.0, 0.1, (3, 3))
    shift = np.array([0.1, 0.3, -0.2])[:, None]
    return FramePoses(ids, fit_pose + shift, fit_transl + shift / 10.0, fit_pose, fit_transl)


def test_nearby_correction_interpolates_between_the_training_frames_around_a_frame():
    poses = _poses()
    pose, transl = poses.nearby_correction("walk_0001", gap=4)
    np.testing.assert_allclose(pose, np.full(72, 0.15))  # 3/4 of 0.1 + 1/4 of 0.3
    np.testing.assert_allclose(transl, np.full(3, 0.015))
    pose, _ = poses.nearby_correction("walk_0007", gap=4)  # only one side: its correction
    np.testing.assert_allclose(pose, np.full(72, 0.3))
    pose, _ = poses.nearby_correction("run_0000", gap=4)
    np.testing.assert_allclose(pose, np.full(72, -0.2))


def test_nearby_correction_is_none_beyond_the_gap_in_another_sequence_or_for_a_training_frame():
    poses = _poses()
    assert poses.nearby_correction("walk_0009", gap=4) is None
    assert poses.nearby_correction("kick_0001", gap=4) is None
    assert poses.nearby_correction("walk_0004", gap=4) is None
    assert poses.nearby_correction("walk_0002", gap=0) is None


def test_starts_are_the_refined_pose_the_moved_fit_and_the_fit_or_the_fit():
    poses = _poses()
    ((own_pose, own_transl),) = poses.starts("walk_0004", np.zeros(72), np.zeros(3), gap=4)
    np.testing.assert_allclose(own_pose, poses.pose[1])
    np.testing.assert_allclose(own_transl, poses.transl[1])
    fit = np.linspace(-1.0, 1.0, 72)
    (moved, moved_transl), (again, again_transl) = poses.starts("walk_0002", fit, np.ones(3),
                                                                gap=4)
    np.testing.assert_allclose(moved, fit + 0.2)
    np.testing.assert_allclose(moved_transl, np.ones(3) + 0.02)
    np.testing.assert_allclose(again, fit)  # the fit, second
    np.testing.assert_allclose(again_transl, np.ones(3))
    ((kept, _),) = poses.starts("kick_0001", fit, np.ones(3), gap=4)
    np.testing.assert_allclose(kept, fit)
    kept[0] = 5.0  # a copy, not the caller's array
    assert fit[0] == -1.0


def test_save_and_load_round_trip_and_a_broken_file_is_a_one_line_error(tmp_path):
    poses = _poses()
    poses.save(tmp_path / "poses.npz")
    back = FramePoses.load(tmp_path / "poses.npz")
    assert back.ids == poses.ids
    np.testing.assert_allclose(back.pose, poses.pose)
    (tmp_path / "bad.npz").write_bytes(b"not a file of arrays")
    with pytest.raises(InputError, match="refined poses"):
        FramePoses.load(tmp_path / "bad.npz")
