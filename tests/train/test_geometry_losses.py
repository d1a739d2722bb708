"""The geometry losses (docs/method.md#geometry-losses) on analytic signed distances, where every
term is known: f = |x| - r exactly gives E_LS = 0 (value and normal) and E_IGR = 0; f = k (|x| - r)
gives a normal term |k - 1| and an eikonal term (k - 1)^2; E_O is exp(-alpha |f|) by hand."""

import math

import numpy as np
import pytest
import torch
from torch import nn

from scanimate.config import GeometryConfig, SDFNetConfig
from scanimate.models.geometry import GeometryModel
from scanimate.nets.sdf import spatial_gradient
from scanimate.train.geometry import geometry_losses, total_geometry_loss
from tests.analytic import OneHotWeights

BOX = torch.tensor([[-0.4, -1.0, -0.3], [0.6, 1.2, 0.5]])
RADIUS = 0.3  # metres


class ScaledSphere(nn.Module):
    """f_n = k (|x_n| - r_n): the sphere of radius r metres round the box centre, in the
    model's normalised units."""

    def __init__(self, r_n: float, k: float):
        super().__init__()
        self.r_n, self.k = r_n, k

    def forward(self, x_n, cond=None):
        return (self.k * (x_n.norm(dim=-1) - self.r_n))[..., None], x_n

    def value_and_gradient(self, x_n, cond=None):
        """As :meth:`SDFNet.value_and_gradient` (what the training losses read); by autograd."""
        f, grad = spatial_gradient(lambda p: self.forward(p)[0], x_n)
        return f, x_n, grad


def _model(k: float) -> GeometryModel:
    cfg = GeometryConfig(net=SDFNetConfig(widths=(8, 8, 8), skip_layer=None, num_freqs=0))
    model = GeometryModel(BOX, cfg)
    model.sdf_net = ScaledSphere(RADIUS / float(model.scale), k)
    return model


def _samples(model, offset: float = 0.0):
    """Points on the sphere (moved ``offset`` metres outwards) and their normals, uniform box
    points, points perturbed round the sphere (B = 1), world units."""
    g = torch.Generator().manual_seed(0)
    n = nn.functional.normalize(torch.randn(1, 500, 3, generator=g), dim=-1)
    surface = model.centre + (RADIUS + offset) * n
    box = BOX[0] + torch.rand(1, 200, 3, generator=g) * (BOX[1] - BOX[0])
    perturbed = model.centre + RADIUS * n + 0.05 * torch.randn(1, 500, 3, generator=g)
    return surface, n, box, perturbed


def _terms(model, samples) -> dict[str, float]:
    terms = geometry_losses(model, OneHotWeights(0), *samples, torch.zeros(1, 23, 4))
    return {k: v.item() for k, v in terms.items()}


def test_an_exact_signed_distance_has_zero_surface_normal_and_eikonal_terms():
    model = _model(1.0)
    samples = _samples(model)
    terms = _terms(model, samples)
    assert terms["surface"] < 1e-6 and terms["normal"] < 1e-5 and terms["eikonal"] < 1e-10
    # E_O on the box points by hand, in normalised units
    box_n = (samples[2] - model.centre) / model.scale
    expected = torch.exp(-100 * (box_n.norm(dim=-1) - RADIUS / model.scale).abs()).mean()
    assert terms["offsurface"] == pytest.approx(expected.item(), rel=1e-5)
    # and the model's own distance is the sphere's, in metres
    x = samples[3]
    d = model.sdf(x, torch.zeros(1, 23, 4), OneHotWeights(0))
    assert torch.allclose(d, (x - model.centre).norm(dim=-1) - RADIUS, atol=1e-6)


@pytest.mark.parametrize("k", [0.5, 2.0, 3.0])
def test_a_scaled_distance_has_the_known_normal_and_eikonal_terms(k):
    model = _model(k)
    terms = _terms(model, _samples(model))
    assert terms["surface"] < 1e-6  # the zero level set is the same sphere
    assert terms["normal"] == pytest.approx(abs(k - 1), abs=1e-5)  # grad f_n = k n
    assert terms["eikonal"] == pytest.approx((k - 1) ** 2, rel=1e-5)


def test_surface_points_off_the_zero_set_give_their_distance():
    offset = 0.01  # metres
    model = _model(2.0)
    terms = _terms(model, _samples(model, offset))
    assert terms["surface"] == pytest.approx(2.0 * offset / float(model.scale), rel=1e-4)
    assert terms["normal"] == pytest.approx(1.0, abs=1e-5)


def test_total_loss_weights_the_terms_as_configured():
    model = _model(2.0)
    model.cfg = GeometryConfig(normal_weight=0.5, igr=3.0, offsurface=0.25)
    terms = _terms(model, _samples(model, 0.01))
    by_hand = (terms["surface"] + 0.5 * terms["normal"] + 3.0 * terms["eikonal"]
               + 0.25 * terms["offsurface"])
    total = total_geometry_loss(terms, model.cfg)
    assert math.isclose(total, by_hand, rel_tol=1e-6)
    assert total > 3.5  # 0.5 * |k - 1| + 3 (k - 1)^2 + ...


def _sphere_samples(radius: float, centre=(0.0, 0.0, 0.0), subdivisions: int = 4):
    """An icosphere as geometry samples (all triangles kept), metres."""
    import trimesh

    from scanimate.train.geometry import canonical_samples

    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    v = torch.as_tensor(s.vertices + np.asarray(centre), dtype=torch.float32)
    f = torch.as_tensor(s.faces)
    return canonical_samples(v, f, torch.ones(len(f), dtype=torch.bool), torch.zeros(72))


def test_near_surface_bank_holds_each_side_of_a_sphere_at_its_signed_distance():
    from scanimate.train.geometry import near_surface_bank

    s = _sphere_samples(RADIUS)
    x, d = near_surface_bank(s, 4000, 0.05, torch.Generator().manual_seed(1))
    assert len(x) > 3000  # a lone sphere: no offset within 5 cm reaches another surface
    exact = x.norm(dim=-1) - RADIUS
    assert torch.allclose(d, exact, atol=2e-3)  # the icosphere's facets, not the sphere
    assert (d > 0).any() and (d < 0).any() and d.abs().max() <= 0.05 + 1e-6


def test_near_surface_bank_drops_offsets_that_cross_another_sheet():
    """Two concentric spheres 2 cm apart: an inward offset of more than about 2 cm from the
    outer one lands nearer the inner one, whose side it is on is not the outer's; dropped."""
    import dataclasses

    from scanimate.train.geometry import near_surface_bank

    outer, inner = _sphere_samples(RADIUS), _sphere_samples(RADIUS - 0.02)
    both = dataclasses.replace(outer, corners=torch.cat([outer.corners, inner.corners]),
                               normals=torch.cat([outer.normals, inner.normals]),
                               areas=torch.cat([outer.areas, inner.areas]))
    x, d = near_surface_bank(both, 4000, 0.05, torch.Generator().manual_seed(2))
    r = x.norm(dim=-1)
    between = (r < RADIUS - 0.002) & (r > RADIUS - 0.018)
    # no kept point between the sheets claims to be more than the gap from a sheet
    assert (d[between].abs() <= 0.0101).all()
    # the kept ones are exact: the distance to the nearer sphere
    nearest = torch.minimum((r - RADIUS).abs(), (r - RADIUS + 0.02).abs())
    assert torch.allclose(d.abs(), nearest, atol=2e-3)
    assert len(x) < 3600  # some offsets crossed and were dropped


def test_the_near_surface_term_is_the_mean_distance_error_and_weighted_in_the_total():
    model = _model(1.0)
    samples = _samples(model)
    g = torch.Generator().manual_seed(3)
    dirs = nn.functional.normalize(torch.randn(1, 300, 3, generator=g), dim=-1)
    t = 0.04 * (2 * torch.rand(1, 300, generator=g) - 1)
    pts = model.centre + (RADIUS + t[..., None]) * dirs
    exact = geometry_losses(model, OneHotWeights(0), *samples, torch.zeros(1, 23, 4),
                            near=(pts, t))
    assert exact["near_surface"].item() < 1e-5  # f is the sphere's distance exactly
    wrong = geometry_losses(model, OneHotWeights(0), *samples, torch.zeros(1, 23, 4),
                            near=(pts, t + 0.01))
    assert wrong["near_surface"].item() == pytest.approx(0.01 / float(model.scale), rel=1e-4)
    base = _terms(model, samples)  # the paper's terms do not change with the near points
    for name in ("surface", "normal", "eikonal", "offsurface"):
        assert wrong[name].item() == pytest.approx(base[name], rel=1e-6, abs=1e-9)
    model.cfg = GeometryConfig(near_surface=2.0)
    with_term = total_geometry_loss(wrong, model.cfg)
    without = total_geometry_loss({k: v for k, v in wrong.items() if k != "near_surface"},
                                  model.cfg)
    assert (with_term - without).item() == pytest.approx(2.0 * 0.01 / float(model.scale),
                                                         rel=1e-4)


def test_gap_triangles_are_those_both_legs_move():
    from scanimate.train.geometry import gap_triangles

    w = torch.zeros(4, 24)
    w[0, 1], w[0, 2] = 0.5, 0.5  # both hips: between the legs
    w[1, 1] = 1.0  # the left hip alone
    w[2, 4], w[2, 5], w[2, 0] = 0.25, 0.15, 0.6  # a left knee and a right knee, too little
    w[3, 7], w[3, 8], w[3, 0] = 0.3, 0.3, 0.4  # both ankles
    assert gap_triangles(w, 0.2).tolist() == [True, False, False, True]
    assert gap_triangles(w, 0.1).tolist() == [True, False, True, True]


def test_a_gap_share_draws_that_share_of_the_surface_points_between_the_legs():
    """Two spheres, the second marked between the legs and 1 % of the area: with a share of
    0.3, 30 % of the points (and their normals) come from it; with 0 the batch is as before."""
    import dataclasses

    from scanimate.train.geometry import make_geometry_batch

    big, small = _sphere_samples(RADIUS), _sphere_samples(0.1 * RADIUS, centre=(1.0, 0, 0))
    both = dataclasses.replace(big, corners=torch.cat([big.corners, small.corners]),
                               normals=torch.cat([big.normals, small.normals]),
                               areas=torch.cat([big.areas, small.areas]))
    gap = torch.cat([torch.zeros(len(big.areas), dtype=torch.bool),
                     torch.ones(len(small.areas), dtype=torch.bool)])
    marked = dataclasses.replace(both, gap=gap)
    box = torch.tensor([[-1.0, -1.0, -1.0], [2.0, 1.0, 1.0]])
    rows = np.array([0])

    def batch(scans, share):
        cfg = GeometryConfig(surface_points=1000, box_points=10, perturbed_points=10,
                             gap_share=share)
        return make_geometry_batch(scans, big, box, cfg, 0, 0, rows)

    on_small = lambda pts: float((pts[0, :, 0] > 0.5).float().mean())  # noqa: E731
    surf, normals = batch([marked], 0.3)[:2]
    assert on_small(surf) == pytest.approx(0.3, abs=0.02)
    assert torch.allclose(normals.norm(dim=-1), torch.ones(1, 1000), atol=1e-5)
    plain = batch([both], 0.0)
    assert on_small(plain[0]) < 0.05  # uniform by area: about 1 %
    for a, b in zip(plain, batch([marked], 0.0), strict=True):  # share 0: the paper's batch
        assert torch.equal(a, b)
    for a, b in zip(plain, batch([both], 0.3), strict=True):  # no gap marked: as before
        assert torch.equal(a, b)
