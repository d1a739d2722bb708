import pytest
import torch

from scanimate.body.weight_field import body_weight_grid, grid_shape, sample_weight_grid
from scanimate.nets.skinning import ForwardSkinningNet, SkinningNetConfig

BOX = torch.tensor([[-1.0, -0.5, -0.25], [1.0, 0.5, 0.25]])


def two_blobs(joints: int = 3) -> tuple[torch.Tensor, torch.Tensor]:
    """Vertices around x = -0.6 skinned to joint 0, around x = +0.6 to joint 1."""
    g = torch.Generator().manual_seed(0)
    left = torch.randn(200, 3, generator=g) * 0.05 + torch.tensor([-0.6, 0.0, 0.0])
    right = torch.randn(200, 3, generator=g) * 0.05 + torch.tensor([0.6, 0.0, 0.0])
    weights = torch.zeros(400, joints)
    weights[:200, 0] = 1.0
    weights[200:, 1] = 1.0
    return torch.cat([left, right]), weights


def test_grid_shape_covers_the_box():
    assert grid_shape(BOX, 0.1) == (21, 11, 6)
    assert grid_shape(BOX, 10.0) == (2, 2, 2)


def test_grid_takes_the_nearest_body_weights_and_rows_sum_to_one():
    verts, weights = two_blobs()
    vol = body_weight_grid(verts, weights, BOX, 0.1)
    assert vol.shape == (21, 11, 6, 3)
    assert torch.allclose(vol.sum(-1), torch.ones(21, 11, 6), atol=1e-6)
    pts = torch.tensor([[-0.9, 0.2, 0.1], [-0.55, 0.0, 0.0], [0.7, -0.3, 0.0], [0.95, 0.4, -0.2]])
    w = sample_weight_grid(vol, BOX, pts)
    assert w.shape == (4, 3)
    assert torch.allclose(w[:2, 0], torch.ones(2), atol=1e-6)
    assert torch.allclose(w[2:, 1], torch.ones(2), atol=1e-6)
    assert float(w[:, 2].abs().max()) < 1e-7


def test_lookup_is_trilinear_and_clamps_outside():
    vol = torch.zeros(2, 2, 2, 2)
    vol[1, :, :, 0] = 1.0  # joint 0 grows along x from 0 at x = lo to 1 at x = hi
    vol[..., 1] = 1.0 - vol[..., 0]
    pts = torch.tensor([[-1.0, 0.0, 0.0], [-0.5, 0.3, 0.1], [0.0, 0.0, 0.0], [1.0, -0.5, 0.25],
                        [3.0, 0.0, 0.0], [-7.0, 2.0, 2.0]])
    w = sample_weight_grid(vol, BOX, pts)
    expected = torch.tensor([0.0, 0.25, 0.5, 1.0, 1.0, 0.0])
    assert torch.allclose(w[:, 0], expected, atol=1e-6)
    assert torch.allclose(w.sum(-1), torch.ones(6), atol=1e-6)


def test_lookup_is_differentiable_in_the_points():
    vol = torch.zeros(2, 2, 2, 2)
    vol[1, :, :, 0] = 1.0
    vol[..., 1] = 1.0 - vol[..., 0]
    x = torch.tensor([[0.1, 0.0, 0.0]], requires_grad=True)
    sample_weight_grid(vol, BOX, x)[0, 0].backward()
    # d w0 / dx = 1 / box width = 0.5; nothing along y or z
    assert torch.allclose(x.grad, torch.tensor([[0.5, 0.0, 0.0]]), atol=1e-5)


def test_forward_net_with_the_body_prior_starts_as_the_prior():
    # the net's own seed, not the global generator's state left by whichever tests ran
    # before: a few inits start where the saturated prior passes almost no gradient
    torch.manual_seed(0)
    verts, weights3 = two_blobs()
    weights = torch.zeros(400, 24)
    weights[:, :3] = weights3
    cfg = SkinningNetConfig(widths=(16, 16), forward_prior="body", prior_cell=0.05)
    box = torch.stack([verts.amin(0), verts.amax(0)])
    net = ForwardSkinningNet(box, cfg, verts, weights)
    assert "prior_grid" not in net.state_dict()
    x = verts[::7] + 0.01
    w = net(x)
    assert torch.allclose(w, net.prior(x), atol=1e-4)
    assert torch.allclose(w[: 200 // 7 + 1, 0], torch.ones(200 // 7 + 1), atol=1e-3)
    # the correction is learned: one step on a target moves the output
    target = torch.zeros_like(w)
    target[:, :2] = 0.5
    opt = torch.optim.Adam(net.parameters(), lr=0.05)
    for _ in range(20):
        opt.zero_grad()
        ((net(x) - target) ** 2).sum().backward()
        opt.step()
    assert float((net(x) - w).detach().abs().max()) > 0.1
    with pytest.raises(ValueError, match="body vertices"):
        ForwardSkinningNet(box, cfg)
    with pytest.raises(ValueError, match="forward_prior"):
        ForwardSkinningNet(box, SkinningNetConfig(forward_prior="nearest"), verts, weights)


def test_a_repeated_grid_comes_from_the_memo_as_a_copy_and_new_inputs_are_rebuilt(monkeypatch):
    import scanimate.body.weight_field as wf

    built = []
    real = wf._blend_onto_grid
    monkeypatch.setattr(wf, "_blend_onto_grid", lambda *a: built.append(1) or real(*a))
    monkeypatch.setattr(wf, "_GRIDS", type(wf._GRIDS)())
    verts, weights = two_blobs()
    first = body_weight_grid(verts, weights, BOX, 0.1)
    first.zero_()  # a caller's copy: changing it leaves the memo alone
    again = body_weight_grid(verts, weights, BOX, 0.1)
    assert len(built) == 1 and torch.allclose(again.sum(-1), torch.ones(21, 11, 6), atol=1e-6)
    moved = verts.clone()
    moved[:, 0] += 0.3
    other = body_weight_grid(moved, weights, BOX, 0.1)
    assert len(built) == 2 and not torch.equal(other, again)
    body_weight_grid(verts, weights, BOX, 0.2)
    assert len(built) == 3
