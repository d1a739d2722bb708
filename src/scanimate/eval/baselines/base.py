"""What a baseline of the surface figures is: a method other than the scored avatar that gives a
world-space mesh for each held-out frame, scored by :func:`scanimate.eval.surface.evaluate_split`
with the same code, on the same frames and the same reference points as the avatar.

A baseline is a :class:`Baseline` subclass in a module of its own in this package, listed in the
package's ``REGISTRY``: it is built once per split from the scored run and its subject
(:meth:`Baseline.build`), then asked for its surface in each frame's pose
(:meth:`Baseline.posed_mesh`); the pose is passed in, so that a baseline can be scored in a pose
other than the frame's fit. The scorer's per-method poses are those of :meth:`Baseline.refine`:
the frame's pose refined against the frame's scan for the baseline's own surface (None: the
baseline has no refinement of its own and is scored in the pose it is given).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from scanimate.config import RefitConfig
from scanimate.fit.surface_refine import RefineResult


@dataclass
class TriMesh:
    """A triangle mesh in world space: vertices (V, 3) float64 metres, faces (F, 3) int64."""

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None = None  # (V, 3) in [0, 1], for pictures only
    canonical: np.ndarray | None = None  # (V, 3) an avatar mesh's canonical vertices


@dataclass(frozen=True)
class BaselineInputs:
    """What a baseline is built from.

    Attributes:
        avatar: the :class:`~scanimate.animate.avatar.Avatar` being scored; baselines take its
            subject (body model, shape), its canonical pose and its run's settings from it, so
            that every method models the same subject.
        subject_dir: the subject directory holding the scored split.
        rig_frame: id of the scan that a scan-based baseline uses (None: the first training
            frame).
        refit: the settings of :meth:`Baseline.refine` (None: RefitConfig's defaults).
    """

    avatar: object
    subject_dir: Path
    rig_frame: str | None = None
    refit: RefitConfig | None = None
    """Settings of the baselines' pose refinement (None: the defaults)."""

    @property
    def body(self):
        """The subject's :class:`~scanimate.body.BodyModel`."""
        return self.avatar.subject.body

    @property
    def betas(self) -> np.ndarray | None:
        """(K,) the subject's shape coefficients, for frames whose fit has none."""
        return self.avatar.subject.betas


class Baseline(ABC):
    """One baseline method of the surface figures."""

    name: ClassVar[str]
    """Its key in the figures' JSON (``methods``) and in ``evaluate_split(baselines=...)``."""
    label: ClassVar[str]
    """Its row in the report table."""
    pose_note: ClassVar[str] = "the frame's fit (no refinement of its own)"
    """How its per-method poses are found, for the figures' JSON (``pose_refinement``)."""

    @classmethod
    @abstractmethod
    def build(cls, inputs: BaselineInputs) -> Baseline:
        """The baseline for the run and subject of ``inputs`` (once per scored split)."""

    @abstractmethod
    def posed_mesh(self, frame, pose: np.ndarray, transl: np.ndarray) -> TriMesh:
        """The baseline's surface for a dataset frame, world space (metres).

        Args:
            frame: the :class:`~scanimate.data.dataset.Frame` scored (its id, shape, scan).
            pose: (72,) axis-angle pose, radians (the frame's fit, or one refined for this
                baseline).
            transl: (3,) root translation, metres.
        """

    def refine(self, frame, scan, pose: np.ndarray, transl: np.ndarray
               ) -> RefineResult | None:
        """The frame's pose refined so that this baseline's surface meets ``scan`` (the
        per-method poses of the scorer); None (this default): the baseline has no
        refinement of its own and is scored in ``pose`` and ``transl`` as given.

        Args:
            frame: the :class:`~scanimate.data.dataset.Frame` scored (its id, shape).
            scan: the frame's scan in world space (``vertices`` (V, 3) metres, ``faces``);
                never the reference surface that the figures are measured against.
            pose: (72,) the starting pose, radians (the frame's fit); transl: (3,) metres.
        """
        return None

    def info(self) -> dict | None:
        """JSON-able facts that the scorer writes under the split's ``result[name]`` (None:
        nothing)."""
        return None


def frame_betas(frame, default: np.ndarray | None = None) -> np.ndarray | None:
    """(K,) float32 shape of a frame's fit; ``default`` (the subject's) when the fit has none;
    None when neither has any."""
    if len(frame.betas):
        return np.asarray(frame.betas, dtype=np.float32)
    return default if default is not None and default.size else None
