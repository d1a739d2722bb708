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
