"""Procedural motions and motion files."""

import argparse

import numpy as np
import pytest
import torch

from scanimate.body import load_body_model
from scanimate.body.skeleton import JOINT_INDEX as JI
from scanimate.errors import ConfigError
from scanimate.synth import motions as M
from scanimate.synth.subject import PRESETS, make_config

WIDE = {"sidestep": 12, "wide_squat": 10, "lunge": 12, "dance": 12}
"""The wide-stance motions of issue 29 and their frame counts in the loose presets."""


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


@pytest.fixture(scope="module")
def rest_joints():
    body = load_body_model("anny24-small")
    return body.shape(np.zeros(body.num_betas), dtype=torch.float64)[1][0].numpy()


def _played(name, n, rest_joints):
    """World joints (N, 24, 3) of a procedural clip put on the floor as synthesis does."""
    clip = M.procedural_clip(name, n, 0.9)
    joints = M.posed_joints(clip.poses, rest_joints)
    trans = M.ground(clip.poses, clip.trans, joints, rest_joints)
    trans = M.plant(name, trans, rest_joints)
    return clip, joints + trans[:, None], trans


def _thigh_angle(world):
    """(N,) degrees between the two thighs (hip -> knee)."""
    left = world[:, JI["left_knee"]] - world[:, JI["left_hip"]]
    right = world[:, JI["right_knee"]] - world[:, JI["right_hip"]]
    cos = (left * right).sum(1) / np.linalg.norm(left, axis=1) / np.linalg.norm(right, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _foot_heights(world, rest_joints):
    """(N, 2) height of the lowest ankle/foot joint of the left and right foot above the one
    that :func:`M.ground` keeps at its rest height (metres; 0: standing on the floor)."""
    low = rest_joints[[JI["left_ankle"], JI["left_foot"]], 1].min() - 0.9  # floor_height 0.9
    return np.stack([world[:, [JI[f"{s}_ankle"], JI[f"{s}_foot"]], 1].min(1) - low
                     for s in ("left", "right")], 1)


@pytest.mark.parametrize("name", sorted(WIDE))
def test_wide_stance_motions_part_the_legs_on_the_floor(name, rest_joints):
    n = WIDE[name]
    clip, world, trans = _played(name, n, rest_joints)
    assert np.isfinite(clip.poses).all() and np.isfinite(trans).all()
    rest_angle = _thigh_angle(rest_joints[None])[0]
    angle = _thigh_angle(world)
    # parted by at least 2 x 20 degrees more than at rest, in half of the frames or more
    assert (angle > rest_angle + 40).mean() >= 0.5, angle
    peak = int(np.argmax(angle))
    heights = _foot_heights(world, rest_joints)
    assert np.allclose(heights.min(1), 0.0, atol=1e-9)  # always a foot on the floor
    assert ((angle > rest_angle + 40) & (heights.max(1) < 0.015)).any()  # wide, both feet down
    leg = np.linalg.norm(rest_joints[JI["left_ankle"]] - rest_joints[JI["left_hip"]])
    hips = world[:, JI["left_hip"]] - world[:, JI["right_hip"]]
    ankles = world[:, JI["left_ankle"]] - world[:, JI["right_ankle"]]
    if name == "lunge":  # one leg forwards and bent, the other behind
        front = "left" if ankles[peak, 2] > 0 else "right"
        back = "right" if front == "left" else "left"
        assert abs(ankles[peak, 2]) > 0.8 * leg
        assert clip.poses[peak].reshape(24, 3)[JI[f"{front}_knee"], 0] > np.radians(60)
        assert world[peak, JI[f"{back}_knee"], 2] < world[peak, JI[f"{back}_hip"], 2]
        assert trans[:, 2].max() - trans[0, 2] > 0.3  # the body follows the front foot
    else:  # feet apart sideways: both hips abducted >= 20 degrees
        spread = np.abs(ankles[:, 0]) - np.abs(hips[:, 0])
        assert spread.max() > 2 * leg * np.sin(np.radians(20))


def test_planted_feet_do_not_slide_and_sidestep_travels(rest_joints):
    clip, world, trans = _played("sidestep", 24, rest_joints)
    assert np.ptp(trans[:, 0]) > 0.4 and np.ptp(trans[:, 2]) < 0.02  # it moves sideways
    phases = (np.arange(24) + 0.3) / 24
    for k in range(23):
        between = {M.STANCE["sidestep"](p) for p in np.linspace(phases[k], phases[k + 1], 9)}
        for foot in ("left", "right"):
            if between <= {foot, "both"}:  # this foot stays down from sample k to k + 1
                step = world[k + 1, JI[f"{foot}_ankle"]] - world[k, JI[f"{foot}_ankle"]]
                assert np.abs(step[[0, 2]]).max() < 0.01
    still = M.plant("walk", trans, rest_joints)  # motions without a stance are left alone
    assert np.array_equal(still, trans)


def test_wide_motions_only_in_the_loose_presets():
    for name in ("loose", "loose-skirt", "loose-trousers"):
        preset = PRESETS[name]
        assert {"sidestep", "wide_squat"} <= {m for m, _ in preset.train}
        assert {"lunge", "dance"} <= {m for m, _ in preset.extrap}
        assert {m: n for m, n in preset.train + preset.extrap if m in WIDE} == WIDE
    for name in ("default", "tiny"):
        assert not {m for m, _ in PRESETS[name].train + PRESETS[name].extrap} & set(WIDE)


def test_synth_accepts_and_lists_the_wide_motions():
    from scanimate.synth import command

    cfg = make_config("tiny", motions="sidestep,wide_squat:4", extrap_motions="lunge,dance:3")
    assert cfg.train == (("sidestep", 5), ("wide_squat", 4))
    assert cfg.extrap == (("lunge", 3), ("dance", 3))
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    text = " ".join(parser.format_help().split())
    assert all(name in text for name in WIDE)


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
