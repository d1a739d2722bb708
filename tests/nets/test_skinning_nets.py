import pytest
import torch

from scanimate.nets.encoding import PositionalEncoding, enlarge_box, normalize_to_box
from scanimate.nets.mlp import SkipMLP
from scanimate.nets.skinning import (
    ForwardSkinningNet,
    InverseSkinningNet,
    SkinningNetConfig,
    pose_features,
)

BOX = torch.tensor([[-1.0, -1.0, -0.3], [1.0, 1.0, 0.3]])


def test_positional_encoding_values():
    enc = PositionalEncoding(2)
    x = torch.tensor([[0.5, 0.0, -0.25]])
    out = enc(x)
    assert out.shape == (1, 3 * 5) and enc.out_dim == 15
    assert torch.equal(out[0, :3], x[0])
    # first octave: sin(x), cos(x) for the three coordinates, then sin(2x)
    assert torch.allclose(out[0, 3:6], torch.sin(x[0]), atol=1e-6)
    assert torch.allclose(out[0, 6:9], torch.cos(x[0]), atol=1e-6)
    assert torch.allclose(out[0, 9:12], torch.sin(2 * x[0]), atol=1e-6)
    nerf = PositionalEncoding(2, base=torch.pi)(x)
    assert torch.allclose(nerf[0, 9:12], torch.sin(2 * torch.pi * x[0]), atol=1e-6)


def test_box_normalisation():
    x = torch.stack([BOX[0], BOX[1], BOX.mean(0)])
    n = normalize_to_box(x, BOX)
    assert torch.allclose(n, torch.tensor([[-1.0] * 3, [1.0] * 3, [0.0] * 3]))
    big = enlarge_box(BOX, 0.2)
    assert torch.allclose(big[1] - big[0], 1.4 * (BOX[1] - BOX[0]))


def test_skip_mlp_concatenates_input():
    mlp = SkipMLP(5, (7, 6, 3), skip_layer=1)
    assert mlp.layers[1].in_features == 7 + 5
    assert mlp(torch.randn(4, 5)).shape == (4, 3)


def test_weights_are_softmax_and_paper_sizes():
    cfg = SkinningNetConfig()
    fwd = ForwardSkinningNet(BOX, cfg)
    inv = InverseSkinningNet(3, cfg)
    assert fwd.encoding.out_dim == 3 * 13 and inv.encoding.out_dim == 3 * 17
    assert [m.out_features for m in fwd.mlp.layers] == [256, 256, 256, 24]
    x = torch.randn(2, 50, 3) * 0.3
    w = fwd(x)
    assert torch.allclose(w.sum(-1), torch.ones(2, 50)) and (w >= 0).all()
    code = inv.codes(torch.tensor([0, 2]))
    assert code.shape == (2, 64)
    assert abs(float(inv.latents.weight.detach().std()) - 1 / 8) < 0.03
    ws = inv(x, BOX.expand(2, 2, 3), code)
    assert ws.shape == (2, 50, 24)


def test_gradients_reach_latents():
    inv = InverseSkinningNet(4)
    x = torch.randn(2, 30, 3) * 0.3
    idx = torch.tensor([1, 3])
    w = inv(x, BOX.expand(2, 2, 3), inv.codes(idx))
    w[..., 0].sum().backward()
    grad = inv.latents.weight.grad
    assert grad[1].abs().sum() > 0 and grad[3].abs().sum() > 0
    assert grad[0].abs().sum() == 0 and grad[2].abs().sum() == 0


def test_pose_regression_mode():
    inv = InverseSkinningNet(4, SkinningNetConfig(inverse_mode="pose"))
    assert inv.latents is None
    pose = torch.randn(3, 72) * 0.3
    assert pose_features(torch.zeros(1, 72)).abs().max() == 0
    code = inv.codes(pose=pose)
    assert code.shape == (3, 64)


def test_inverse_net_with_the_body_prior_starts_as_the_prior():
    inv = InverseSkinningNet(2, SkinningNetConfig(widths=(16, 16), inverse_prior="body"))
    x = torch.randn(2, 30, 3) * 0.3
    prior = torch.softmax(torch.randn(2, 30, 24) * 3, dim=-1)
    code = inv.codes(torch.tensor([0, 1]))
    assert torch.allclose(inv(x, BOX.expand(2, 2, 3), code, prior), prior, atol=1e-5)
    with pytest.raises(ValueError, match="nearest body weights"):
        inv(x, BOX.expand(2, 2, 3), code)
    plain = InverseSkinningNet(2, SkinningNetConfig(widths=(16, 16)))
    # the paper's net ignores a prior it is handed
    assert torch.equal(plain(x, BOX.expand(2, 2, 3), code, prior),
                       plain(x, BOX.expand(2, 2, 3), code))


def test_leaky_slope_is_applied():
    mlp = SkipMLP(2, (1, 1), skip_layer=None, negative_slope=0.3)
    with torch.no_grad():
        mlp.layers[0].weight.copy_(torch.tensor([[1.0, 0.0]]))
        mlp.layers[0].bias.zero_()
        mlp.layers[1].weight.fill_(1.0)
        mlp.layers[1].bias.zero_()
    # a negative pre-activation -2 comes out as slope * -2
    assert torch.isclose(mlp(torch.tensor([[-2.0, 5.0]]))[0, 0], torch.tensor(-0.6))
    assert torch.isclose(mlp(torch.tensor([[2.0, 5.0]]))[0, 0], torch.tensor(2.0))
    for slope in (0.2, 0.05):
        cfg = SkinningNetConfig(widths=(8, 8), leaky_slope=slope)
        for net in (ForwardSkinningNet(BOX, cfg), InverseSkinningNet(2, cfg)):
            assert [a.negative_slope for a in net.mlp.acts] == [slope, slope]
    assert SkinningNetConfig().leaky_slope == 0.2


def test_latent_init_std_is_applied():
    def std(**keys):
        inv = InverseSkinningNet(400, SkinningNetConfig(widths=(8,), **keys))
        return float(inv.latents.weight.detach().std())

    assert abs(std() - 1 / 8) < 0.01  # None: 1 / sqrt(64)
    assert abs(std(latent_dim=16) - 1 / 4) < 0.02
    assert abs(std(latent_init_std=0.5) - 0.5) < 0.03
    assert abs(std(latent_init_std=0.01, latent_dim=16) - 0.01) < 0.001
