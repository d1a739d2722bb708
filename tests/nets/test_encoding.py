import pytest
import torch

from scanimate.nets.encoding import PositionalEncoding


@pytest.mark.parametrize("include_input", [True, False])
def test_backward_to_input_is_the_chain_rule(include_input):
    enc = PositionalEncoding(4, include_input=include_input).double()
    x = torch.randn(2, 7, 3, dtype=torch.float64, requires_grad=True)
    grad_out = torch.randn(2, 7, enc.out_dim, dtype=torch.float64)
    (want,) = torch.autograd.grad(enc(x), x, grad_out)
    got = enc.backward_to_input(x.detach(), grad_out)
    assert torch.allclose(got, want, atol=1e-12)
