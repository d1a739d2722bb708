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
