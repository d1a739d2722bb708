"""SkinningModel's body prior at posed points (E_S's target, g^s's prior) for both fields."""

import pytest
import torch

from scanimate.config import SkinningNetConfig
from scanimate.models.posed_scan import PosedScan
from scanimate.models.skinning import SkinningModel
from tests.body.test_weight_field import LEGS_BOX, LEGS_CELL, two_legs

SHIFT = torch.tensor([0.05, 0.0, 0.02])
"""The posed body is the canonical one moved by this (every bone the same translation)."""


def legs_model(**overrides) -> SkinningModel:
    verts, weights3 = two_legs()
    weights = torch.zeros(len(verts), 24)
    weights[:, :3] = weights3
    settings = {"widths": (8,), "forward_prior": "body", "inverse_prior": "body",
                "prior_cell": LEGS_CELL, "prior_diffusion_iterations": 200, **overrides}
    cfg = SkinningNetConfig(**settings)
    return SkinningModel(verts, weights, 1, cfg, LEGS_BOX)


def shifted_scan(model: SkinningModel) -> PosedScan:
    """A scan whose body is the model's canonical body moved by SHIFT (its own vertices are
    the body's: only the body, the transforms and the nearest search are read here)."""
    body = model.canonical_body + SHIFT
    transforms = torch.eye(4).repeat(24, 1, 1)
    transforms[:, :3, 3] = SHIFT
    faces = torch.tensor([[0, 1, 2]])
    return PosedScan(
        id="0", index=0, vertices=body, faces=faces, face_areas=torch.ones(1),
        concave_faces=torch.zeros(1, dtype=torch.bool),
        boundary_vertices=torch.zeros(len(body), dtype=torch.bool), pose=torch.zeros(72),
        transl=torch.zeros(3), transforms=transforms, body_vertices=body,
        box=torch.stack([body.amin(0), body.amax(0)]), colors=None)


# posed points: 1 cm outside the right leg, midway between the legs, and 4.5 cm outside the
# right leg (halfway through the ramp from the margin, 3 cm, to twice it)
NEAR = torch.tensor([[0.11, -0.3, 0.0]]) + SHIFT
MID = torch.tensor([[0.0, -0.3, 0.0]]) + SHIFT
RAMP = torch.tensor([[0.145, -0.3, 0.0]]) + SHIFT


def test_the_nearest_field_gives_the_nearest_posed_body_vertex_weights():
    model = legs_model()
    scan = shifted_scan(model)
    x = torch.cat([NEAR, MID, RAMP])
    expected = scan.nearest_body_weights(model.body_weights, x)
    assert torch.equal(model.body_prior(scan, x), expected)
    assert torch.equal(model.scan_prior(scan, x[None])[0], expected)
    assert model.diffused_grid is None


def test_the_diffused_field_is_carried_to_posed_points_away_from_the_body():
    model = legs_model(prior_field="diffused")
    scan = shifted_scan(model)
    near_w = scan.nearest_body_weights(model.body_weights, torch.cat([NEAR, MID, RAMP]))
    prior = model.body_prior(scan, torch.cat([NEAR, MID, RAMP]))
    assert torch.allclose(prior.sum(-1), torch.ones(3), atol=1e-5) and float(prior.min()) >= 0
    # within the margin: the nearest vertex's weights, exactly
    assert torch.equal(prior[0], near_w[0])
    # between the legs: the canonical diffused field at the canonical point x - SHIFT (the
    # fixed point of w <- w_diff(invLBS(x; w)) for a translation), both hips evenly
    carried = model.diffused_weights(MID - SHIFT)[0]
    assert torch.allclose(prior[1], carried, atol=1e-6)
    assert abs(float(prior[1, 1] - prior[1, 2])) < 0.01 and float(prior[1, 1]) > 0.3
    assert float(near_w[1].max()) == 1.0  # where the nearest vertex gives one leg
    # looked up at the posed point itself it would lean right: the transforms are applied
    assert float(model.diffused_weights(MID)[0, 2] - prior[1, 2]) > 0.05
    # halfway through the ramp: half of each
    half = 0.5 * near_w[2] + 0.5 * model.diffused_weights(RAMP - SHIFT)[0]
    assert torch.allclose(prior[2], half, atol=1e-5)
    assert not torch.allclose(prior[2], near_w[2], atol=1e-3)
    # g^s's prior is the same; the diffused grid is g^c's own
    assert torch.equal(model.scan_prior(scan, torch.cat([NEAR, MID, RAMP])[None])[0], prior)
    assert model.diffused_grid is None and model.forward_net.prior_grid is not None


def test_without_a_forward_prior_the_model_builds_the_diffused_grid_itself():
    with_grid = legs_model(prior_field="diffused")
    alone = legs_model(prior_field="diffused", forward_prior="none")
    assert alone.forward_net.prior_grid is None and alone.diffused_grid is not None
    assert "diffused_grid" not in alone.state_dict()
    scan = shifted_scan(alone)
    assert torch.allclose(alone.body_prior(scan, MID), with_grid.body_prior(scan, MID))
    # no posed steps: posed points keep the nearest vertex's weights
    none = legs_model(prior_field="diffused", prior_posed_steps=0)
    assert torch.equal(none.body_prior(scan, MID),
                       scan.nearest_body_weights(none.body_weights, MID))


def test_unknown_prior_settings_are_refused():
    with pytest.raises(ValueError, match="prior_field"):
        legs_model(prior_field="smooth", forward_prior="none")
    with pytest.raises(ValueError, match="prior_posed_steps"):
        legs_model(prior_field="diffused", prior_posed_steps=-1)
