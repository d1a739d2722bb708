"""One frame's pose and translation refined so that the trained avatar meets its scan.

A thin avatar wrapper over :class:`scanimate.fit.surface_refine.SurfaceRefiner`, whose module
docstring gives the energy: the avatar's skinned canonical surface
(:func:`scanimate.animate.refine.sample_avatar_surface`, extracted once per frame at the
starting pose) against the scan, with the fit's priors and a pull towards the start. The refined
pose is kept only when it lowers the energy.
"""

from __future__ import annotations

import numpy as np

from scanimate.animate.refine import avatar_refiner, avatar_samples_for
from scanimate.config import RefitConfig
from scanimate.fit.prior import PosePrior
from scanimate.fit.surface_refine import RefineResult

RefitResult = RefineResult
"""One frame's refit (:class:`scanimate.fit.surface_refine.RefineResult`)."""


class Refitter:
    """Refits frames with one avatar.

    Args:
        avatar: a :class:`scanimate.animate.avatar.Avatar`.
        config: the settings.
        prior: the pose prior (default: the shipped one).
    """

    def __init__(self, avatar, config: RefitConfig | None = None,
                 prior: PosePrior | None = None) -> None:
        self.avatar = avatar
        self.cfg = config or RefitConfig()
        self.refiner = avatar_refiner(avatar, self.cfg, prior)

    def _draw(self, motion: np.ndarray | None):
        return None if motion is None else avatar_samples_for(self.avatar, self.cfg, motion)

    def refit_frame(self, scan, pose: np.ndarray, transl: np.ndarray,
                    motion: np.ndarray | None = None) -> RefitResult:
        """Refine one frame: ``scan`` (a :class:`~scanimate.data.meshio.Mesh`) in world space
        (metres), the starting (72,) ``pose`` (radians) and (3,) ``transl`` (metres);
        ``motion``: the frame's (L, 99) recent motion, for a surface that sees it
        (:meth:`~scanimate.animate.avatar.Avatar.frame_motion`)."""
        return self.refiner.refine(scan, pose, transl, samples_for=self._draw(motion))

    def refit_best(self, scan, starts, motion: np.ndarray | None = None) -> RefitResult:
        """Refine one frame from each (pose, transl) of ``starts`` (as :meth:`refit_frame`)
        and keep the result of least energy (``start``: its index)."""
        return self.refiner.refine_best(scan, starts, self._draw(motion))
