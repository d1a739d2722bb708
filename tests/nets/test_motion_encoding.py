"""The recent-motion features and their per-point encoding (docs/method.md#recent-motion)."""

import math

import numpy as np
import pytest
import torch

from scanimate.body.skeleton import JOINT_INDEX
from scanimate.nets.motion_encoding import MOTION_DIM, MotionEncoding, motion_features
from scanimate.nets.pose_encoding import ancestor_map, joint_rotation_features


def _pose(**joints) -> torch.Tensor:
    pose = torch.zeros(1, 72)
    for name, rotvec in joints.items():
        j = 0 if name == "root" else JOINT_INDEX[name]
        pose[0, 3 * j:3 * j + 3] = torch.tensor(rotvec, dtype=torch.float32)
    return pose


def test_a_body_that_held_still_has_no_motion():
    pose = _pose(root=[0.1, 0.7, 0.0], left_knee=[0.9, 0.0, 0.0])
    transl = torch.tensor([[0.3, 1.0, -0.2]])
    out = motion_features(pose, transl, pose[:, None].repeat(1, 2, 1),
                          transl[:, None].repeat(1, 2, 1))
    assert out.shape == (1, 2, MOTION_DIM)
    assert torch.equal(out, torch.zeros_like(out))


def test_a_bent_knee_changes_only_its_own_block_by_its_feature_change():
    now, then = _pose(left_knee=[0.8, 0.0, 0.0]), _pose(left_knee=[0.3, 0.0, 0.0])
    t = torch.zeros(1, 3)
    out = motion_features(now, t, then[:, None], t[:, None])[0, 0]
    joints = out[:92].reshape(23, 4)
    k = JOINT_INDEX["left_knee"] - 1
    expected = joint_rotation_features(now)[0, k] - joint_rotation_features(then)[0, k]
    assert torch.allclose(joints[k], expected)
    assert torch.count_nonzero(joints[torch.arange(23) != k]) == 0
    assert torch.count_nonzero(out[92:]) == 0  # the root neither turned nor moved


def test_the_roots_turn_and_travel_are_seen_from_the_body_at_t():
    """The body faces +x at t (turned 90 degrees about y) and faced +z before; it walked 0.2 m
    along world +x, which is its own forward. Seen from the body at t, where it was is 0.2 m
    behind it (its -z), and it turned by a quarter turn."""
    a = math.pi / 2
    now, then = _pose(root=[0.0, a, 0.0]), _pose(root=[0.0, 0.0, 0.0])
    out = motion_features(now, torch.tensor([[0.2, 0.0, 0.0]]), then[:, None],
                          torch.zeros(1, 1, 3))[0, 0]
    turn, moved = out[92:96], out[96:]
    assert torch.allclose(turn[3], torch.tensor(math.cos(a / 2) - 1.0), atol=1e-6)
    assert torch.allclose(turn[:3].abs(), torch.tensor([0.0, math.sin(a / 2), 0.0]), atol=1e-6)
    assert torch.allclose(moved, torch.tensor([0.0, 0.0, -0.2]), atol=1e-6)


def test_the_local_encoding_masks_joint_changes_like_the_pose_and_gives_the_root_to_all():
    pose_map = ancestor_map(levels=4, sees="ancestors")
    enc = MotionEncoding(2)
    motion = torch.randn(1, 2, MOTION_DIM)
    w = torch.zeros(1, 2, 24)
    w[0, 0, JOINT_INDEX["left_knee"]] = 1.0
    w[0, 1, JOINT_INDEX["right_wrist"]] = 1.0
    out = enc(motion, 2, w @ pose_map).reshape(1, 2, 2, MOTION_DIM)
    assert enc.out_dim == 2 * MOTION_DIM
    knee, hip = JOINT_INDEX["left_knee"] - 1, JOINT_INDEX["left_hip"] - 1
    m = (w @ pose_map)[0]  # (2, 23)
    joints = out[..., :92].reshape(1, 2, 2, 23, 4)
    knee_change = motion[0, :, :92].reshape(2, 23, 4)[:, knee]
    assert torch.allclose(joints[0, 0, :, knee], m[0, knee] * knee_change)
    assert m[0, hip] > 0 and m[1, knee] == 0
    assert torch.count_nonzero(joints[0, 1, :, knee]) == 0  # a wrist point does not see the knee
    assert torch.equal(out[0, 0, :, 92:], motion[0, :, 92:])  # the root, unmasked, for both
    assert torch.equal(out[0, 1, :, 92:], motion[0, :, 92:])
    glob = MotionEncoding(2)(motion, 2)
    assert torch.equal(glob[0, 0], glob[0, 1]) and torch.equal(glob[0, 0], motion[0].flatten())


def test_the_encoding_refuses_a_motion_of_the_wrong_shape():
    with pytest.raises(ValueError, match="motion must be"):
        MotionEncoding(2)(torch.zeros(1, 1, MOTION_DIM), 3)
    with pytest.raises(ValueError, match="at least one lag"):
        MotionEncoding(0)


def test_motion_features_match_per_lag_and_per_frame_calls():
    g = torch.Generator().manual_seed(0)
    pose, past = 0.3 * torch.randn(3, 72, generator=g), 0.3 * torch.randn(3, 2, 72, generator=g)
    t, past_t = torch.randn(3, 3, generator=g), torch.randn(3, 2, 3, generator=g)
    whole = motion_features(pose, t, past, past_t)
    for b in range(3):
        for lag in range(2):
            one = motion_features(pose[b:b + 1], t[b:b + 1], past[b:b + 1, lag:lag + 1],
                                  past_t[b:b + 1, lag:lag + 1])
            np.testing.assert_allclose(whole[b, lag].numpy(), one[0, 0].numpy(), atol=1e-6)
