"""Stage 4: the colour net learns a known colour pattern painted on a canonical scan."""

import torch
import trimesh

from scanimate.config import GeometryConfig, SDFNetConfig, TextureConfig
from scanimate.models.geometry import GeometryModel
from scanimate.models.texture import TextureModel
from scanimate.train.geometry import canonical_samples, sample_colored
from scanimate.train.texture import train_texture
from tests.analytic import OneHotWeights

BOX = torch.tensor([[-0.5, -0.5, -0.5], [0.5, 0.5, 0.5]])


def pattern(x: torch.Tensor) -> torch.Tensor:
    """RGB of a canonical point: each channel follows one direction of the sphere."""
    n = torch.nn.functional.normalize(x, dim=-1)
    return 0.5 + 0.4 * n


def _setup(seed: int = 0):
    torch.manual_seed(seed)
    geometry = GeometryModel(BOX, GeometryConfig(net=SDFNetConfig(
        widths=(32, 32, 32), skip_layer=None, skip_reduce=False, num_freqs=2,
        init_radius=0.5))).eval()
    cfg = TextureConfig(widths=(64, 64), skip_layer=None, iterations=150, batch_frames=1,
                        surface_points=500, lr=0.01, lr_milestones=())
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.25)
    v = torch.as_tensor(sphere.vertices, dtype=torch.float32)
    f = torch.as_tensor(sphere.faces)
    scan = canonical_samples(v, f, torch.ones(len(f), dtype=torch.bool), torch.zeros(72),
                             pattern(v))
    return geometry, TextureModel(geometry, cfg), cfg, scan


def _error(model, geometry, scan) -> float:
    """Mean L1 (summed over RGB) at fresh surface points, against the pattern itself."""
    x, _ = sample_colored(scan, 2000, torch.Generator().manual_seed(123))
    with torch.no_grad():
        pred = model(geometry, OneHotWeights(0), x[None], scan.features[None])[0]
    return (pred - pattern(x)).abs().sum(-1).mean().item()


def test_the_colour_net_learns_a_painted_pattern():
    geometry, model, cfg, scan = _setup()
    before = _error(model, geometry, scan)
    seen = []
    last = train_texture(model, geometry, OneHotWeights(0), [scan], cfg,
                         on_step=lambda it, total, losses: seen.append(losses["color_l1"]))
    after = _error(model, geometry, scan)
    assert before > 0.3  # the untrained net is far from the pattern
    assert after < 0.2 * before and after < 0.06
    assert len(seen) == cfg.iterations and last["color_l1"] < 0.3 * seen[0]
    # only f^c was trained: the geometry it reads is untouched
    fresh, _, _, _ = _setup()
    for p, q in zip(geometry.parameters(), fresh.parameters(), strict=True):
        assert torch.equal(p, q)


def test_scans_without_colours_are_refused():
    geometry, model, cfg, scan = _setup()
    bare = canonical_samples(scan.corners.reshape(-1, 3), torch.arange(len(scan.areas) * 3)
                             .reshape(-1, 3), torch.ones(len(scan.areas), dtype=torch.bool),
                             torch.zeros(72))
    try:
        train_texture(model, geometry, OneHotWeights(0), [bare], cfg)
    except ValueError as exc:
        assert "colours" in str(exc)
    else:
        raise AssertionError("a scan without colours was accepted")
