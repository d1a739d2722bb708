"""The simulated time line of one motion clip.

A clip has N frames (poses theta_i (72,) axis-angle radians, translations t_i (3,) metres) at
f frames per second. The solver steps at s f frames per second (``substeps`` s) over

    ramp:    R frames from the rest pose (local joint rotations zero, root rotation and
             translation of the first played frame) to that frame's pose, slerped per joint;
    hold:    H frames at that pose, so that the cloth settles before the motion;
    lead-in: L s frames through the clip's last L frames theta_{N-L} .. theta_{N-1} (taken
             modulo N where L > N), played as if the clip looped, then on into theta_0;
    clip:    (N - 1) s + 1 frames through theta_0 .. theta_{N-1}, consecutive frames slerped
             per joint (translations linear),

T = R + H + L s + (N - 1) s + 1 frames in all, and clip frame i is solver frame R + H + (L + i) s
(0-based). Frame 0 is the rest pose itself, where the garment template was built, so the
solver starts from an unstretched garment.

With L = 0 the cloth enters the clip at rest: a motion's first cycle then starts from hanging
cloth, its later cycles from swinging cloth, and two frames of the same pose and the same
recent motion can differ between the legs by centimetres. A lead-in of one period (L = N) on a
clip that is one period of a looping motion (the procedural ones) makes the kept frames those
of a motion that has been going on.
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
             ramp: int = 15, hold: int = 15, lead_in: int = 0) -> Timeline:
    """The solver time line of a clip (module docstring).

    Args:
        poses: (N, 72) axis-angle, radians; trans: (N, 3) metres; fps: clip frames a second.
        substeps: solver frames per clip frame (s >= 1); ramp, hold: R >= 1 and H >= 0.
        lead_in: L >= 0 clip frames of the looped clip played before frame 0.
    """
    poses, trans = np.asarray(poses, float), np.asarray(trans, float)
    if substeps < 1 or ramp < 1 or hold < 0 or lead_in < 0:
        raise ValueError("substeps and ramp must be >= 1, hold and lead_in >= 0")
    order = np.concatenate([np.arange(-lead_in, 0) % len(poses), np.arange(len(poses))])
    played, moved = poses[order], trans[order]
    rest = np.zeros(72)
    rest[:3] = played[0, :3]
    parts = [slerp_poses(rest, played[0], np.arange(ramp) / ramp),
             np.repeat(played[:1], hold, 0)]
    moves = [np.repeat(moved[:1], ramp + hold, 0)]
    frac = np.arange(substeps) / substeps
    for i in range(len(played) - 1):
        parts.append(slerp_poses(played[i], played[i + 1], frac))
        moves.append(moved[i] + frac[:, None] * (moved[i + 1] - moved[i]))
    parts.append(played[-1:])
    moves.append(moved[-1:])
    keep = ramp + hold + substeps * (lead_in + np.arange(len(poses)))
    return Timeline(np.concatenate(parts), np.concatenate(moves), keep.astype(np.int64),
                    float(fps) * substeps)
