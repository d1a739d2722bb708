"""The simulated time line of one motion clip.

A clip has N frames (poses theta_i (72,) axis-angle radians, translations t_i (3,) metres) at
f frames per second. The solver steps at s f frames per second (``substeps`` s) over

    ramp:  R frames from the rest pose (local joint rotations zero, root rotation and
           translation of frame 0) to theta_0, slerped per joint;
    hold:  H frames at theta_0, so that the cloth settles before the motion;
    clip:  (N - 1) s + 1 frames through theta_0 .. theta_{N-1}, consecutive frames slerped per
           joint (translations linear),

T = R + H + (N - 1) s + 1 frames in all, and clip frame i is solver frame R + H + i s
(0-based). Frame 0 is the rest pose itself, where the garment template was built, so the
solver starts from an unstretched garment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


@dataclass
class Timeline:
    """Solver frames of one clip: poses (T, 72) radians, trans (T, 3) metres, keep (N,) the
    solver frame of each clip frame, fps the solver's frames per second."""

    poses: np.ndarray
    trans: np.ndarray
    keep: np.ndarray
    fps: float


def slerp_poses(a: np.ndarray, b: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """(S, 72) per-joint slerp from pose ``a`` (72,) to ``b`` (72,) at fractions ``steps`` (S,)."""
    a, b = np.asarray(a, float).reshape(-1, 3), np.asarray(b, float).reshape(-1, 3)
    out = np.empty((len(steps), len(a), 3))
    for j in range(len(a)):
        key = Rotation.from_rotvec(np.stack([a[j], b[j]]))
        out[:, j] = Slerp([0.0, 1.0], key)(np.clip(steps, 0.0, 1.0)).as_rotvec()
    return out.reshape(len(steps), -1)


def timeline(poses: np.ndarray, trans: np.ndarray, fps: float, substeps: int = 3,
             ramp: int = 15, hold: int = 15) -> Timeline:
    """The solver time line of a clip (module docstring).

    Args:
        poses: (N, 72) axis-angle, radians; trans: (N, 3) metres; fps: clip frames a second.
        substeps: solver frames per clip frame (s >= 1); ramp, hold: R >= 1 and H >= 0.
    """
    poses, trans = np.asarray(poses, float), np.asarray(trans, float)
    if substeps < 1 or ramp < 1 or hold < 0:
        raise ValueError("substeps and ramp must be >= 1, hold >= 0")
    rest = np.zeros(72)
    rest[:3] = poses[0, :3]
    parts = [slerp_poses(rest, poses[0], np.arange(ramp) / ramp), np.repeat(poses[:1], hold, 0)]
    moves = [np.repeat(trans[:1], ramp + hold, 0)]
    frac = np.arange(substeps) / substeps
    for i in range(len(poses) - 1):
        parts.append(slerp_poses(poses[i], poses[i + 1], frac))
        moves.append(trans[i] + frac[:, None] * (trans[i + 1] - trans[i]))
    parts.append(poses[-1:])
    moves.append(trans[-1:])
    keep = ramp + hold + substeps * np.arange(len(poses))
    return Timeline(np.concatenate(parts), np.concatenate(moves), keep.astype(np.int64),
                    float(fps) * substeps)
