from types import SimpleNamespace

import torch
from pykdtree.kdtree import KDTree

from scanimate.body import lbs, load_body_model, vitruvian_pose
from scanimate.config import SkinningConfig
from scanimate.mesh.normals import face_areas_torch as face_areas
from scanimate.models.canonicalize import (
    CanonicalScan,
    canonicalize_scan,
    distortion_mask,
    refine_weights,
)

# a strip of 4 triangles in the plane z = 0
STRIP_V = torch.tensor([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]],
                       dtype=torch.float32)
STRIP_F = torch.tensor([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])


def test_filter_removes_exactly_the_stretched_triangles():
    # a strip of 4 triangles; move one vertex far so only its triangles stretch > 4x
    posed = torch.tensor([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]],
                         dtype=torch.float32)
    faces = torch.tensor([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    canon = posed.clone()
    canon[2] = torch.tensor([9.0, 0.0, 0.0])  # vertex 2 is in triangle 2 only
    keep = distortion_mask(posed, canon, faces)
    assert keep.tolist() == [True, True, False, True]
    shrunk = posed.clone()
    shrunk[3] = posed[0] + torch.tensor([0.0, 0.05, 0.0])  # edge 0-3 shrinks to 0.05x
    assert distortion_mask(posed, shrunk, faces).tolist() == [True, False, True, True]
    boundary = torch.zeros(6, dtype=torch.bool)
    boundary[5] = True
    assert distortion_mask(posed, posed, faces, boundary).tolist() == [True, True, False, False]
    scan = CanonicalScan("a", posed, faces, torch.tensor([True, True, False, False]), None,
                         torch.zeros(6, 24), face_areas(posed, faces))
    assert abs(scan.kept_area_fraction - 0.5) < 1e-6


def test_distortion_limits_are_read():
    canon = STRIP_V.clone()
    canon[2] = torch.tensor([9.0, 0.0, 0.0])  # triangle 2's edges stretch up to 7x
    assert distortion_mask(STRIP_V, canon, STRIP_F).tolist() == [True, True, False, True]
    assert distortion_mask(STRIP_V, canon, STRIP_F, stretch=10.0).all()
    shrunk = STRIP_V.clone()
    shrunk[3] = STRIP_V[0] + torch.tensor([0.0, 0.05, 0.0])  # edge 0-3 shrinks to 0.05x
    assert not distortion_mask(STRIP_V, shrunk, STRIP_F).all()
    assert distortion_mask(STRIP_V, shrunk, STRIP_F, shrink=0.01).all()
    # an unchanged strip: every ratio is 1, dropped only by limits that exclude 1
    assert not distortion_mask(STRIP_V, STRIP_V, STRIP_F, stretch=0.9).any()
    assert not distortion_mask(STRIP_V, STRIP_V, STRIP_F, shrink=1.1).any()
    cfg = SkinningConfig()
    assert (cfg.distortion_stretch, cfg.distortion_shrink) == (4.0, 0.1)


def test_canonicalize_scan_passes_the_limits_on():
    # vertex 2 is skinned to joint 1, whose transform moves it 7 m along x: canonical x = -5
    t = torch.eye(4).repeat(24, 1, 1)
    t[1, 0, 3] = 7.0
    w = torch.zeros(1, 6, 24)
    w[..., 0] = 1.0
    w[0, 2] = 0.0
    w[0, 2, 1] = 1.0
    scan = SimpleNamespace(id="s", vertices=STRIP_V, faces=STRIP_F, transforms=t,
                           boundary_vertices=None, colors=None,
                           face_areas=face_areas(STRIP_V, STRIP_F))
    out = canonicalize_scan(scan, lambda x: w)
    assert torch.allclose(out.vertices[2], torch.tensor([-5.0, 0.0, 0.0]))
    assert out.keep.tolist() == [True, True, False, True]
    assert canonicalize_scan(scan, lambda x: w, stretch=10.0).keep.all()


def skinned_body(num_poses: int):
    """The small body's canonical vertices (V, 3), weights (V, 24), bone transforms of
    ``num_poses`` random poses (B, 24, 4, 4), and the body skinned to them (B, V, 3)."""
    body = load_body_model("anny24-small")
    _, joints = body.shape()
    canon_pose = torch.as_tensor(vitruvian_pose(), dtype=torch.float32)
    pose = torch.randn(num_poses, 72, generator=torch.Generator().manual_seed(0)) * 0.4
    pose[:, :3] = 0
    t = lbs.bone_transforms(pose, joints[0], body.parents, canon_pose)
    canonical = body.canonical().vertices[0]
    w = body.tensor("weights")
    return canonical, w, t, lbs.lbs(canonical, w, t)


def test_canonicalising_body_with_its_own_weights_is_exact():
    canonical, w, t, posed = skinned_body(3)
    assert (posed - canonical).abs().max() > 0.05
    back = lbs.inverse_lbs(posed, w, t)
    assert (back - canonical).abs().max() < 1e-5


def test_refinement_with_the_forward_field_recovers_the_canonical_body():
    # forward field: the weights of the nearest canonical body vertex (exact on the body);
    # start: each vertex's weights blurred with another vertex's, as an imprecise g^s would be
    canonical, w, t, posed = skinned_body(1)
    tree = KDTree(canonical.double().numpy())

    def forward_fn(x):
        _, idx = tree.query(x[0].double().numpy(), k=1)
        return w[torch.as_tensor(idx.astype("int64"))][None]

    start = (0.8 * w + 0.2 * w.roll(1, dims=0))[None]
    assert torch.equal(refine_weights(posed, start, t, forward_fn, 0), start)
    errors = []
    for steps in (0, 1, 3):
        back = lbs.inverse_lbs(posed, refine_weights(posed, start, t, forward_fn, steps), t)
        errors.append((back[0] - canonical).norm(dim=-1))
    assert errors[0].mean() > 1e-3  # the blurred start is millimetres off
    assert errors[1].mean() < errors[0].mean() / 10
    assert (errors[2] < 1e-5).float().mean() > 0.99
