"""optimizer_step: the logged values are read back every read_every steps and at the last one,
and how often they are read does not change the training; staging to the device."""

import pytest
import torch

from scanimate.train.loop import adam_with_decays, optimizer_step, staged


def train(read_every: int, total: int = 7):
    torch.manual_seed(0)
    net = torch.nn.Linear(3, 1)
    opt, sched = adam_with_decays(net.parameters(), 0.05, total, [0.5], 0.1)
    x = torch.randn(32, 3)
    y = x @ torch.tensor([[1.0], [-2.0], [0.5]])
    seen, returned = [], []
    for it in range(total):
        loss = (net(x) - y).pow(2).mean()
        returned.append(optimizer_step(loss, {"l2": loss}, net, opt, sched, it, total,
                                       on_step=lambda i, n, v: seen.append((i, v)),
                                       clip_norm=10.0, read_every=read_every))
    return net, seen, returned


def test_values_are_read_every_n_steps_and_at_the_last():
    _, seen, returned = train(read_every=3)
    read = [i for i, v in seen if v]
    assert read == [3, 6, 7]
    assert [i for i, _ in seen] == list(range(1, 8))  # the callback still sees every step
    assert all(set(returned[i - 1]) == {"l2", "lr", "grad_norm"} for i in read)
    assert all(returned[i - 1] == {} for i in range(1, 8) if i not in read)


def test_reading_less_often_trains_the_same_weights_and_reads_the_same_losses():
    every, _, every_values = train(read_every=1)
    rarely, _, rare_values = train(read_every=4)
    assert torch.equal(every.weight, rarely.weight) and torch.equal(every.bias, rarely.bias)
    assert rare_values[3] == every_values[3] and rare_values[-1] == every_values[-1]


def test_staging_keeps_a_cpu_tensor_as_it_is():
    t = torch.arange(6.0).reshape(2, 3)
    assert staged(t, torch.device("cpu")) is t


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_staging_copies_the_values_to_a_gpu_through_pinned_memory():
    t = torch.arange(6.0).reshape(2, 3)
    on_gpu = staged(t, torch.device("cuda"))
    assert on_gpu.is_cuda and torch.equal(on_gpu.cpu(), t)
