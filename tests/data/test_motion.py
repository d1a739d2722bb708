"""Motion clips: AMASS/SMPL-H/X npz, CAPE frames, BVH via retargeting, resampling, errors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from scanimate.body.loaders import load_body_model
from scanimate.data.motion import (
    Motion,
    builtin_motion_path,
    load_motion,
    resample,
    slerp_quaternions,
    to_y_up,
)
from scanimate.errors import InputError

RNG = np.random.default_rng(0)


@pytest.fixture(scope="module")
def small_body():
    return load_body_model("anny24-small")


def random_poses(n: int, width: int = 72) -> np.ndarray:
    return RNG.normal(scale=0.3, size=(n, width))


def test_amass_round_trip(tmp_path):
    poses, trans = random_poses(10), RNG.normal(size=(10, 3))
    path = tmp_path / "walk_poses.npz"
    np.savez(path, poses=poses, trans=trans, mocap_framerate=np.array(120.0), betas=np.zeros(16))
    motion = load_motion(path)
    assert isinstance(motion, Motion) and len(motion) == 10
    assert motion.poses.shape == (10, 72) and motion.trans.shape == (10, 3)
    assert motion.fps == 120.0 and motion.name == "walk_poses" and motion.source == "amass"
    np.testing.assert_allclose(motion.poses, poses)
    np.testing.assert_allclose(motion.trans, trans)
    half = load_motion(path, fps=60)
    assert half.fps == 60 and len(half) == 5
    np.testing.assert_allclose(half.trans, trans[::2])


def test_amass_frame_rate_key_variants(tmp_path):
    path = tmp_path / "a.npz"
    np.savez(path, poses=random_poses(4), trans=np.zeros((4, 3)), mocap_frame_rate=50.0)
    assert load_motion(path).fps == 50.0
    np.savez(path, poses=random_poses(4), trans=np.zeros((4, 3)))
    with pytest.warns(UserWarning, match="30 fps"):
        assert load_motion(path).fps == 30.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_motion(path, fps=25).fps == 25.0  # the capture rate, no warning


@pytest.mark.parametrize("width", [156, 165])
def test_smplh_and_smplx_layouts_keep_body_and_zero_hands(tmp_path, width):
    poses = random_poses(6, width)
    path = tmp_path / "h.npz"
    np.savez(path, poses=poses, trans=np.zeros((6, 3)), mocap_framerate=30)
    motion = load_motion(path)
    assert motion.poses.shape == (6, 72)
    np.testing.assert_allclose(motion.poses[:, :66], poses[:, :66])
    assert np.all(motion.poses[:, 66:] == 0)


def test_root_orient_pose_body_layout(tmp_path):
    root, body = random_poses(3, 3), random_poses(3, 63)
    path = tmp_path / "x.npz"
    np.savez(path, root_orient=root, pose_body=body, trans=np.zeros((3, 3)), mocap_frame_rate=60)
    motion = load_motion(path)
    np.testing.assert_allclose(motion.poses[:, :3], root)
    np.testing.assert_allclose(motion.poses[:, 3:66], body)


def test_cape_frame_folder_sorted_by_name(tmp_path):
    folder = tmp_path / "longshort_flying_eagle"
    folder.mkdir()
    poses, trans = random_poses(5), RNG.normal(size=(5, 3))
    for i in (3, 0, 4, 1, 2):
        np.savez(folder / f"frame.{i:06d}.npz", pose=poses[i], transl=trans[i],
                 v_posed=np.zeros((10, 3)))
    (folder / "notes.txt").write_text("ignored")
    motion = load_motion(folder)
    assert len(motion) == 5 and motion.fps == 30.0 and motion.source == "cape"
    assert motion.name == "longshort_flying_eagle"
    np.testing.assert_allclose(motion.poses, poses)
    np.testing.assert_allclose(motion.trans, trans)
    assert load_motion(folder, fps=60).fps == 60.0
    one = load_motion(folder / "frame.000002.npz")
    assert len(one) == 1 and one.source == "cape"
    np.testing.assert_allclose(one.poses[0], poses[2])


def test_resample_changes_frame_count_and_slerps():
    n = 11
    motion = Motion(random_poses(n), RNG.normal(size=(n, 3)), fps=30.0)
    up = resample(motion, 60.0)
    assert len(up) == 2 * n - 1 and up.fps == 60.0
    down = resample(motion, 15.0)
    assert len(down) == (n - 1) // 2 + 1
    np.testing.assert_allclose(down.trans, motion.trans[::2])
    same = Rotation.from_rotvec(down.poses.reshape(-1, 3)) * Rotation.from_rotvec(
        motion.poses[::2].reshape(-1, 3)).inv()
    assert np.abs(same.magnitude()).max() < 1e-9
    assert resample(up, 30.0).poses.shape == motion.poses.shape


def test_slerp_midpoint_is_exact_and_takes_the_short_arc():
    poses = np.zeros((2, 72))
    poses[1, 15:18] = [0, 0, np.pi / 2]  # joint 5: 90 deg about z
    poses[0, 30:33] = [0, 0, np.deg2rad(170)]  # joint 10: 170 deg -> -170 deg about z
    poses[1, 30:33] = [0, 0, np.deg2rad(-170)]
    motion = Motion(poses, np.array([[0, 0, 0], [2.0, 4.0, -2.0]]), fps=10.0)
    mid = resample(motion, 20.0)
    assert len(mid) == 3
    np.testing.assert_allclose(mid.poses[1, 15:18], [0, 0, np.pi / 4], atol=1e-12)
    assert Rotation.from_rotvec(mid.poses[1, 30:33]).magnitude() == pytest.approx(np.pi)
    np.testing.assert_allclose(mid.trans[1], [1.0, 2.0, -1.0])
    q = slerp_quaternions(np.array([0, 0, 0, 1.0]), np.array([0, 0, 0, 1.0]), 0.3)
    np.testing.assert_allclose(q, [0, 0, 0, 1.0])


def test_slice():
    motion = Motion(random_poses(10), np.zeros((10, 3)), fps=30.0, name="m")
    part = motion.slice(2, 9, 3)
    assert len(part) == 3 and part.fps == 10.0 and part.name == "m"
    np.testing.assert_allclose(part.poses, motion.poses[2:9:3])


def test_to_y_up_turns_an_upright_z_up_body_upright():
    poses = np.zeros((1, 72))
    poses[0, :3] = [np.pi / 2, 0, 0]  # AMASS: the y-up body stood up in a z-up world
    j0 = np.array([0.0, 0.1, 0.0])
    motion = to_y_up(Motion(poses, np.array([[1.0, 2.0, 0.9]]), fps=30), j0)
    assert Rotation.from_rotvec(motion.poses[0, :3]).magnitude() == pytest.approx(0, abs=1e-9)
    pelvis = j0 + motion.trans[0]
    np.testing.assert_allclose(pelvis, [1.0, 0.9, -2.1], atol=1e-12)


def test_builtin_cmu_clips(small_body):
    for name in ("cmu_01_01", "cmu_01_03"):
        assert builtin_motion_path(name).is_file()
    assert (builtin_motion_path("cmu_01_01").parent / "ATTRIBUTION.md").is_file()
    motion = load_motion("cmu_01_01", body=small_body, fps=30)
    assert motion.source == "bvh" and motion.name == "01_01"
    assert load_motion("cmu_01_01", body=small_body).fps == 120.0  # 1 / 0.0083333, snapped
    assert motion.fps == 30 and len(motion) == (2752 - 1) // 4 + 1
    assert np.all(np.isfinite(motion.poses))
    with pytest.raises(InputError, match="unknown built-in"):
        builtin_motion_path("cmu_99_99")


# ---------------------------------------------------------------------------------- errors
def _npz(tmp_path, **arrays):
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    "arrays, words",
    [
        ({"poses": np.full((3, 72), np.nan), "trans": np.zeros((3, 3))}, "NaN"),
        ({"poses": np.zeros((3, 72)), "trans": np.full((3, 3), np.inf)}, "NaN"),
        ({"poses": np.zeros((3, 70)), "trans": np.zeros((3, 3))}, "70"),
        ({"poses": np.zeros((3, 72)), "trans": np.zeros((4, 3))}, "trans"),
        ({"poses": np.zeros((0, 72)), "trans": np.zeros((0, 3))}, "no frames"),
        ({"pose": np.zeros(69), "transl": np.zeros(3)}, "69"),
        ({"betas": np.zeros(10)}, "neither"),
        ({"poses": np.zeros((3, 72)), "trans": np.zeros((3, 3)), "mocap_framerate": -1}, "rate"),
    ],
)
def test_bad_npz_raises_input_error(tmp_path, arrays, words):
    path = _npz(tmp_path, **arrays)
    with pytest.raises(InputError, match=words) as info:
        load_motion(path, fps=30)
    assert "bad.npz" in str(info.value)


def test_missing_corrupt_and_unsupported_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_motion(tmp_path / "nope.npz")
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04" + bytes(range(256)) * 4)
    with pytest.raises(InputError, match="cannot read"):
        load_motion(corrupt)
    good = _npz(tmp_path, poses=np.zeros((3, 72)), trans=np.zeros((3, 3)))
    half = tmp_path / "half.npz"
    half.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(InputError, match="cannot read"):
        load_motion(half)
    other = tmp_path / "motion.fbx"
    other.write_text("x")
    with pytest.raises(InputError, match="unsupported"):
        load_motion(other)
    empty = tmp_path / "empty_folder"
    empty.mkdir()
    with pytest.raises(InputError, match="no frames"):
        load_motion(empty)


def test_bvh_errors(tmp_path, small_body):
    text = builtin_motion_path("cmu_01_01").read_text()
    zero = tmp_path / "zero.bvh"
    header = text.split("MOTION")[0]
    zero.write_text(header + "MOTION\nFrames: 0\nFrame Time: 0.01\n")
    with pytest.raises(InputError, match="no frames"):
        load_motion(zero, body=small_body)
    renamed = tmp_path / "renamed.bvh"
    lines = text.split("MOTION")[1].splitlines()[3:5]
    renamed.write_text(header.replace("LeftForeArm", "LeftElbow")
                       + "MOTION\nFrames: 2\nFrame Time: 0.01\n" + "\n".join(lines) + "\n")
    with pytest.raises(InputError, match="LeftForeArm"):
        load_motion(renamed, body=small_body)
    # the same file with a map for its names loads
    from scanimate.data.retarget import load_joint_map

    names = dict(load_joint_map().joints, left_elbow="LeftElbow")
    motion = load_motion(renamed, body=small_body, joint_map={"joints": names})
    assert len(motion) == 2 and motion.fps == pytest.approx(100)
