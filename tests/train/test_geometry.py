import numpy as np
import pytest
import torch

from scanimate.body.skeleton import HAND_FOOT_JOINTS, JOINT_INDEX
from scanimate.train.geometry import canonical_samples, hand_foot_vertices, replace_hands_feet
from tests.sphere_body import UniformWeights, canonical_box, small_geometry_config, sphere_body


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


def test_the_hand_and_foot_joints_are_those_that_move_only_the_extremities():
    """On the body at rest (T-pose), the extremities are the vertices far out along x (hands,
    wrists) or near the floor (feet, ankles). The joints all of whose vertices lie there are
    exactly HAND_FOOT_JOINTS, and the region they give holds the outermost vertices."""
    from scanimate.body import load_body_model

    body = load_body_model("anny24-small")
    v, w = body.v_template, body.weights
    out, y = np.abs(v[:, 0]), v[:, 1]
    height = y.max() - y.min()
    extreme = (out > 0.6 * out.max()) | (y < y.min() + 0.12 * height)
    owner = w.argmax(1)
    only_extreme = {j for j in range(24) if (owner == j).any() and extreme[owner == j].all()}
    assert only_extreme == set(HAND_FOOT_JOINTS)
    region = hand_foot_vertices(torch.as_tensor(w)).numpy()
    assert not (region & ~extreme).any()
    assert region[np.argsort(-out)[:20]].all() and region[np.argsort(y)[:20]].all()
    assert region[v[:, 0] > 0].sum() == region[v[:, 0] < 0].sum()  # both sides alike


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


@pytest.mark.parametrize("precision", [None, torch.bfloat16], ids=["float32", "bf16"])
def test_body_prior_learns_the_offset_of_a_larger_surface(precision):
    """The losses train the net, in float32 and with bf16 matrix products (precision=bf16:
    the explicit gradient chain included)."""
    from scanimate.models.geometry import GeometryModel
    from scanimate.nets.mlp import matmul_precision
    from scanimate.train.geometry import geometry_losses, total_geometry_loss

    torch.manual_seed(0)
    v, f = sphere_body(0.3)
    cfg = small_geometry_config("body")
    model = GeometryModel(canonical_box(v), cfg, v, f)
    opt = torch.optim.Adam(model.sdf_net.parameters(), lr=cfg.lr)
    g = torch.Generator().manual_seed(0)
    feats = torch.zeros(1, 23, 4)
    fnet = UniformWeights()
    probe = torch.nn.functional.normalize(torch.randn(1, 200, 3, generator=g), dim=-1)
    first = None
    for _ in range(150):
        n = torch.nn.functional.normalize(torch.randn(1, 400, 3, generator=g), dim=-1)
        surface = 0.33 * n  # the "clothing": 3 cm outside the body
        box = torch.rand(1, 100, 3, generator=g) * 1.4 - 0.7
        near = surface + 0.05 * torch.randn(1, 400, 3, generator=g)
        with matmul_precision(precision):
            terms = geometry_losses(model, fnet, surface, n, box, near, feats)
        loss = total_geometry_loss(terms, cfg)
        first = first if first is not None else terms["surface"].item()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert terms["surface"].item() < 0.3 * first
    with torch.no_grad():
        on_clothing = model.sdf(0.33 * probe, feats, fnet)
    assert on_clothing.abs().mean() < 0.005  # started at 0.03


def _train_two_motions(motion_lags):
    """f trained on two frames in the same pose whose surfaces differ (radius 0.33 m while
    still, 0.36 m right after the body moved): returns |f| (m) on each frame's surface, in
    its own motion, after training."""
    from dataclasses import replace

    from scanimate.models.geometry import GeometryModel
    from scanimate.nets.motion_encoding import MOTION_DIM
    from scanimate.train.geometry import geometry_losses, total_geometry_loss

    torch.manual_seed(0)
    v, f = sphere_body(0.3)
    cfg = replace(small_geometry_config("body"), motion_lags=motion_lags)
    model = GeometryModel(canonical_box(v), cfg, v, f)
    opt = torch.optim.Adam(model.sdf_net.parameters(), lr=cfg.lr)
    g = torch.Generator().manual_seed(0)
    feats = torch.zeros(2, 23, 4)
    motion = torch.zeros(2, len(motion_lags) or 1, MOTION_DIM)
    motion[1, :, -3:] = torch.tensor([0.0, 0.0, -0.3])  # frame 1: the root was 0.3 m behind
    motion = motion if motion_lags else None
    radii = torch.tensor([0.33, 0.36])[:, None, None]
    fnet = UniformWeights()
    for _ in range(150):
        n = torch.nn.functional.normalize(torch.randn(2, 200, 3, generator=g), dim=-1)
        surface = radii * n
        box = torch.rand(2, 64, 3, generator=g) * 1.4 - 0.7
        near = surface + 0.05 * torch.randn(2, 200, 3, generator=g)
        terms = geometry_losses(model, fnet, surface, n, box, near, feats, motion)
        opt.zero_grad()
        total_geometry_loss(terms, cfg).backward()
        opt.step()
    probe = torch.nn.functional.normalize(torch.randn(2, 200, 3, generator=g), dim=-1)
    with torch.no_grad():
        return model.sdf(radii * probe, feats, fnet, motion).abs().mean(-1)


def test_a_surface_that_sees_the_motion_learns_what_the_pose_alone_cannot():
    """Two frames in one pose, two surfaces: the pose-only f can only lie between them (about
    15 mm off each on average), while f with the recent motion as input fits each frame's own."""
    with_motion = _train_two_motions((0.2,))
    pose_only = _train_two_motions(())
    assert pose_only.sum() > 0.025, pose_only  # the two surfaces lie 30 mm apart
    assert (with_motion < 0.005).all(), with_motion
