"""The baselines of the surface figures (:func:`scanimate.eval.surface.evaluate_split`), one
module each; :mod:`scanimate.eval.baselines.base` says what a baseline is.

A new baseline is a :class:`~scanimate.eval.baselines.base.Baseline` subclass in a module of its
own here, and its line in :data:`REGISTRY`.
"""

from __future__ import annotations

from scanimate.eval.baselines.base import Baseline, BaselineInputs, TriMesh
from scanimate.eval.baselines.naked_body import NakedBody
from scanimate.eval.baselines.rigged_scan import RiggedScan

REGISTRY: dict[str, type[Baseline]] = {cls.name: cls for cls in (RiggedScan, NakedBody)}
"""The baselines by name, in the order the scorer builds them and the table lists them."""

__all__ = ["REGISTRY", "Baseline", "BaselineInputs", "NakedBody", "RiggedScan", "TriMesh"]
