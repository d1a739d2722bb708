"""Skeletal animations of the rigged GLB, and the axis and unit conversion of the export.

* :class:`RigAnimation`: one named clip of SMPL poses (a glTF ``animation``; Blender imports each
  as one action, three.js as one ``AnimationClip``).
* :func:`axis_transform`: the 3 x 3 matrix ``M = s R`` taking scanimate's world (metres, y up,
  facing +z) to the file's: ``up="z"`` is the rotation (x, y, z) -> (x, -z, y) (y up becomes z
  up, facing +z becomes facing -y, as in Blender's front view), ``scale`` multiplies lengths
  (100: centimetres).

Baking ``M`` into the data keeps every joint frame aligned with the file's world at rest, so a
joint's local rotation Q (in scanimate's world) becomes R Q R^T, i.e. the axis-angle vector r
becomes R r, and a root translation t becomes M t. Lengths, offsets, vertices and inverse bind
matrices are multiplied by M (their rotation part stays the identity).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanimate.export.glb import GlbBuilder, axis_angle_to_quat

UP_AXES = ("y", "z")
Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""(x, y, z) y up -> (x, -z, y) z up: a proper rotation (det 1) of 90 degrees about +x."""


@dataclass
class RigAnimation:
    """One clip of the rigged avatar.

    Attributes:
        name: the clip's name (unique in the file), e.g. "cmu_01_01" or "interp_walk".
        poses: (N, J*3) axis-angle per frame, radians, joint 0 = global orientation.
        trans: (N, 3) root translation per frame, metres (added in world space), or None.
        fps: key frames per second (> 0).
    """

    name: str
    poses: np.ndarray
    trans: np.ndarray | None
    fps: float

    def __post_init__(self) -> None:
        self.poses = np.asarray(self.poses, dtype=np.float64)
        if self.poses.ndim != 2 or self.poses.shape[1] % 3 or not len(self.poses):
            raise ValueError(f"animation {self.name!r}: poses must be (N, J*3) with N >= 1, "
                             f"got {self.poses.shape}")
        if self.trans is not None:
            self.trans = np.asarray(self.trans, dtype=np.float64).reshape(-1, 3)
            if len(self.trans) != len(self.poses):
                raise ValueError(f"animation {self.name!r}: {len(self.trans)} translations "
                                 f"for {len(self.poses)} poses")
        if not self.fps > 0:
            raise ValueError(f"animation {self.name!r}: fps must be > 0, got {self.fps}")


def axis_transform(up: str = "y", scale: float = 1.0) -> np.ndarray:
    """(3, 3) matrix s R from scanimate's world (metres, y up) to the file's (see module doc)."""
    if up not in UP_AXES:
        raise ValueError(f"up must be one of {', '.join(UP_AXES)}, got {up!r}")
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive number, got {scale}")
    return float(scale) * (Z_UP if up == "z" else np.eye(3))


def write_pose_animation(builder: GlbBuilder, clip: RigAnimation, joints: np.ndarray,
                         first_joint: int, rotation: np.ndarray | None = None,
                         scale: float = 1.0) -> int:
    """Add one glTF animation: a rotation channel per joint, a root translation channel when the
    clip has translations. Returns the animation's index.

    Args:
        builder: the document being written.
        clip: the poses (in scanimate's world).
        joints: (J, 3) rest joint positions in the file's world (already converted).
        first_joint: node index of joint 0 (joints are consecutive nodes).
        rotation: (3, 3) R of :func:`axis_transform` (None: identity); scale: its s.
    """
    n_joints = len(joints)
    if clip.poses.shape[1] != 3 * n_joints:
        raise ValueError(f"animation {clip.name!r}: poses have {clip.poses.shape[1] // 3} "
                         f"joints, the skeleton {n_joints}")
    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    rotvecs = clip.poses.reshape(-1, n_joints, 3) @ R.T
    quats = axis_angle_to_quat(rotvecs)  # (N, J, 4)
    # keep consecutive keys in one hemisphere so interpolation takes the short way
    for k in range(1, len(quats)):
        flip = (quats[k] * quats[k - 1]).sum(-1) < 0
        quats[k, flip] *= -1
    times = builder.accessor((np.arange(len(quats)) / clip.fps).astype(np.float32),
                             bounds=True)
    samplers, channels = [], []
    for j in range(n_joints):
        samplers.append({"input": times, "interpolation": "LINEAR",
                         "output": builder.accessor(quats[:, j].astype(np.float32))})
        channels.append({"sampler": j, "target": {"node": first_joint + j, "path": "rotation"}})
    if clip.trans is not None:
        root = joints[0] + scale * clip.trans @ R.T
        samplers.append({"input": times, "interpolation": "LINEAR",
                         "output": builder.accessor(root.astype(np.float32))})
        channels.append({"sampler": n_joints,
                         "target": {"node": first_joint, "path": "translation"}})
    return builder.add("animations", {"name": clip.name, "samplers": samplers,
                                      "channels": channels})
