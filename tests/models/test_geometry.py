"""GeometryModel: the implicit surface with and without the body's signed-distance prior."""

import pytest
import torch

from tests.sphere_body import UniformWeights, canonical_box, small_geometry_config, sphere_body


def test_body_prior_starts_at_the_bodys_signed_distance():
    from scanimate.models.geometry import GeometryModel

    torch.manual_seed(0)
    v, f = sphere_body()
    model = GeometryModel(canonical_box(v), small_geometry_config("body"), v, f)
    x = torch.rand(1, 500, 3) * 1.2 - 0.6
    d = model.sdf(x, torch.zeros(1, 23, 4), UniformWeights())
    expected = x.norm(dim=-1) - 0.3
    assert (d - expected).abs().max() < 0.004  # the icosphere's facets, and a ~1e-4 net output
    # the gradient of the normalised field is the body's unit direction plus a small net part
    _, grad = model.normalized_gradient(model.normalize(x), model.condition(
        x, torch.zeros(1, 23, 4), UniformWeights()))
    assert ((grad.norm(dim=-1) - 1).abs() < 0.05).all()
    # without the prior the same net starts as the configured sphere instead
    plain = GeometryModel(canonical_box(v), small_geometry_config("none"))
    assert plain.body_distance is None
    with pytest.raises(ValueError, match="faces"):
        GeometryModel(canonical_box(v), small_geometry_config("body"))
    with pytest.raises(ValueError, match="prior"):
        GeometryModel(canonical_box(v), small_geometry_config("bones"), v, f)


def test_normalized_gradient_is_the_autograd_gradient_of_normalized_sdf():
    """The explicit gradient (net + body prior) that training reads equals autograd's
    gradient of the field the avatar evaluates, and keeps its graph only when asked."""
    from scanimate.models.geometry import GeometryModel
    from scanimate.nets.sdf import spatial_gradient

    torch.manual_seed(0)
    v, f = sphere_body()
    model = GeometryModel(canonical_box(v), small_geometry_config("body"), v, f)
    with torch.no_grad():  # a net part large enough to matter
        for p in model.sdf_net.parameters():
            p.add_(0.05 * torch.randn_like(p))
    x = torch.rand(1, 300, 3) * 1.2 - 0.6
    cond = model.condition(x, torch.zeros(1, 23, 4), UniformWeights())
    x_n = model.normalize(x)
    want_f, want_g = spatial_gradient(lambda p: model.normalized_sdf(p, cond)[0], x_n)
    got_f, got_g = model.normalized_gradient(x_n, cond)
    assert torch.allclose(got_f, want_f, atol=1e-5)
    assert torch.allclose(got_g, want_g, atol=1e-4)
    assert got_g.requires_grad
    _, detached = model.normalized_gradient(x_n, cond, create_graph=False)
    assert not detached.requires_grad and torch.allclose(detached, got_g)


def test_the_body_prior_on_the_host_is_libigls_and_terms_give_the_sdf():
    from scanimate.mesh.distance import MeshDistance
    from scanimate.models.geometry import GeometryModel

    torch.manual_seed(0)
    v, f = sphere_body()
    model = GeometryModel(canonical_box(v), small_geometry_config("body"), v, f)
    assert isinstance(model.body_distance_on(torch.device("cpu")), MeshDistance)
    x = torch.rand(1, 200, 3) * 1.2 - 0.6
    feats = torch.randn(1, 23, 4)
    w, d = model.pose_independent_terms(x, UniformWeights())
    assert torch.allclose(model.sdf_from_terms(x, feats, w, d),
                          model.sdf(x, feats, UniformWeights()), atol=1e-6)
    with pytest.raises(ValueError, match="body_distance"):
        model.sdf_from_terms(x, feats, w, None)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_on_a_gpu_the_body_prior_is_searched_there_and_gives_the_hosts_values():
    from scanimate.mesh.distance_torch import TorchMeshDistance
    from scanimate.models.geometry import GeometryModel

    torch.manual_seed(0)
    v, f = sphere_body()
    model = GeometryModel(canonical_box(v), small_geometry_config("body"), v, f)
    x = torch.rand(1, 500, 3) * 1.2 - 0.6
    feats = torch.zeros(1, 23, 4)
    on_host = model.sdf(x, feats, UniformWeights())
    gpu = model.to("cuda")
    assert isinstance(gpu.body_distance_on(torch.device("cuda", 0)), TorchMeshDistance)
    def uniform(p):
        return torch.full((*p.shape[:-1], 24), 1.0 / 24, device=p.device)

    on_gpu = gpu.sdf(x.cuda(), feats.cuda(), uniform).cpu()
    assert torch.allclose(on_gpu, on_host, atol=1e-5)


def test_a_model_that_sees_the_motion_takes_it_after_the_pose_and_a_still_body_without_one():
    from dataclasses import replace

    from scanimate.models.geometry import GeometryModel
    from scanimate.nets.motion_encoding import MOTION_DIM

    torch.manual_seed(0)
    v, f = sphere_body()
    cfg = replace(small_geometry_config("body"), motion_lags=(0.2, 0.4))
    model = GeometryModel(canonical_box(v), cfg, v, f)
    assert model.sdf_net.cfg.cond_dim == 92 + 2 * MOTION_DIM
    w = torch.full((1, 5, 24), 1.0 / 24)
    feats = 0.1 * torch.randn(1, 23, 4)
    motion = torch.randn(1, 2, MOTION_DIM)
    cond = model.encode(w, feats, motion)
    assert torch.equal(cond[..., :92], model.pose_encoding(w, feats))
    assert torch.equal(model.encode(w, feats), model.encode(w, feats, torch.zeros_like(motion)))
    x = torch.rand(1, 50, 3) * 0.8 - 0.4
    with torch.no_grad():  # the geometric init gives every conditioning input zero weight
        assert torch.equal(model.sdf(x, feats, UniformWeights(), motion),
                           model.sdf(x, feats, UniformWeights()))
    plain = GeometryModel(canonical_box(v), small_geometry_config("body"), v, f)
    assert plain.sdf_net.cfg.cond_dim == 92 and plain.motion_encoding is None
    with pytest.raises(ValueError, match="does not see the motion"):
        plain.encode(w, feats, motion)
    with pytest.raises(ValueError, match="positive seconds"):
        GeometryModel(canonical_box(v), replace(cfg, motion_lags=(0.2, 0.0)), v, f)
