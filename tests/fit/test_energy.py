import numpy as np
import torch

from scanimate.fit import energy as E


def test_fit_body_poses_like_the_full_model(small_body):
    fb = E.FitBody.from_model(small_body, count=500)
    rng = np.random.default_rng(1)
    pose = torch.as_tensor(rng.normal(0, 0.3, (2, 72)), dtype=torch.float32)
    betas = torch.as_tensor(rng.normal(0, 1, (2, small_body.num_betas)), dtype=torch.float32)
    transl = torch.tensor([[0.1, 0.2, 0.3], [0.0, -0.1, 0.0]])
    pts, normals, joints = fb.pose(pose, betas, transl)
    full = small_body.forward(pose, betas[:1], transl)  # betas shared per call: check row 0
    assert torch.allclose(pts[0], full.vertices[0, fb.index], atol=1e-5)
    assert torch.allclose(joints[0], full.joints[0], atol=1e-5)
    assert torch.allclose(normals.norm(dim=-1), torch.ones(2, 500), atol=1e-5)
    assert len(np.unique(fb.index)) == 500


def test_spread_subset_covers_the_points():
    pts = np.random.default_rng(0).random((2000, 3))
    idx = E.spread_subset(pts, 100)
    from pykdtree.kdtree import KDTree

    gap, _ = KDTree(pts[idx]).query(pts, k=1)
    rand = np.random.default_rng(1).choice(2000, 100, replace=False)
    gap_rand, _ = KDTree(pts[rand]).query(pts, k=1)
    assert gap.max() < gap_rand.max()


def _plane(n=4000):
    g = np.random.default_rng(0).uniform(-1, 1, (n, 2))
    pts = np.stack([g[:, 0], np.zeros(n), g[:, 1]], 1)
    normals = np.tile([0.0, 1.0, 0.0], (n, 1))
    return E.ScanTarget.build(pts, normals)


def test_outside_costs_more_than_inside():
    scan = _plane()
    body = torch.zeros(1, 50, 3)
    body[..., 0] = torch.linspace(-0.5, 0.5, 50)
    above, below = body.clone(), body.clone()
    above[..., 1], below[..., 1] = 0.01, -0.01
    c_out, res_out, plain_out = E.body_to_scan(above, scan, sigma=0.03, outside=10.0)
    c_in, res_in, plain_in = E.body_to_scan(below, scan, sigma=0.03, outside=10.0)
    assert float(c_out) > 9 * float(c_in) > 0
    assert abs(float(res_out) - 0.01) < 1e-6 and float(res_in) == 0
    assert torch.allclose(plain_out, plain_in, atol=1e-6)


def test_scan_to_body_point_to_plane_and_uncovered():
    body = torch.zeros(1, 41 * 41, 3)
    g = torch.linspace(-1, 1, 41)  # 5 cm apart
    body[0, :, 0], body[0, :, 2] = g.repeat(41), g.repeat_interleave(41)
    normals = torch.zeros(1, 41 * 41, 3)
    normals[..., 1] = 1.0
    scan = torch.zeros(100, 3)
    scan[:, 0] = torch.linspace(-0.9, 0.9, 100)  # between body points, on their plane
    scan[:10, 1] = 0.5  # ten points far off the body
    cost, median, uncovered = E.scan_to_body(body, normals, scan, sigma=0.03)
    assert float(median) < 1e-6 and abs(float(uncovered) - 0.1) < 1e-6
    assert 0.09 < float(cost) < 0.13


def test_floor_and_landmarks():
    pts = torch.zeros(1, 4, 3)
    pts[0, :, 1] = torch.tensor([0.0, 0.1, 0.2, 0.3])
    assert float(E.floor_penalty(pts, None)) == 0
    assert float(E.floor_penalty(pts, 0.0)) == 0
    assert float(E.floor_penalty(pts, 0.05)) > 0
    joints = torch.zeros(1, 24, 3)
    targets = torch.ones(1, 24, 3)
    mask = torch.zeros(1, 24)
    mask[0, 3] = 1
    assert abs(float(E.landmark_penalty(joints, targets, mask)) - 3.0) < 1e-6
