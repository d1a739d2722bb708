"""Kinematics and skinning functions against naive loop references."""

import numpy as np
import pytest
import torch

from scanimate.body import lbs
from scanimate.body.skeleton import PARENTS, vitruvian_pose


def _random_setup(batch=3, n=50, seed=0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    joints = torch.randn(24, 3, generator=g, dtype=dtype) * 0.3
    pose = torch.randn(batch, 72, generator=g, dtype=dtype) * 0.4
    points = torch.randn(n, 3, generator=g, dtype=dtype) * 0.5
    logits = torch.randn(n, 24, generator=g, dtype=dtype) * 2
    weights = torch.softmax(logits, dim=-1)
    return joints, pose, points, weights


def _naive_world(pose, joints):
    """Loop-based forward kinematics for one pose: (24, 4, 4)."""
    rots = [lbs.axis_angle_to_matrix(pose.reshape(24, 3)[j]) for j in range(24)]
    world = []
    for j in range(24):
        local = torch.eye(4, dtype=pose.dtype)
        local[:3, :3] = rots[j]
        local[:3, 3] = joints[j] - (joints[PARENTS[j]] if j > 0 else 0)
        world.append(local if j == 0 else world[PARENTS[j]] @ local)
    return torch.stack(world)


def test_forward_kinematics_matches_naive_loop():
    joints, pose, _, _ = _random_setup()
    transforms, posed = lbs.forward_kinematics(lbs.pose_to_matrices(pose), joints, PARENTS)
    for b in range(pose.shape[0]):
        ref = _naive_world(pose[b], joints)
        assert torch.allclose(posed[b], ref[:, :3, 3], atol=1e-12)
        # A_j = G_j [I | -J_j]
        unrest = torch.eye(4, dtype=torch.float64).repeat(24, 1, 1)
        unrest[:, :3, 3] = -joints
        assert torch.allclose(transforms[b], ref @ unrest, atol=1e-12)


def test_lbs_matches_naive_sum():
    joints, pose, points, weights = _random_setup()
    transforms, _ = lbs.pose_transforms(pose, joints, PARENTS)
    out = lbs.lbs(points, weights, transforms)
    for b in range(pose.shape[0]):
        for i in range(0, points.shape[0], 7):
            m = sum(weights[i, j] * transforms[b, j] for j in range(24))
            ref = m[:3, :3] @ points[i] + m[:3, 3]
            assert torch.allclose(out[b, i], ref, atol=1e-12)


def test_rest_pose_is_identity():
    joints, _, points, weights = _random_setup()
    zero = torch.zeros(2, 72, dtype=torch.float64)
    transforms, posed = lbs.pose_transforms(zero, joints, PARENTS)
    eye = torch.eye(4, dtype=torch.float64).expand_as(transforms)
    assert torch.equal(transforms, eye)
    assert torch.equal(lbs.lbs(points, weights, transforms)[0], points)
    assert torch.allclose(posed[0], joints)


@pytest.mark.parametrize("dtype,tol", [(torch.float64, 1e-10), (torch.float32, 1e-5)])
def test_lbs_then_inverse_lbs_is_identity(dtype, tol):
    joints, pose, points, weights = _random_setup(dtype=dtype)
    transforms = lbs.bone_transforms(pose, joints, PARENTS, torch.as_tensor(vitruvian_pose()))
    posed = lbs.lbs(points, weights, transforms)
    back = lbs.inverse_lbs(posed, weights, transforms)
    assert (back - points).abs().max() < tol


def test_normals_round_trip_and_unit_length():
    joints, pose, points, weights = _random_setup()
    normals = torch.nn.functional.normalize(points, dim=-1)
    transforms, _ = lbs.pose_transforms(pose, joints, PARENTS)
    posed = lbs.lbs_normals(normals, weights, transforms)
    assert torch.allclose(posed.norm(dim=-1), torch.ones(()).double())
    back = lbs.inverse_lbs_normals(posed, weights, transforms)
    assert torch.allclose(back, normals.expand_as(back), atol=1e-10)


def test_bone_transforms_relative_to_canonical():
    joints, pose, points, weights = _random_setup()
    canon = torch.as_tensor(vitruvian_pose())
    at_canon = lbs.bone_transforms(canon[None].repeat(2, 1), joints, PARENTS, canon)
    assert torch.allclose(at_canon, torch.eye(4, dtype=torch.float64).expand_as(at_canon),
                          atol=1e-12)
    # rest -> canonical -> pose equals rest -> pose
    t_rest, _ = lbs.pose_transforms(pose, joints, PARENTS)
    t_canon, _ = lbs.pose_transforms(canon[None].expand(pose.shape[0], -1), joints, PARENTS)
    t_rel = lbs.bone_transforms(pose, joints, PARENTS, canon)
    assert torch.allclose(t_rel @ t_canon, t_rest, atol=1e-12)


def test_vitruvian_pose_spreads_legs():
    joints = torch.zeros(24, 3, dtype=torch.float64)
    joints[4] = torch.tensor([0.1, -0.5, 0.0])  # left knee below left hip
    joints[1] = torch.tensor([0.1, 0.0, 0.0])
    _, posed = lbs.pose_transforms(torch.as_tensor(vitruvian_pose())[None], joints, PARENTS)
    offset = posed[0, 4] - posed[0, 1]
    angle = np.degrees(np.arctan2(offset[0].item(), -offset[1].item()))
    assert angle == pytest.approx(25.0, abs=1e-9)  # left leg turned outwards (+x)


def test_global_removal_round_trip():
    g = torch.Generator().manual_seed(3)
    points = torch.randn(2, 10, 3, generator=g, dtype=torch.float64)
    orient = torch.randn(2, 3, generator=g, dtype=torch.float64)
    root = torch.randn(2, 3, generator=g, dtype=torch.float64)
    transl = torch.randn(2, 3, generator=g, dtype=torch.float64)
    world = lbs.apply_global(points, orient, root, transl)
    assert torch.allclose(lbs.remove_global(world, orient, root, transl), points, atol=1e-12)
    # the root joint itself moves by the translation only
    moved = lbs.apply_global(root[:, None], orient, root, transl)
    assert torch.allclose(moved[:, 0], root + transl, atol=1e-12)


def test_global_orientation_matches_posing_root():
    """apply_global with joint 0's rotation equals posing with that rotation in the pose."""
    joints, pose, points, weights = _random_setup(batch=2)
    no_root = pose.clone()
    no_root[:, :3] = 0
    t_full, _ = lbs.pose_transforms(pose, joints, PARENTS)
    t_local, _ = lbs.pose_transforms(no_root, joints, PARENTS)
    full = lbs.lbs(points, weights, t_full)
    local = lbs.lbs(points, weights, t_local)
    root = joints[0].expand(2, 3)
    assert torch.allclose(lbs.apply_global(local, pose[:, :3], root, torch.zeros(2, 3).double()),
                          full, atol=1e-10)
