import numpy as np
import torch

from scanimate.body.skeleton import JOINT_INDEX
from scanimate.data.motion import load_motion
from scanimate.fit.prior import (
    PosePrior,
    joint_limits,
    limit_penalty,
    mirror_poses,
    shape_penalty,
)


def test_limits_bound_the_knee_and_leave_the_root_free():
    lo, hi = (torch.as_tensor(a, dtype=torch.float32) for a in joint_limits())
    pose = torch.zeros(3, 72)
    knee = 3 * JOINT_INDEX["left_knee"]
    pose[1, knee] = -1.0  # knee bent backwards: outside
    pose[2, 0:3] = torch.tensor([3.0, -3.0, 3.0])  # any global orientation is allowed
    pen = limit_penalty(pose, lo, hi)
    assert pen[0] == 0 and pen[2] == 0
    assert abs(float(pen[1]) - (1.0 - np.radians(5)) ** 2) < 1e-5


def test_mirror_is_an_involution_that_swaps_sides():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(4, 72))
    assert np.allclose(mirror_poses(mirror_poses(p)), p)
    m = mirror_poses(p)
    left, right = JOINT_INDEX["left_elbow"], JOINT_INDEX["right_elbow"]
    assert np.allclose(m[:, 3 * right: 3 * right + 3], p[:, 3 * left: 3 * left + 3] * [1, -1, -1])


def test_shipped_prior_scores_mocap_poses_typical_and_noise_unlikely():
    prior = PosePrior.load()
    assert prior.info["frames"] > 1000 and prior.info["mirrored"]
    clip = load_motion("cmu_01_01").poses[::10]
    typical = prior.penalty(torch.as_tensor(clip, dtype=torch.float32)).mean()
    noise = torch.as_tensor(np.random.default_rng(0).normal(0, 0.6, (50, 72)),
                            dtype=torch.float32)
    assert float(typical) < 3.0 < float(prior.penalty(noise).mean())
    mean = torch.zeros(1, 72)
    cols = [c for j in range(1, 22) for c in range(3 * j, 3 * j + 3)]
    mean[0, cols] = torch.as_tensor(prior.mean)
    assert float(prior.penalty(mean)) < 1e-6


def test_shape_penalty():
    betas = torch.tensor([[1.0, 2.0], [0.0, 0.0]])
    assert torch.allclose(shape_penalty(betas, np.array([1.0, 2.0])), torch.tensor([2.0, 0.0]))
