import pytest
import torch

from scanimate.errors import InputError
from scanimate.utils.device import cpu_has_amx, resolve_precision


def test_resolve_precision():
    cpu = torch.device("cpu")
    assert resolve_precision("float32", cpu) is None
    assert resolve_precision("bf16", cpu) is torch.bfloat16
    assert resolve_precision("tf32", cpu) is torch.float32
    assert resolve_precision("auto", cpu) is (torch.bfloat16 if cpu_has_amx() else None)
    with pytest.raises(InputError, match="unknown precision 'half'"):
        resolve_precision("half", cpu)
