"""Points on a trained avatar's canonical surface, and posing them differentiably.

:func:`sample_avatar_surface` extracts the avatar's canonical surface for a pose and draws
points on it with their normals and the forward skinning weights of g^c; :func:`pose_samples`
skins them to a pose and places them in the world, differentiable in the pose and translation
(the canonical points and weights held fixed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from scanimate.body import lbs
from scanimate.mesh.normals import face_normals
from scanimate.mesh.sampling import sample_surface


@dataclass
class SkinnedSamples:
    """Points on the avatar's canonical surface.

    Attributes:
        points: (S, 3) canonical positions, metres.
        normals: (S, 3) unit outward normals in canonical space.
        weights: (S, J) forward skinning weights (rows sum to 1).
    """

    points: Tensor
    normals: Tensor
    weights: Tensor


@torch.no_grad()
def sample_avatar_surface(avatar, pose: np.ndarray, count: int, resolution: int = 96,
                          seed: int = 0) -> SkinnedSamples:
    """``count`` points drawn uniformly (by area) on the avatar's canonical surface for a
    (72,) ``pose``, extracted on about ``resolution``^3 cells, with their normals and g^c's
    weights, on the avatar's device.

    Args:
        avatar: a :class:`scanimate.animate.avatar.Avatar`.
    """
    verts, faces, _ = avatar.canonical_mesh(np.asarray(pose, dtype=np.float32), resolution)
    if len(faces) == 0:
        from scanimate.errors import InputError

        raise InputError("the avatar's surface is empty for this pose (untrained geometry?)",
                         avatar.run_dir)
    points, face = sample_surface(verts, faces, count, seed)
    normals = face_normals(verts, faces, unit=True)[face]
    dev = avatar.device
    x = torch.as_tensor(points, dtype=torch.float32, device=dev)
    return SkinnedSamples(x, torch.as_tensor(normals, dtype=torch.float32, device=dev),
                          avatar.skinning_weights(x))


def pose_samples(samples: SkinnedSamples, pose: Tensor, transl: Tensor, rest_joints: Tensor,
                 parents: Sequence[int] | np.ndarray, canonical_pose: Tensor
                 ) -> tuple[Tensor, Tensor]:
    """Skin canonical samples to poses and place them in the world
    (:func:`scanimate.body.lbs.canonical_to_world`, as
    :meth:`scanimate.animate.avatar.Avatar.skin` does), differentiably in the pose and
    translation.

    Args:
        pose: (B, 72) axis-angle, radians; transl: (B, 3) metres.
        rest_joints: (J, 3) rest joints of the subject's shape, metres.
        canonical_pose: (72,) the canonical space's pose.

    Returns:
        world points (B, S, 3) metres and their unit normals (B, S, 3).
    """
    return lbs.canonical_to_world(samples.points[None], samples.weights, pose, transl,
                                  rest_joints, parents, canonical_pose, samples.normals[None])
