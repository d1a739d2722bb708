"""Recent motion as an input of the implicit surface (opt-in; docs/method.md#recent-motion).

A pose-conditioned surface sees no history, so the lag and swing of loose cloth is noise to it.
With ``geometry.motion_lags`` set, f also sees how the body moved over the last few tenths of
a second: for each lag ``l`` (seconds) the change of every joint's rotation feature between
``t - l`` and ``t`` and the root's own motion over that time, seen from the body at ``t``.

Shape names: ``B`` frames, ``N`` points, ``L`` lags, ``K`` = 23 non-root joints, ``J`` = 24.

Per lag, :data:`MOTION_DIM` = 99 numbers:
  * ``K * 4`` = 92: ``q_k(t) - q_k(t - l)``, the difference of the quaternion-minus-identity
    features of :func:`~scanimate.nets.pose_encoding.joint_rotation_features`;
  * 4: the root's rotation from ``t`` to ``t - l`` in the body's frame at ``t``,
    ``R_0(t)^T R_0(t - l)``, as quaternion minus identity (zero when the body did not turn);
  * 3: where the root was at ``t - l``, in metres in the body's frame at ``t``:
    ``R_0(t)^T (T(t - l) - T(t))`` (zero when it did not move).
All 99 are exactly zero for a body that held still, which is what a caller without a history
passes.
"""

from __future__ import annotations

import roma
import torch
from torch import Tensor, nn

from scanimate.body.lbs import axis_angle_to_matrix
from scanimate.nets.pose_encoding import FEATURE_DIM, joint_rotation_features

NUM_JOINT_FEATURES = 23
"""Non-root joints whose rotation change is a feature."""

ROOT_DIM = 7
"""The root's rotation (4) and displacement (3) per lag."""

MOTION_DIM = NUM_JOINT_FEATURES * FEATURE_DIM + ROOT_DIM
"""Numbers per lag."""


def _matrix_features(rotation: Tensor) -> Tensor:
    """(B, 3, 3) rotations -> (B, 4) quaternion minus identity, ``(v sin(a/2), cos(a/2) - 1)``."""
    q = roma.rotmat_to_unitquat(rotation)  # (x, y, z, w)
    q = torch.where(q[..., 3:] < 0, -q, q)  # the half-turn side with w >= 0
    return torch.cat([q[..., :3], q[..., 3:] - 1.0], dim=-1)


def motion_features(pose: Tensor, transl: Tensor, past_pose: Tensor, past_transl: Tensor
                    ) -> Tensor:
    """The recent motion of a body, per lag.

    Args:
        pose: (B, 72) axis-angle (radians, SMPL order) at time t.
        transl: (B, 3) translation at t, metres.
        past_pose: (B, L, 72) the poses at ``t - l`` for each lag.
        past_transl: (B, L, 3) the translations at ``t - l``, metres.

    Returns:
        (B, L, 99): per lag the joints' feature change, then the root's rotation and
        displacement (module docstring). Zero where the past equals the present.
    """
    if pose.dim() != 2 or past_pose.dim() != 3 or past_pose.shape[0] != pose.shape[0]:
        raise ValueError(f"expected pose (B, 72) and past_pose (B, L, 72), got "
                         f"{tuple(pose.shape)} and {tuple(past_pose.shape)}")
    b, lags = past_pose.shape[:2]
    now = joint_rotation_features(pose)  # (B, K, 4)
    then = joint_rotation_features(past_pose.reshape(b * lags, -1)).reshape(b, lags, -1,
                                                                           FEATURE_DIM)
    joints = (now[:, None] - then).flatten(2)  # (B, L, 92)
    root_now = axis_angle_to_matrix(pose[:, :3])  # (B, 3, 3)
    root_then = axis_angle_to_matrix(past_pose[..., :3].reshape(-1, 3)).reshape(b, lags, 3, 3)
    turn = root_now.transpose(-1, -2)[:, None] @ root_then  # (B, L, 3, 3)
    turned = _matrix_features(turn.reshape(-1, 3, 3)).reshape(b, lags, 4)
    moved = ((past_transl - transl[:, None])[..., None, :] @ root_now[:, None])[..., 0, :]
    return torch.cat([joints, turned, moved], dim=-1)


class MotionEncoding(nn.Module):
    """The recent motion of every point, masked like its pose encoding.

    With a local pose encoding, joint ``k``'s change is scaled by the point's
    ``m_k = sum_i w_i M[i, k]``, the very scale of its rotation feature
    (:meth:`~scanimate.nets.pose_encoding.LocalPoseEncoding.joint_mask`, passed in); with the
    global encoding (no mask) every point gets the whole vector. The root's part (7 per lag)
    is given to every point unmasked: the whole body's turn and travel swing all of the cloth.

    Args:
        lags: L, the number of lags.
    """

    def __init__(self, lags: int):
        super().__init__()
        if lags < 1:
            raise ValueError(f"a motion encoding needs at least one lag, got {lags}")
        self.lags = int(lags)

    @property
    def out_dim(self) -> int:
        return self.lags * MOTION_DIM

    def still(self, batch: int, device: torch.device | str = "cpu") -> Tensor:
        """(batch, L, 99) zeros: the motion of a body that held still."""
        return torch.zeros(batch, self.lags, MOTION_DIM, device=device)

    def forward(self, motion: Tensor, num_points: int, mask: Tensor | None = None) -> Tensor:
        """Per-point motion encoding.

        Args:
            motion: (B, L, 99) from :func:`motion_features`.
            num_points: N.
            mask: (B, N, 23) the points' per-joint scales of the local pose encoding, or None
                (the global encoding: unmasked).

        Returns:
            (B, N, L * 99), lag by lag: the 92 joint numbers (masked when local), then the 7
            of the root.
        """
        if motion.dim() != 3 or motion.shape[1:] != (self.lags, MOTION_DIM):
            raise ValueError(f"motion must be (B, {self.lags}, {MOTION_DIM}), got "
                             f"{tuple(motion.shape)}")
        b, n = motion.shape[0], int(num_points)
        if mask is not None and mask.shape != (b, n, NUM_JOINT_FEATURES):
            raise ValueError(f"mask must be ({b}, {n}, {NUM_JOINT_FEATURES}), got "
                             f"{tuple(mask.shape)}")
        if mask is not None:
            motion = motion.to(mask.dtype)
        joints = motion[..., :-ROOT_DIM].reshape(b, self.lags, NUM_JOINT_FEATURES, FEATURE_DIM)
        root = motion[..., -ROOT_DIM:]
        if mask is not None:
            joint_part = mask[:, :, None, :, None] * joints[:, None]  # (B, N, L, K, 4)
        else:
            joint_part = joints[:, None].expand(b, n, -1, -1, -1)
        root_part = root[:, None].expand(b, n, -1, -1)  # (B, N, L, 7)
        return torch.cat([joint_part.flatten(-2), root_part], dim=-1).flatten(-2)
