"""BVH parsing, forward kinematics and retargeting onto the 24 SMPL joints."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from scanimate.body import lbs
from scanimate.body.loaders import load_body_model
from scanimate.body.skeleton import JOINT_INDEX, PARENTS
from scanimate.data.bvh import BVHData, parse_bvh, read_bvh, rest_positions, world_pose
from scanimate.data.motion import builtin_motion_path
from scanimate.data.retarget import load_joint_map, retarget_bvh, rotation_between
from scanimate.errors import InputError

TINY = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 2 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
  JOINT Leg
  {
    OFFSET 1 0 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT Foot
    {
      OFFSET 0 -3 0
      CHANNELS 1 Zrotation
      End Site
      {
        OFFSET 0 0 1
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 0 0 0 0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 90 90 0 0 0 90 0
"""

# SMPL bones checked against the BVH (the key test): limbs, spine and neck
CHECKED_BONES = [
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("spine1", "spine2"), ("spine2", "spine3"), ("spine3", "neck"), ("neck", "head"),
]


def test_tiny_hierarchy_and_channels():
    bvh = parse_bvh(TINY)
    assert bvh.names == ["Hips", "Chest", "Leg", "Foot"]
    assert bvh.parents.tolist() == [-1, 0, 0, 2]
    assert bvh.channels[0][3:] == ("Zrotation", "Xrotation", "Yrotation")
    assert bvh.num_frames == 2 and bvh.fps == pytest.approx(25.0)
    np.testing.assert_allclose(bvh.end_sites[1], [0, 1, 0])
    np.testing.assert_allclose(rest_positions(bvh), [[0, 0, 0], [0, 2, 0], [1, 0, 0], [1, -3, 0]])
    np.testing.assert_allclose(bvh.root_positions[1], [1, 2, 3])
    assert bvh.rotations.shape == (2, 4, 3, 3) and bvh.translations.shape == (2, 4, 3)


def test_tiny_forward_kinematics_by_hand():
    bvh = parse_bvh(TINY)
    rot, pos = world_pose(bvh)
    np.testing.assert_allclose(rot[0], np.broadcast_to(np.eye(3), (4, 3, 3)), atol=1e-12)
    # frame 1: root at (1,2,3) turned 90 deg about z (x -> y, y -> -x)
    np.testing.assert_allclose(pos[1, 0], [1, 2, 3], atol=1e-12)
    np.testing.assert_allclose(pos[1, 1], [-1, 2, 3], atol=1e-12)  # chest: Rz (0,2,0) = (-2,0,0)
    np.testing.assert_allclose(pos[1, 2], [1, 3, 3], atol=1e-12)  # leg: Rz (1,0,0) = (0,1,0)
    # leg: Z=0, Y=0, X=90 so Rx(90) (0,-3,0) = (0,0,-3); Rz leaves z alone
    np.testing.assert_allclose(pos[1, 3], [1, 3, 0], atol=1e-12)
    # chest: channels X Y Z = 90 90 0 -> R = Rx(90) Ry(90); end site (0,1,0) -> (0,0,1)
    end = pos[1, 1] + rot[1, 1] @ bvh.end_sites[1]
    np.testing.assert_allclose(end, [-1, 2, 4], atol=1e-12)
    expected = Rotation.from_euler("XYZ", [90, 90, 0], degrees=True).as_matrix()
    np.testing.assert_allclose(bvh.rotations[1, 1], expected, atol=1e-12)
    # foot: 90 deg about its z, composed under the leg's and root's rotations
    np.testing.assert_allclose(rot[1, 3], rot[1, 2] @ bvh.rotations[1, 3], atol=1e-12)


@pytest.mark.parametrize(
    "text, words",
    [
        (TINY.replace("Frames: 2", "Frames: 5"), "truncated"),  # 3 short: more than the slack
        (TINY + "0 0 0 0 0 0 0 0 0 0 0 0 0\n" * 3, "malformed"),  # 3 lines too many
        (TINY.replace("1 2 3 90", "1 2 3 ninety"), "not a number"),
        (TINY.replace("1 2 3 90", "1 2 nan 90"), "NaN"),
        (TINY.replace("1 2 3 90 0 0 90", "1 2 3 90 0 0"), "values"),
        (TINY.replace("OFFSET 0 2 0", "OFFSET 0 2"), "bad number"),
        (TINY.replace("Zrotation\n", "Wrotation\n"), "unknown channel"),
        (TINY.replace("Frame Time: 0.04", "Frame Time: 0"), "Frame Time"),
        (TINY.split("MOTION")[0], "no MOTION"),
        (TINY.replace("JOINT Leg", "JOINT Chest"), "duplicate"),
        ("", "no MOTION"),
    ],
)
def test_malformed_bvh_raises_input_error(text, words):
    with pytest.raises(InputError, match=words):
        parse_bvh(text, "x.bvh")


def test_read_bvh_missing_and_truncated_file(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_bvh(tmp_path / "nope.bvh")
    text = builtin_motion_path("cmu_01_01").read_text()
    cut = tmp_path / "cut.bvh"
    cut.write_text(text[: len(text) // 2])
    with pytest.raises(InputError, match="cut.bvh"):
        read_bvh(cut)


TOKENS = ["nan", "inf", "1e999", "x", "{", "}", "JOINT", "End", "Site", "OFFSET", "CHANNELS",
          "MOTION", "Frames:", "3", "-", "", "\n", "ROOT", "7 7 7"]


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    cut=st.integers(0, len(TINY)),
    edits=st.lists(st.tuples(st.integers(0, len(TINY)), st.integers(0, 6),
                             st.sampled_from(TOKENS)), max_size=4),
    truncate=st.booleans(),
)
def test_fuzz_parser_parses_or_raises_input_error(cut, edits, truncate):
    text = TINY
    for pos, drop, word in edits:
        text = text[:pos] + word + text[pos + drop:]
    if truncate:
        text = text[:cut]
    try:
        bvh = parse_bvh(text)
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    assert isinstance(bvh, BVHData)
    assert bvh.rotations.shape == (bvh.num_frames, bvh.num_joints, 3, 3)
    assert np.all(np.isfinite(bvh.rotations)) and np.all(np.isfinite(bvh.translations))


# ---------------------------------------------------------------------------- retargeting
@pytest.fixture(scope="module")
def cmu_clip():
    bvh = read_bvh(builtin_motion_path("cmu_01_01"))
    every10 = replace(bvh, rotations=bvh.rotations[::10], translations=bvh.translations[::10],
                      frame_time=bvh.frame_time * 10)
    rest = load_body_model("anny24-small").shape(dtype=torch.float64)[1][0].numpy()
    poses, transl, scale = retarget_bvh(every10, rest)
    _, posed = lbs.pose_transforms(torch.as_tensor(poses), torch.as_tensor(rest), PARENTS)
    return every10, rest, poses, transl, scale, posed.numpy() + transl[:, None]


def max_bone_angle(clip) -> dict[str, float]:
    """Largest angle (degrees) between each checked SMPL bone and its BVH bone over the clip."""
    bvh, _, _, _, _, joints = clip
    names = load_joint_map().joints
    _, bvh_pos = world_pose(bvh)
    out = {}
    for a, c in CHECKED_BONES:
        ours = joints[:, JOINT_INDEX[c]] - joints[:, JOINT_INDEX[a]]
        theirs = bvh_pos[:, bvh.index(names[c])] - bvh_pos[:, bvh.index(names[a])]
        out[f"{a}->{c}"] = largest_angle(ours, theirs)
    return out


def largest_angle(ours: np.ndarray, theirs: np.ndarray) -> float:
    """Largest angle (degrees) between matching rows of two (T, 3) arrays of bone vectors."""
    cos = np.sum(ours * theirs, -1) / np.linalg.norm(ours, axis=-1)
    cos /= np.linalg.norm(theirs, axis=-1)
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))).max())


def test_retargeted_bones_follow_the_bvh(cmu_clip):
    angles = max_bone_angle(cmu_clip)
    print("max bone-direction angle (deg):", max(angles.values()), angles)
    assert max(angles.values()) < 10.0, angles


def test_retargeted_motion_is_well_formed(cmu_clip):
    bvh, rest, poses, transl, scale, joints = cmu_clip
    assert poses.shape == (bvh.num_frames, 72) and transl.shape == (bvh.num_frames, 3)
    assert np.all(np.isfinite(poses)) and np.all(np.isfinite(transl))
    assert 0.04 < scale < 0.08  # cgspeed units are about 5.8 cm
    # the hip midpoint follows the scaled BVH hips: pelvis_world = J0 + transl convention
    _, bvh_pos = world_pose(bvh)
    hips = bvh_pos[:, [bvh.index("LeftUpLeg"), bvh.index("RightUpLeg")]].mean(1) * scale
    np.testing.assert_allclose(joints[:, [1, 2]].mean(1), hips, atol=1e-6)
    # BVH floor (y = 0) is the body's floor: the toes touch it
    feet_y = joints[:, [JOINT_INDEX["left_foot"], JOINT_INDEX["right_foot"]], 1]
    assert -0.05 < feet_y.min() < 0.1
    # frame 0 of cgspeed files is near a T-pose: hips, knees and elbows almost straight
    angle0 = np.degrees(np.linalg.norm(poses[0].reshape(24, 3), axis=1))
    assert angle0[[4, 5, 18, 19]].max() < 10


def test_unknown_map_joint_raises(cmu_clip):
    bvh, rest = cmu_clip[0], cmu_clip[1]
    bad = {"joints": {"pelvis": "Hips", "left_hip": "NoSuchJoint"}}
    with pytest.raises(InputError, match="NoSuchJoint"):
        retarget_bvh(bvh, rest, bad, source="clip.bvh")
    with pytest.raises(InputError, match="unknown SMPL"):
        load_joint_map({"joints": {"pelvis": "Hips", "left_pinky": "X"}})
    with pytest.raises(InputError, match="pelvis"):
        load_joint_map({"joints": {"left_hip": "LeftUpLeg"}})


def test_rotation_between_handles_opposite_and_batches():
    a = np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 1.0]])
    b = np.array([[0, 3.0, 0], [0, -1.0, 0], [0, 0, 5.0]])
    rot = rotation_between(a, b)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
    np.testing.assert_allclose((rot @ a[..., None])[..., 0] / np.linalg.norm(a, axis=1)[:, None],
                               b / np.linalg.norm(b, axis=1)[:, None], atol=1e-12)


def test_joint_map_axes_undo_a_rotated_bvh_world(cmu_clip):
    bvh, rest, poses, transl = cmu_clip[:4]
    z_up = Rotation.from_euler("x", 90, degrees=True).as_matrix()  # the same clip, z up
    turned = replace(bvh, offsets=bvh.offsets @ z_up.T, rotations=z_up @ bvh.rotations @ z_up.T,
                     translations=bvh.translations @ z_up.T)
    jmap = {"joints": load_joint_map().joints, "axes": z_up.T.tolist()}
    poses2, transl2, _ = retarget_bvh(turned, rest, jmap)
    np.testing.assert_allclose(poses2, poses, atol=1e-9)
    np.testing.assert_allclose(transl2, transl, atol=1e-9)
    with pytest.raises(InputError, match="axes"):
        load_joint_map({"joints": {"pelvis": "Hips"}, "axes": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]})
