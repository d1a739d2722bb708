"""GeometryModel: the implicit surface with and without the body's signed-distance prior."""

import pytest
import torch


class _UniformWeights(torch.nn.Module):
    """A stand-in g^c: the same weights everywhere."""

    def forward(self, x):
        return torch.full((*x.shape[:-1], 24), 1.0 / 24)


def _sphere_body(radius: float = 0.3):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    return torch.as_tensor(s.vertices, dtype=torch.float32), torch.as_tensor(s.faces)


def _box(v):
    """The canonical box a run would give a body with vertices ``v``."""
    from scanimate.config import CanonicalConfig
    from scanimate.models.canonical import CanonicalSpace

    return torch.as_tensor(CanonicalSpace.for_body(v.numpy(), CanonicalConfig()).box)


def _small_geometry_config(prior: str):
    from scanimate.config import GeometryConfig
    from scanimate.nets.sdf import SDFNetConfig

    return GeometryConfig(net=SDFNetConfig(widths=(64, 64, 64), skip_layer=2, skip_reduce=False,
                                           num_freqs=2, init_radius=0.5),
                          prior=prior, lr=0.003, lr_milestones=())


def test_body_prior_starts_at_the_bodys_signed_distance():
    from scanimate.models.geometry import GeometryModel

    torch.manual_seed(0)
    v, f = _sphere_body()
    model = GeometryModel(_box(v), _small_geometry_config("body"), v, f)
    x = torch.rand(1, 500, 3) * 1.2 - 0.6
    d = model.sdf(x, torch.zeros(1, 23, 4), _UniformWeights())
    expected = x.norm(dim=-1) - 0.3
    assert (d - expected).abs().max() < 0.004  # the icosphere's facets, and a ~1e-4 net output
    # the gradient of the normalised field is the body's unit direction plus a small net part
    _, grad = model.normalized_gradient(model.normalize(x), model.condition(
        x, torch.zeros(1, 23, 4), _UniformWeights()))
    assert ((grad.norm(dim=-1) - 1).abs() < 0.05).all()
    # without the prior the same net starts as the configured sphere instead
    plain = GeometryModel(_box(v), _small_geometry_config("none"))
    assert plain.body_distance is None
    with pytest.raises(ValueError, match="faces"):
        GeometryModel(_box(v), _small_geometry_config("body"))
    with pytest.raises(ValueError, match="prior"):
        GeometryModel(_box(v), _small_geometry_config("bones"), v, f)
