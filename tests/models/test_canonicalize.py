import torch
from pykdtree.kdtree import KDTree

from scanimate.body import lbs, load_body_model, vitruvian_pose
from scanimate.models.canonicalize import distortion_mask, kept_area_fraction, refine_weights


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
    assert abs(kept_area_fraction(posed, faces, torch.tensor([True, True, False, False])) - 0.5) \
        < 1e-6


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
