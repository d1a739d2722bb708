import torch

from scanimate.nets.mlp import SkipMLP, full_precision, matmul_precision


def test_matmul_precision_runs_the_block_in_bfloat16_and_returns_float32():
    torch.manual_seed(0)
    mlp = SkipMLP(6, (32, 32, 4), skip_layer=1)
    x = torch.randn(100, 6)
    plain = mlp(x)
    with matmul_precision(torch.bfloat16):
        reduced = mlp(x)
    again = mlp(x)  # the context is left: float32 again
    assert reduced.dtype == torch.float32
    assert not torch.equal(reduced, plain)
    assert (reduced - plain).abs().max() < 0.05 * plain.abs().max()
    assert torch.equal(again, plain)
    reduced_sum = None
    with matmul_precision(torch.bfloat16):
        reduced_sum = mlp(x).sum()
    reduced_sum.backward()  # the backward pass runs outside the context
    assert mlp.layers[0].weight.grad.dtype == torch.float32


def test_full_precision_keeps_float64():
    assert full_precision(torch.zeros(2, dtype=torch.float64)).dtype == torch.float64
    assert full_precision(torch.zeros(2, dtype=torch.bfloat16)).dtype == torch.float32


def test_tf32_allows_tf32_cuda_products_inside_only_and_is_float32_on_the_cpu():
    torch.manual_seed(0)
    mlp = SkipMLP(6, (32, 32, 4), skip_layer=1)
    x = torch.randn(100, 6)
    before = torch.backends.cuda.matmul.fp32_precision
    with matmul_precision(torch.float32):
        assert torch.backends.cuda.matmul.fp32_precision == "tf32"
        inside = mlp(x)
        with matmul_precision(torch.bfloat16):  # nested: bf16 autocast, then back to tf32
            assert mlp(x).dtype == torch.float32
        assert torch.backends.cuda.matmul.fp32_precision == "tf32"
    assert torch.backends.cuda.matmul.fp32_precision == before
    assert torch.equal(inside, mlp(x))  # no autocast: on a CPU the same float32 products
