"""Body models (open anny24, user-supplied SMPL), kinematics, linear blend skinning and the
body-weight field over canonical space.

The skeleton's constants (:mod:`scanimate.body.skeleton`, numpy only) are imported at once;
the models and their loaders, which need torch, on first use, so that torch-free modules (the
subject reader, :mod:`scanimate.data.dataset`) can read the skeleton's constants."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from scanimate.body.skeleton import JOINT_NAMES, NUM_JOINTS, NUM_POSE, PARENTS, vitruvian_pose

if TYPE_CHECKING:
    from scanimate.body.loaders import load_anny24, load_body_model, load_smpl
    from scanimate.body.model import BodyModel, BodyOutput

_LAZY = {"BodyModel": "model", "BodyOutput": "model", "load_anny24": "loaders",
         "load_body_model": "loaders", "load_smpl": "loaders"}
"""Names imported from their submodule (which imports torch) on first access."""

__all__ = [
    "BodyModel",
    "BodyOutput",
    "JOINT_NAMES",
    "NUM_JOINTS",
    "NUM_POSE",
    "PARENTS",
    "load_anny24",
    "load_body_model",
    "load_smpl",
    "vitruvian_pose",
]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
