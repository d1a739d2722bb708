"""Pose conditioning of the implicit surface: local and global pose encodings
(docs/method.md#local-pose-encoding).

Shape names: ``B`` frames, ``N`` points, ``J`` = 24 skinning joints, ``K`` = 23 non-root joints
(column ``k`` stands for joint ``k + 1``; the root's rotation is the global orientation, which is
removed before skinning, so it has no feature).

Each non-root joint's local rotation becomes a 4-vector ``(axis * sin(a/2), cos(a/2) - 1)``: the
unit quaternion ``(x, y, z, w)`` minus the identity ``(0, 0, 0, 1)``, zero at rest. 23 x 4 = 92.

The local encoding scales joint ``k``'s 4-vector by ``m_k = sum_i w_i M[i, k]``, where ``w`` are
the point's skinning weights from g^c and ``M`` is the fixed (24, 23) map of
:func:`ancestor_map`, so a point only sees the joints of its own kinematic chain. The global
encoding (ablation) feeds the same 92 numbers to every point, unmasked.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from scanimate.body.skeleton import PARENTS
from scanimate.body.weight_field import LEG_JOINTS

FEATURE_DIM = 4
"""Size of one joint's rotation feature."""


def joint_rotation_features(pose: Tensor) -> Tensor:
    """Quaternion-minus-identity features of the 23 non-root joints.

    Args:
        pose: (B, 72) or (B, 24, 3) axis-angle, radians, SMPL joint order (joint 0, the global
            orientation, is dropped).

    Returns:
        (B, 23, 4): ``(axis * sin(a/2), cos(a/2) - 1)`` with ``a = |axis-angle|``. Exactly zero
        for a zero rotation; smooth (and differentiable) at ``a = 0``.
    """
    if pose.dim() == 2:
        if pose.shape[1] % 3:
            raise ValueError(f"pose must be (B, 3J), got {tuple(pose.shape)}")
        pose = pose.reshape(pose.shape[0], -1, 3)
    if pose.dim() != 3 or pose.shape[-1] != 3:
        raise ValueError(f"pose must be (B, 72) or (B, 24, 3), got {tuple(pose.shape)}")
    rotvec = pose[:, 1:]  # (B, K, 3)
    # Safe norm: exactly 0 at rest, and no infinite sqrt derivative there (the where's other
    # branch gets the gradient at 0).
    sq = (rotvec * rotvec).sum(-1, keepdim=True)
    nonzero = sq > 0
    angle = torch.where(nonzero, torch.sqrt(torch.where(nonzero, sq, torch.ones_like(sq))), 0.0)
    # sin(a/2) / a = 0.5 * sinc(a / (2 pi)) with torch's normalised sinc: finite at a = 0.
    xyz = rotvec * (0.5 * torch.sinc(angle / (2.0 * torch.pi)))
    # cos(a/2) - 1 = -2 sin^2(a/4): no cancellation for small angles.
    w = -2.0 * torch.sin(0.25 * angle) ** 2
    return torch.cat([xyz, w], dim=-1)


def _chain(joint: int, parents: np.ndarray, levels: int) -> list[int]:
    """``joint`` followed by at most ``levels`` of its ancestors, nearest first."""
    out = [joint]
    j = joint
    for _ in range(levels):
        j = int(parents[j])
        if j < 0:
            break
        out.append(j)
    return out


POSE_MAP_SEES = ("ancestors", "descendants", "legs")
"""The readings of the map M (``geometry.pose_map_sees``, :func:`ancestor_map`)."""


def ancestor_map(
    parents: np.ndarray | None = None, levels: int = 4, sees: str = "ancestors"
) -> Tensor:
    """The fixed (24, 23) map M from skinning joints (rows) to non-root joint features (columns).

    Reading of "itself and its ancestors up to ``levels`` levels": the chain of a joint ``j`` is
    ``j, parent(j), parent^2(j), ..., parent^levels(j)`` (``levels`` generations above ``j``,
    fewer near the root; the root itself is a row but never a column). ``levels=4`` is the
    authors' ``n_traverse = 4``; ``levels=3`` stops at ``parent^3``.

    Two directions of the relation (config: ``geometry.pose_map_sees``):
      * ``sees="ancestors"`` (this function's default; the ``fast`` preset): ``M[i, k] != 0``
        iff joint ``k + 1`` is in the chain of joint ``i``. A point skinned to joint ``i`` sees
        the rotations of ``i`` and of its ancestors, i.e. the joints that move it (a left-knee
        point sees knee and hip). This is the reading "a point sees only the joints that move
        it" of docs/method.md#local-pose-encoding.
      * ``sees="descendants"`` (the config default; the ``paper`` preset): ``M[i, k] != 0`` iff
        joint ``i`` is in the chain of joint ``k + 1``, so ``m_k`` collects the weights of joint
        ``k + 1`` and its ancestors. This is the reading "each joint collects its own weight
        and its ancestors'" of docs/method.md#local-pose-encoding and what the authors'
        ``get_posemap('both', n_joints, parents, n_traverse)`` builds; a point skinned to joint
        ``i`` sees ``i`` and the joints below it (a left-knee point sees knee, ankle and foot).
      * ``sees="legs"`` (impl, issue 29): "ancestors", and a point skinned to a joint of
        either leg (:data:`scanimate.body.weight_field.LEG_JOINTS`) sees every joint of both
        legs as well, since the cloth of a skirt between the legs is shaped by the two legs
        together.

    Normalisation: each column is divided by its sum (every column has at least one entry, the
    joint itself), so ``M.sum(0) == 1``. Rows do not sum to 1, and neither does ``m = w @ M``.

    Args:
        parents: (24,) parent indices, -1 for the root; default the SMPL tree.
        levels: ancestor generations in a chain (>= 0).
        sees: "ancestors", "descendants" or "legs", see above.

    Returns:
        (24, 23) float32.
    """
    parents = PARENTS if parents is None else np.asarray(parents)
    if levels < 0:
        raise ValueError(f"levels must be >= 0, got {levels}")
    if sees not in POSE_MAP_SEES:
        raise ValueError(f"sees must be one of {', '.join(POSE_MAP_SEES)}, got {sees!r}")
    num = len(parents)
    if parents[0] != -1 or (parents[1:] < 0).any():
        raise ValueError("parents must have the root at index 0 and only there")
    relation = np.zeros((num, num - 1), dtype=np.float64)
    for i in range(num):
        for j in _chain(i, parents, levels):
            if sees in ("ancestors", "legs") and j > 0:
                relation[i, j - 1] = 1.0  # point on i sees joint j (i itself or an ancestor)
            elif sees == "descendants" and i > 0:
                relation[j, i - 1] = 1.0  # column of joint i collects rows i and its ancestors
    if sees == "legs":
        legs = [j for j in LEG_JOINTS if j < num]
        for i in legs:
            relation[i, [j - 1 for j in legs]] = 1.0
    relation /= relation.sum(0, keepdims=True)
    return torch.from_numpy(relation).float()


def _check_inputs(weights: Tensor, features: Tensor) -> None:
    if weights.dim() != 3 or features.dim() != 3 or features.shape[-1] != FEATURE_DIM:
        raise ValueError(
            f"expected weights (B, N, J) and features (B, K, 4), got {tuple(weights.shape)} "
            f"and {tuple(features.shape)}"
        )
    if weights.shape[0] != features.shape[0]:
        raise ValueError(f"batch sizes differ: {weights.shape[0]} vs {features.shape[0]}")


class LocalPoseEncoding(nn.Module):
    """p(x): per-point pose features masked by the point's kinematic chain.

    Args:
        pose_map: (24, 23) map M, default :func:`ancestor_map` of the SMPL tree.
    """

    def __init__(self, pose_map: Tensor | None = None):
        super().__init__()
        pose_map = ancestor_map() if pose_map is None else pose_map.float()
        self.register_buffer("pose_map", pose_map)

    @property
    def out_dim(self) -> int:
        return self.pose_map.shape[1] * FEATURE_DIM

    def joint_mask(self, weights: Tensor) -> Tensor:
        """(B, N, 24) skinning weights -> (B, N, 23) per-joint scales ``m = w @ M``."""
        return weights @ self.pose_map.to(weights.dtype)

    def forward(self, weights: Tensor, features: Tensor) -> Tensor:
        """Local pose encoding.

        Args:
            weights: (B, N, 24) skinning weights of g^c at the canonical points.
            features: (B, 23, 4) from :func:`joint_rotation_features`.

        Returns:
            (B, N, 92): joint ``k``'s 4-block is ``m_k * features[:, k]``.
        """
        _check_inputs(weights, features)
        return self.masked(self.joint_mask(weights), features)

    @staticmethod
    def masked(mask: Tensor, features: Tensor) -> Tensor:
        """(B, N, 23) per-joint scales (:meth:`joint_mask`) and (B, 23, 4) features ->
        (B, N, 92), joint ``k``'s 4-block ``mask_k * features[:, k]``: :meth:`forward` for a
        caller that also needs the mask."""
        return (mask[..., None] * features[:, None]).flatten(-2)


class GlobalPoseEncoding(nn.Module):
    """Ablation: the whole 92-vector, unmasked, broadcast to every point."""

    def __init__(self, num_joints: int = len(PARENTS)):
        super().__init__()
        self.num_features = num_joints - 1

    @property
    def out_dim(self) -> int:
        return self.num_features * FEATURE_DIM

    def forward(self, weights: Tensor, features: Tensor) -> Tensor:
        """(B, N, 24) weights (only N is used) and (B, 23, 4) features -> (B, N, 92)."""
        _check_inputs(weights, features)
        flat = features.flatten(1)
        return flat[:, None].expand(-1, weights.shape[1], -1)
