"""The torch device a command runs on."""

from __future__ import annotations

import os

import torch

from scanimate.errors import InputError


def resolve_device(name: str) -> torch.device:
    """"auto" -> CUDA when available (this rank's GPU under torchrun), else the CPU; any other
    name is passed to ``torch.device`` ("cpu", "cuda:1", ...)."""
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        return torch.device("cpu")
    try:
        return torch.device(name)
    except RuntimeError as exc:
        raise InputError(f"unknown device {name!r}") from exc


PRECISIONS = ("float32", "tf32", "bf16", "auto")


def resolve_precision(name: str, device: torch.device) -> torch.dtype | None:
    """The dtype of the nets' matrix products in training (``RunConfig.precision``): None for
    "float32", ``torch.bfloat16`` for "bf16"; "auto" is bf16 on a CUDA device that supports it
    and on a CPU with AMX tiles (bf16 matrix units), float32 elsewhere."""
    if name not in PRECISIONS:
        raise InputError(f"unknown precision {name!r}; choose from {', '.join(PRECISIONS)}")
    if name == "float32":
        return None
    if name == "tf32":
        return torch.float32
    if name == "bf16":
        return torch.bfloat16
    if device.type == "cuda":
        return torch.bfloat16 if torch.cuda.is_bf16_supported() else None
    return torch.bfloat16 if device.type == "cpu" and cpu_has_amx() else None


def cpu_has_amx() -> bool:
    """True when this CPU has AMX tiles (Intel Sapphire Rapids and later)."""
    probe = getattr(torch.cpu, "_is_amx_tile_supported", None)
    return bool(probe()) if probe is not None else False
