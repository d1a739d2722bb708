"""A trained avatar as a skinned surface to refine poses with.

:func:`sample_avatar_surface` extracts the avatar's canonical surface for a pose and draws
points on it with their normals and the forward skinning weights of g^c;
:func:`avatar_refiner` is the :class:`~scanimate.fit.surface_refine.SurfaceRefiner` of those
points (the avatar's rest joints, skeleton and canonical pose). ``scanimate refit``
(:mod:`scanimate.refit.refine`) and ``scanimate eval``'s per-method poses for the avatars both
use it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from scanimate.config import RefitConfig
from scanimate.fit.prior import PosePrior
from scanimate.fit.surface_refine import SkinnedSamples, SurfaceRefiner, sample_mesh_surface


@torch.no_grad()
def sample_avatar_surface(avatar, pose: np.ndarray, count: int, resolution: int = 96,
                          seed: int = 0, motion: np.ndarray | None = None) -> SkinnedSamples:
    """``count`` points drawn uniformly (by area) on the avatar's canonical surface for a
    (72,) ``pose`` (and the frame's (L, 99) recent ``motion``, for a surface that sees it),
    extracted on about ``resolution``^3 cells, with their normals and g^c's weights, on the
    avatar's device.

    Args:
        avatar: a :class:`scanimate.animate.avatar.Avatar`.
    """
    verts, faces, _ = avatar.canonical_mesh(np.asarray(pose, dtype=np.float32), resolution,
                                            motion=motion)
    if len(faces) == 0:
        from scanimate.errors import InputError

        raise InputError("the avatar's surface is empty for this pose (untrained geometry?)",
                         avatar.run_dir)
    return sample_mesh_surface(verts, faces, count, seed, avatar.skinning_weights,
                               avatar.device)


def avatar_samples_for(avatar, config: RefitConfig, motion: np.ndarray | None = None
                       ) -> Callable[[np.ndarray], SkinnedSamples]:
    """(72,) pose -> :func:`sample_avatar_surface` at that pose with ``config``'s points,
    resolution and seed (and a frame's (L, 99) recent ``motion``, for a surface that sees
    it): what a :class:`~scanimate.fit.surface_refine.SurfaceRefiner` draws a frame's
    surface with."""

    def samples_for(pose: np.ndarray) -> SkinnedSamples:
        return sample_avatar_surface(avatar, pose, config.avatar_points, config.resolution,
                                     config.seed, motion)

    return samples_for


def avatar_refiner(avatar, config: RefitConfig | None = None,
                   prior: PosePrior | None = None) -> SurfaceRefiner:
    """The refiner of frames' poses for ``avatar`` (a
    :class:`scanimate.animate.avatar.Avatar`): its canonical surface is drawn afresh at each
    frame's starting pose (``config.avatar_points`` points, extracted at
    ``config.resolution``)."""
    cfg = config or RefitConfig()
    dev = avatar.device
    return SurfaceRefiner(avatar_samples_for(avatar, cfg),
                          avatar.rest_joints.to(dev, torch.float32),
                          avatar.subject.body.parents, avatar.canonical_pose.to(dev), cfg, prior)
