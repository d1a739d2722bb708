"""Pose and shape priors for body fitting.

Two pose priors, both on the SMPL axis-angle pose (joint frames aligned with the world at rest,
y up, facing +z, left = +x; the sign conventions of :mod:`scanimate.synth.motions`):

* :data:`JOINT_LIMITS`: anatomical ranges per joint and axis, applied to the axis-angle
  components as a squared penalty outside the range (exact for one-axis rotations, a close
  approximation for the moderate multi-axis ones of a standing person);
* a Gaussian over the body joints' rotations learned from the motion clips the project ships
  (the CMU clips in ``scanimate/data/assets/cmu``, retargeted to the 24-joint skeleton and
  mirrored left/right), built by ``scripts/build_pose_prior.py`` into
  ``scanimate/fit/assets/pose_prior.npz``.

The shape prior is the squared Mahalanobis norm of the betas under the body model's
``betas_std``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from scanimate.body.skeleton import JOINT_INDEX, NUM_JOINTS

PRIOR_PATH = Path(__file__).parent / "assets" / "pose_prior.npz"
PRIOR_JOINTS = tuple(range(1, 22))
"""Joints the Gaussian covers: every body joint but the root and the two hand tips."""

# joint name -> ((lo, hi) degrees about x, about y, about z)
_LIMITS_DEG: dict[str, tuple[tuple[float, float], ...]] = {
    "left_hip": ((-140, 45), (-50, 50), (-30, 75)),
    "right_hip": ((-140, 45), (-50, 50), (-75, 30)),
    "left_knee": ((-5, 160), (-20, 20), (-12, 12)),
    "right_knee": ((-5, 160), (-20, 20), (-12, 12)),
    "left_ankle": ((-50, 45), (-35, 35), (-30, 30)),
    "right_ankle": ((-50, 45), (-35, 35), (-30, 30)),
    "left_foot": ((-30, 30), (-20, 20), (-20, 20)),
    "right_foot": ((-30, 30), (-20, 20), (-20, 20)),
    "spine1": ((-30, 60), (-40, 40), (-30, 30)),
    "spine2": ((-25, 45), (-35, 35), (-25, 25)),
    "spine3": ((-25, 45), (-35, 35), (-25, 25)),
    "neck": ((-50, 60), (-70, 70), (-45, 45)),
    "head": ((-40, 45), (-60, 60), (-35, 35)),
    "left_collar": ((-30, 30), (-35, 35), (-30, 35)),
    "right_collar": ((-30, 30), (-35, 35), (-35, 30)),
    "left_shoulder": ((-150, 150), (-120, 90), (-100, 120)),
    "right_shoulder": ((-150, 150), (-90, 120), (-120, 100)),
    "left_elbow": ((-90, 90), (-160, 5), (-20, 20)),
    "right_elbow": ((-90, 90), (-5, 160), (-20, 20)),
    "left_wrist": ((-80, 80), (-50, 50), (-80, 80)),
    "right_wrist": ((-80, 80), (-50, 50), (-80, 80)),
    "left_hand": ((-30, 30), (-30, 30), (-30, 30)),
    "right_hand": ((-30, 30), (-30, 30), (-30, 30)),
}


def joint_limits() -> tuple[np.ndarray, np.ndarray]:
    """(24, 3) lower and upper bounds (radians) of each axis-angle component; the root
    (global orientation) is unbounded (+-inf)."""
    lo = np.full((NUM_JOINTS, 3), -np.inf)
    hi = np.full((NUM_JOINTS, 3), np.inf)
    for name, ranges in _LIMITS_DEG.items():
        j = JOINT_INDEX[name]
        for axis, (a, b) in enumerate(ranges):
            lo[j, axis], hi[j, axis] = np.radians(a), np.radians(b)
    return lo, hi


def limit_penalty(pose: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """Squared excess over the joint limits.

    Args:
        pose: (B, 72) axis-angle, radians.
        lo, hi: (24, 3) bounds (radians; +-inf where unbounded).

    Returns:
        (B,) sum over joints and axes of relu(theta - hi)^2 + relu(lo - theta)^2 (rad^2).
    """
    p = pose.reshape(pose.shape[0], NUM_JOINTS, 3)
    over = torch.relu(p - hi) + torch.relu(lo - p)
    return (over**2).sum(dim=(1, 2))


# mirror of each joint (left <-> right) and the sign flip of axis-angle under x -> -x
_MIRROR_SIGN = np.array([1.0, -1.0, -1.0])


def mirror_poses(poses: np.ndarray) -> np.ndarray:
    """(N, 72) poses mirrored left/right (x -> -x): joints swapped, y and z components negated."""
    from scanimate.body.skeleton import JOINT_NAMES

    p = np.asarray(poses, dtype=np.float64).reshape(-1, NUM_JOINTS, 3)
    swap = []
    for name in JOINT_NAMES:
        other = name.replace("left_", "@").replace("right_", "left_").replace("@", "right_")
        swap.append(JOINT_INDEX[other])
    return (p[:, swap] * _MIRROR_SIGN).reshape(-1, 3 * NUM_JOINTS)


@dataclass
class PosePrior:
    """A Gaussian over the rotations of :data:`PRIOR_JOINTS`.

    Attributes:
        mean: (D,) float32, D = 3 * len(PRIOR_JOINTS), radians.
        precision: (D, D) float32 inverse covariance (1/rad^2).
        info: provenance (clips, frame count, shrinkage).
    """

    mean: np.ndarray
    precision: np.ndarray
    info: dict

    @classmethod
    def load(cls, path: str | Path = PRIOR_PATH) -> PosePrior:
        """Read the shipped prior (or another ``.npz`` written by :meth:`save`)."""
        import json

        with np.load(path, allow_pickle=False) as data:
            return cls(data["mean"].astype(np.float32), data["precision"].astype(np.float32),
                       json.loads(str(data["info"])))

    def save(self, path: str | Path) -> None:
        """Write the prior as ``.npz`` (atomically)."""
        import json

        from scanimate.utils.io import atomic_save_npz

        atomic_save_npz(path, mean=self.mean, precision=self.precision,
                        info=np.array(json.dumps(self.info, sort_keys=True)))

    @classmethod
    def from_poses(cls, poses: np.ndarray, shrink: float = 0.1, info: dict | None = None
                   ) -> PosePrior:
        """Fit the Gaussian to (N, 72) poses: sample mean and covariance, shrunk towards its
        diagonal by ``shrink`` and floored at (2 degrees)^2 per component."""
        cols = np.concatenate([np.arange(3 * j, 3 * j + 3) for j in PRIOR_JOINTS])
        x = np.asarray(poses, dtype=np.float64)[:, cols]
        mean = x.mean(axis=0)
        cov = np.cov(x, rowvar=False)
        cov = (1 - shrink) * cov + shrink * np.diag(np.diag(cov))
        cov += np.eye(len(cov)) * np.radians(2.0) ** 2
        return cls(mean.astype(np.float32), np.linalg.inv(cov).astype(np.float32),
                   dict(info or {}, frames=int(len(x)), shrink=shrink))

    def penalty(self, pose: Tensor) -> Tensor:
        """(B,) squared Mahalanobis distance of (B, 72) poses, divided by D (about 1 for a
        typical pose of the clips)."""
        cols = [c for j in PRIOR_JOINTS for c in range(3 * j, 3 * j + 3)]
        x = pose[:, cols] - torch.as_tensor(self.mean).to(pose)
        prec = torch.as_tensor(self.precision).to(pose)
        return torch.einsum("bi,ij,bj->b", x, prec, x) / x.shape[1]


def shape_penalty(betas: Tensor, betas_std: np.ndarray | None) -> Tensor:
    """(B,) sum of (beta_k / std_k)^2 for (B, K) betas."""
    if betas.shape[-1] == 0:
        return betas.sum(dim=-1)
    std = torch.ones(betas.shape[-1]) if betas_std is None else torch.as_tensor(betas_std)
    return ((betas / std.to(betas)) ** 2).sum(dim=-1)
