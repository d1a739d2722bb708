import torch

from scanimate.body.skeleton import HAND_FOOT_JOINTS, JOINT_INDEX
from scanimate.train.geometry import canonical_samples, hand_foot_vertices, replace_hands_feet


def _strip(x0: float, n: int, y: float = 0.0):
    """n quads (2n triangles) along x from x0, unit cells at height y: vertices, faces."""
    xs = torch.arange(n + 1, dtype=torch.float32) + x0
    v = torch.cat([torch.stack([xs, torch.full_like(xs, y), torch.zeros_like(xs)], 1),
                   torch.stack([xs, torch.full_like(xs, y + 1), torch.zeros_like(xs)], 1)])
    f = []
    for i in range(n):
        a, b, c, d = i, i + 1, n + 1 + i, n + 2 + i
        f += [[a, b, d], [a, d, c]]
    return v, torch.tensor(f)


def test_hand_foot_vertices_follow_the_summed_weights():
    w = torch.zeros(4, 24)
    w[0, JOINT_INDEX["left_wrist"]] = 1.0
    w[1, JOINT_INDEX["left_elbow"]] = 1.0
    w[2, JOINT_INDEX["right_foot"]] = 0.3
    w[2, JOINT_INDEX["right_ankle"]] = 0.3
    w[2, JOINT_INDEX["right_knee"]] = 0.4
    w[3, JOINT_INDEX["right_knee"]] = 0.6
    w[3, JOINT_INDEX["right_ankle"]] = 0.4
    assert hand_foot_vertices(w).tolist() == [True, False, True, False]
    assert len(HAND_FOOT_JOINTS) == 8


def test_replace_hands_feet_swaps_exactly_the_region_triangles():
    # minimal body: a strip x in [0, 6]; the vertices with x >= 4 are "hand"
    bv, bf = _strip(0.0, 6)
    region = bv[:, 0] >= 4
    # the scan: a strip just in front of the body (z = 0.01), same extent
    sv, sf = _strip(0.0, 6)
    sv[:, 2] = 0.01
    scan = canonical_samples(sv, sf, torch.ones(len(sf), dtype=torch.bool), torch.zeros(72))
    out, = replace_hands_feet([scan], bv, bf, region)
    # scan triangles kept: those whose centroid is nearest a body vertex with x < 4
    scan_cent = scan.corners.mean(1)
    kept_scan = out.corners[:, :, 2].mean(1) > 0.005
    assert torch.all(out.corners[kept_scan].mean(1)[:, 0] < 4.0)
    expected_kept = int((scan_cent[:, 0] < 3.5).sum())  # nearest vertex column x <= 3
    assert int(kept_scan.sum()) == expected_kept
    # body triangles added: those with all corners at x >= 4 (quads 4..5 -> 4 triangles)
    body_part = out.corners[~kept_scan]
    assert len(body_part) == 4
    assert torch.all(body_part[..., 0] >= 4.0) and torch.all(body_part[..., 2] == 0.0)
    assert torch.allclose(out.areas.sum(), scan.areas[scan_cent[:, 0] < 3.5].sum() + 2.0)
    assert out.features.shape == (23, 4)
