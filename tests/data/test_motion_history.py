"""Where the body was a moment ago, from a sequence's fits (scanimate.data.motion_history)."""

import json

import numpy as np
import pytest

from scanimate.data.motion_history import (
    history_share,
    joint_speed,
    past_poses,
    poses_at,
    subject_history,
    subject_stretches,
)
from scanimate.data.subject_dir import SubjectDir


def _sequence():
    poses = np.zeros((3, 72))
    poses[:, 3 * 4] = [0.0, 0.4, 1.0]  # the left knee bends about x
    trans = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.3, 0.0, 0.0]])
    return poses, trans, np.array([0.0, 0.2, 0.4])


def test_poses_between_frames_are_slerped_and_clamped_at_the_ends():
    poses, trans, times = _sequence()
    p, t = poses_at(poses, trans, times, np.array([-1.0, 0.1, 0.3, 0.4, 9.0]))
    np.testing.assert_allclose(p[:, 12], [0.0, 0.2, 0.7, 1.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(t[:, 0], [0.0, 0.05, 0.2, 0.3, 0.3], atol=1e-12)
    assert np.count_nonzero(np.delete(p, 12, axis=1)) == 0


def test_past_poses_look_back_by_each_lag():
    poses, trans, times = _sequence()
    p, t = past_poses(poses, trans, times, (0.2, 0.1))
    assert p.shape == (3, 2, 72) and t.shape == (3, 2, 3)
    np.testing.assert_allclose(p[:, 0, 12], [0.0, 0.0, 0.4], atol=1e-9)  # one frame back
    np.testing.assert_allclose(p[:, 1, 12], [0.0, 0.2, 0.7], atol=1e-9)  # half a frame back
    with pytest.raises(ValueError, match="positive"):
        past_poses(poses, trans, times, (0.0,))


def test_a_subjects_frames_are_timed_by_their_numbers_and_their_sequences_rate(tmp_path):
    """Frames 0, 2 and 3 of "walk" at 10 fps (frame 1 was left out) and frame 0 of "jump":
    the 0.1 s lag of frame 2 lands halfway between frames 0 and 2, and each sequence starts
    still; the translation is in centimetres, converted with the factor given."""
    frames = tmp_path / "frames"
    frames.mkdir()
    knee = {"walk_0000": 0.0, "walk_0002": 0.6, "walk_0003": 0.9, "jump_0000": 0.5}
    for fid, angle in knee.items():
        pose = np.zeros(72)
        pose[12] = angle
        np.savez(frames / f"{fid}.npz", pose=pose, transl=np.array([100.0 * angle, 0, 0]),
                 betas=np.zeros(10))
        (frames / f"{fid}.ply").write_text("ply\nformat ascii 1.0\nelement vertex 0\nend_header\n")
    meta = {"name": "s", "units": "cm", "motions": {"walk": {"fps": 10.0}}, "fps": 25.0}
    (tmp_path / "subject.json").write_text(json.dumps(meta))
    history = subject_history(tmp_path, (0.1,), metres_per_unit=0.01)
    assert set(history) == set(knee)
    pose, transl, past, past_t = history["walk_0002"]
    assert pose[12] == pytest.approx(0.6) and transl[0] == pytest.approx(0.6)
    assert past[0, 12] == pytest.approx(0.3)  # t = 0.1 s: halfway between frames 0 and 2
    assert past_t[0, 0] == pytest.approx(0.3)
    assert history["walk_0003"][2][0, 12] == pytest.approx(0.6)  # 0.1 s = one frame back
    assert history["walk_0000"][2][0, 12] == pytest.approx(0.0)
    assert history["jump_0000"][2][0, 12] == pytest.approx(0.5)  # its own start, still


def test_joint_speed_is_the_mean_turn_of_the_non_root_joints_per_second():
    a, b = np.zeros(72), np.zeros(72)
    b[12] = 0.46  # one of the 23 joints turns 0.46 rad
    b[:3] = [0.0, 3.0, 0.0]  # the root's turn does not count
    assert joint_speed(a, b, 0.5) == pytest.approx(0.46 / 23 / 0.5)


def _walk(tmp_path, knee_and_arms):
    """Frames ``walk_0000 ...`` at 10 fps with the given (knee, every other joint) angles."""
    frames = tmp_path / "frames"
    frames.mkdir()
    for i, (knee, rest) in enumerate(knee_and_arms):
        pose = np.zeros(72)
        pose[3:] = rest
        pose[12] = knee
        np.savez(frames / f"walk_{i:04d}.npz", pose=pose, transl=np.zeros(3),
                 betas=np.zeros(10))
        (frames / f"walk_{i:04d}.ply").write_text(
            "ply\nformat ascii 1.0\nelement vertex 0\nend_header\n")
    (tmp_path / "subject.json").write_text(json.dumps({"name": "s", "fps": 10.0}))
    return tmp_path


def test_a_sequence_is_cut_where_the_body_would_have_turned_too_fast(tmp_path):
    """Every joint turns 0.2 rad from frame 1 to frame 2, 0.1 s apart: 2 rad/s."""
    root = _walk(tmp_path, [(0.0, 0.0), (0.1, 0.0), (0.1, 0.2), (0.2, 0.21)])
    subject = SubjectDir.open(root)
    assert len(subject_stretches(subject, break_speed=4.0)) == 1
    assert history_share(root, (0.1,), 4.0) == (3, 4)
    cut = subject_stretches(subject, break_speed=1.0)
    assert [ids for ids, *_ in cut] == [["walk_0000", "walk_0001"], ["walk_0002", "walk_0003"]]
    assert history_share(root, (0.1,), 1.0) == (2, 4)
    assert history_share(root, (0.1,), 1.0, ["walk_0000", "walk_0001"]) == (1, 2)
    assert history_share(root, (0.05,), 4.0) == (0, 4)  # no earlier frame within 0.05 s
    history = subject_history(root, (0.1,), break_speed=1.0)
    assert history["walk_0002"][2][0, 12] == pytest.approx(0.1)  # starts still
    assert history["walk_0002"][2][0, 15] == pytest.approx(0.2)  # not at frame 1's 0.0
    assert history["walk_0003"][2][0, 15] == pytest.approx(0.2)  # follows on from frame 2
    assert subject_history(root, (0.1,))["walk_0002"][2][0, 15] == pytest.approx(0.0)


def test_a_sequence_that_played_in_a_loop_has_its_own_end_as_the_past_of_its_start(tmp_path):
    """Four frames at 10 fps, looped before frame 0 (``lead_in``): frame 0's past 0.1 s back is
    frame 3 one period (0.4 s) earlier, 0.05 s back halfway between the two."""
    root = _walk(tmp_path, [(0.0, 0.0), (0.1, 0.0), (0.2, 0.0), (0.4, 0.0)])
    assert subject_history(root, (0.1,))["walk_0000"][2][0, 12] == pytest.approx(0.0)  # still
    meta = {"name": "s", "fps": 10.0, "motions": {"walk": {"frames": 4, "fps": 10.0,
                                                            "lead_in": 4}}}
    (root / "subject.json").write_text(json.dumps(meta))
    history = subject_history(root, (0.1, 0.05, 0.2))
    assert history["walk_0000"][2][0, 12] == pytest.approx(0.4)
    assert history["walk_0000"][2][1, 12] == pytest.approx(0.2)
    assert history["walk_0000"][2][2, 12] == pytest.approx(0.2)  # frame 2, a period earlier
    assert history["walk_0001"][2][2, 12] == pytest.approx(0.4)  # frame 3, a period earlier
    assert history["walk_0002"][2][0, 12] == pytest.approx(0.1)  # within the sequence: as before
    assert history_share(root, (0.1,), 4.0) == (4, 4)
