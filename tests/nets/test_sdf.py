import pytest
import torch

from scanimate.nets.sdf import SDFNet, SDFNetConfig

SMALL = SDFNetConfig(widths=(64, 64, 64, 64), skip_layer=2, num_freqs=4, cond_dim=0)


@pytest.fixture
def one_thread():
    """Small batches run faster on one thread, and do not stall when the CPUs are shared."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _points(n: int, seed: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return torch.rand(1, n, 3, generator=gen) * 2 - 1


def _zero_radius(net: SDFNet, cond_dim: int, n: int = 200, r_max: float = 3.0) -> torch.Tensor:
    """Radius of the zero level set along random rays from the origin, by bisection."""
    gen = torch.Generator().manual_seed(7)
    u = torch.nn.functional.normalize(torch.randn(1, n, 3, generator=gen), dim=-1)
    cond = torch.zeros(1, n, cond_dim) if cond_dim else None
    lo, hi = torch.full((1, n, 1), 0.05), torch.full((1, n, 1), r_max)
    with torch.no_grad():
        for _ in range(25):
            mid = 0.5 * (lo + hi)
            inside = net(u * mid, cond)[0] < 0
            lo, hi = torch.where(inside, mid, lo), torch.where(inside, hi, mid)
    return 0.5 * (lo + hi).flatten()


def test_paper_layer_sizes_and_outputs():
    torch.manual_seed(0)
    net = SDFNet()
    assert net.in_dim == 3 * 17 + 92
    widths = [layer.out_features for layer in net.layers]
    # skip_reduce: the layer before the skip outputs 512 - in_dim so that cat(h, input) = 512
    assert widths == [512, 512, 512, 512 - net.in_dim, 512, 512, 1]
    assert net.layers[4].in_features == 512
    assert net.feature_dim == 512
    x, cond = _points(10, 0), torch.zeros(1, 10, 92)
    sdf, feat = net(x, cond)
    assert sdf.shape == (1, 10, 1) and feat.shape == (1, 10, 512)
    assert torch.allclose(net.sdf(x, cond), sdf[..., 0])
    assert hasattr(net.layers[0], "parametrizations")  # weight normalised


def test_literal_widths_without_skip_reduce():
    cfg = SDFNetConfig(widths=(32, 32, 20, 32), skip_layer=3, skip_reduce=False, num_freqs=0)
    net = SDFNet(cfg)
    assert [layer.out_features for layer in net.layers] == [32, 32, 20, 32, 1]
    assert net.layers[3].in_features == 20 + 3 + 92
    with pytest.raises(ValueError):
        SDFNet(SDFNetConfig(widths=(64, 64), skip_layer=1, skip_reduce=True))  # 64 < in_dim
    with pytest.raises(ValueError):
        SDFNet(SDFNetConfig(skip_layer=0))


def test_rejects_bad_conditioning():
    net = SDFNet(SMALL)
    with pytest.raises(ValueError):
        net(_points(4, 0), torch.zeros(1, 4, 5))
    net = SDFNet(SDFNetConfig(widths=(32, 32), skip_layer=None, num_freqs=0, cond_dim=6))
    with pytest.raises(ValueError):
        net(_points(4, 0), None)
    with pytest.raises(ValueError):
        net(_points(4, 0), torch.zeros(1, 3, 6))


def test_geometric_init_is_a_sphere(one_thread):
    """Paper sizes: f ~ |x| - r, negative inside, |grad f| ~ 1 (tolerances from 10 seeds)."""
    torch.manual_seed(0)
    radius = 1.0
    net = SDFNet(SDFNetConfig(init_radius=radius))
    x = _points(3000, 1)
    cond = 0.3 * torch.randn(1, 3000, 92, generator=torch.Generator().manual_seed(2))
    sdf, grad = net.gradient(x, cond, create_graph=False)
    ref = x.norm(dim=-1, keepdim=True) - radius
    assert (sdf - ref).abs().mean() < 0.2 * radius
    far = ref.abs() > 0.3 * radius
    assert ((sdf < 0) == (ref < 0))[far].float().mean() > 0.97
    assert net(torch.zeros(1, 1, 3), torch.zeros(1, 1, 92))[0].item() < 0  # origin inside
    rad = _zero_radius(net, 92)
    assert 0.8 < rad.mean() / radius < 1.2
    assert rad.min() > 0.55 * radius and rad.max() < 1.45 * radius
    norm = grad.norm(dim=-1)
    assert 0.8 < norm.mean() < 1.2 and (norm - 1).abs().mean() < 0.25


def test_encoding_and_conditioning_do_not_move_the_initial_sphere():
    """Inputs beyond xyz start with zero weights: f at init ignores the PE and the pose."""
    torch.manual_seed(0)
    net = SDFNet(SDFNetConfig(widths=(128, 128, 128, 128), skip_layer=2, num_freqs=6, cond_dim=8))
    x = _points(500, 3)
    a = net.sdf(x, torch.zeros(1, 500, 8))
    b = net.sdf(x, torch.randn(1, 500, 8))
    assert torch.allclose(a, b, atol=1e-6)
    w0 = net.layers[0].weight
    assert torch.count_nonzero(w0[:, 3:]) == 0 and torch.count_nonzero(w0[:, :3]) > 0


def test_zero_frequencies_and_no_conditioning():
    net = SDFNet(SDFNetConfig(widths=(32, 32), skip_layer=None, num_freqs=0, cond_dim=0))
    assert net.in_dim == 3
    sdf, feat = net(_points(6, 0))
    assert sdf.shape == (1, 6, 1) and feat.shape == (1, 6, 32)


def test_gradient_matches_finite_differences_and_keeps_graph():
    torch.manual_seed(0)
    net = SDFNet(SMALL).double()
    x = _points(8, 4).double()
    sdf, grad = net.gradient(x)
    assert grad.requires_grad  # create_graph: usable in an eikonal loss
    eps = 1e-6
    for axis in range(3):
        step = torch.zeros(3, dtype=torch.float64)
        step[axis] = eps
        fd = (net.sdf(x + step) - net.sdf(x - step)) / (2 * eps)
        assert torch.allclose(grad[..., axis], fd, atol=1e-6)
    eikonal = ((grad.norm(dim=-1) - 1) ** 2).mean()
    eikonal.backward()
    assert net.layers[0].parametrizations.weight.original1.grad is not None


def test_small_net_fits_a_sphere(one_thread):
    torch.manual_seed(0)
    net = SDFNet(
        SDFNetConfig(
            widths=(64, 64, 64, 64), skip_layer=2, num_freqs=2, cond_dim=0, init_radius=0.5
        )
    )
    center, radius = torch.tensor([0.15, -0.1, 0.05]), 0.35
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, [200], 0.1)
    gen = torch.Generator().manual_seed(0)
    for _ in range(300):
        x = torch.rand(1, 1024, 3, generator=gen) * 2 - 1
        target = (x - center).norm(dim=-1) - radius
        loss = (net.sdf(x) - target).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    x = _points(4000, 9)
    target = (x - center).norm(dim=-1) - radius
    with torch.no_grad():
        err = (net.sdf(x) - target).abs()
    assert err.mean() < 0.005 and err.max() < 0.1
    near = target.abs() < 0.05
    _, grad = net.gradient(x[:, near[0]], create_graph=False)
    assert ((grad.norm(dim=-1) - 1).abs().mean()) < 0.1


PAPER_LIKE = SDFNetConfig(widths=(48, 48, 40, 48), skip_layer=3, skip_reduce=True, num_freqs=3,
                          cond_dim=5)


@pytest.mark.parametrize("cfg", [PAPER_LIKE, SMALL,
                                 SDFNetConfig(widths=(32, 32), skip_layer=None, num_freqs=2,
                                              cond_dim=0, use_weight_norm=False)])
def test_value_and_gradient_is_forward_and_autograd(cfg):
    """The explicit reverse pass gives forward's values, autograd's gradient, and the same
    weight gradients of an eikonal + normal loss as double backpropagation."""
    torch.manual_seed(3)
    net = SDFNet(cfg).double()
    with torch.no_grad():  # away from the sphere init, so every weight matters
        for p in net.parameters():
            p.add_(0.05 * torch.randn_like(p))
    x = _points(40, 5).double()
    cond = torch.randn(1, 40, cfg.cond_dim, dtype=torch.float64) if cfg.cond_dim else None
    target = torch.nn.functional.normalize(torch.randn(1, 40, 3, dtype=torch.float64), dim=-1)

    def loss_of(grad):
        return ((grad.norm(dim=-1) - 1) ** 2).mean() + (grad - target).norm(dim=-1).mean()

    sdf, feature = net(x, cond)
    sdf_ref, grad_ref = net.gradient(x, cond)
    loss_of(grad_ref).backward()
    def grads():  # the last bias does not move the gradient: no grad there
        return [torch.zeros_like(p) if p.grad is None else p.grad.clone()
                for p in net.parameters()]

    want = grads()
    net.zero_grad()
    sdf_e, feature_e, grad_e = net.value_and_gradient(x, cond)
    loss_of(grad_e).backward()
    got = grads()
    assert torch.allclose(sdf_e, sdf, atol=1e-12) and torch.allclose(feature_e, feature)
    assert torch.allclose(grad_e, grad_ref, atol=1e-12)
    # softplus turns linear where beta z > 20 (slope exactly 1, sigmoid's 1 - 2e-9)
    assert all(torch.allclose(g, w, atol=1e-7) for g, w in zip(got, want, strict=True))


def test_value_and_gradient_in_bfloat16_is_close_and_float32():
    from scanimate.nets.mlp import matmul_precision

    torch.manual_seed(0)
    net = SDFNet(PAPER_LIKE)
    x = _points(500, 1)
    cond = torch.randn(1, 500, PAPER_LIKE.cond_dim)
    sdf, _, grad = net.value_and_gradient(x, cond)
    with matmul_precision(torch.bfloat16):
        sdf_b, feature_b, grad_b = net.value_and_gradient(x, cond)
        sdf_f, _ = net(x, cond)
    assert sdf_b.dtype == grad_b.dtype == feature_b.dtype == sdf_f.dtype == torch.float32
    assert not torch.equal(grad_b, grad)  # the reduced precision was used
    assert (sdf_b - sdf).abs().max() < 0.02 and (sdf_f - sdf).abs().max() < 0.02
    rel = ((grad_b - grad).norm(dim=-1) / grad.norm(dim=-1)).mean()
    assert rel < 0.02
