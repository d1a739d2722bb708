"""Procedural motions and motion files."""

import numpy as np
import pytest

from scanimate.errors import ConfigError
from scanimate.synth import motions as M


@pytest.mark.parametrize("name", sorted(M.PROCEDURAL))
def test_procedural_motions_are_plausible(name):
    clip = M.procedural_clip(name, 8, -0.8)
    assert clip.poses.shape == (8, 72) and np.isfinite(clip.poses).all()
    assert np.abs(clip.poses).max() < np.pi
    again = M.procedural_clip(name, 8, -0.8)
    assert np.array_equal(clip.poses, again.poses)
    assert np.ptp(clip.poses, axis=0).max() > np.deg2rad(15)  # it moves


def test_squat_bends_knees_and_hips():
    mid = M.procedural_pose("squat", 0.5).reshape(24, 3)
    assert mid[4, 0] > 1.5 and mid[5, 0] > 1.5  # knees flexed (+x)
    assert mid[1, 0] < -1.5  # hips flexed (-x)


def test_parse_motion_list():
    assert M.parse_motion_list("walk, squat:30,cmu_01_01", 7) == [
        ("walk", 7), ("squat", 30), ("cmu_01_01", 7)]
    assert M.parse_motion_list("", 7) == []
    with pytest.raises(ConfigError):
        M.parse_motion_list("walk:0", 5)


def test_file_clip_from_npz(tmp_path):
    n = 40
    poses = np.zeros((n, 72))
    poses[:, 3 * 18 + 1] = np.linspace(0, -1.2, n)
    trans = np.stack([np.linspace(1, 2, n), np.full(n, 0.9), np.zeros(n)], axis=1)
    path = tmp_path / "clip.npz"
    np.savez(path, poses=poses, trans=trans, mocap_framerate=30.0)
    clip = M.file_clip(str(path), 5, body=None)
    assert clip.name == "clip" and clip.poses.shape == (5, 72)
    assert clip.frames.tolist() == [0, 10, 20, 29, 39]
    assert np.allclose(clip.trans[0, [0, 2]], 0.0) and np.allclose(clip.trans[:, 1], 0.9)
