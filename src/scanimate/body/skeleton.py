"""The 24-joint SMPL skeleton shared by every body model in scanimate.

Conventions (both body models follow them):
  * metres, y up, the body faces +z, its left side is +x;
  * rest pose = T-pose (arms horizontal), joint frames aligned with the world axes at rest,
    so an SMPL axis-angle pose (24 x 3, radians, joint 0 = global orientation) means the same
    motion on every body;
  * ``parents[j]`` is the parent joint of ``j``; the root has parent -1.
"""

from __future__ import annotations

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hand",
    "right_hand",
)

NUM_JOINTS = 24
NUM_POSE = 3 * NUM_JOINTS
"""Values of an axis-angle pose: 3 per joint, joint 0 the global orientation."""

PARENTS: np.ndarray = np.array(
    [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21],
    dtype=np.int64,
)

JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}

HAND_FOOT_JOINTS: tuple[int, ...] = tuple(JOINT_INDEX[n] for n in (
    "left_ankle", "right_ankle", "left_foot", "right_foot",
    "left_wrist", "right_wrist", "left_hand", "right_hand"))
"""Joints that move the hands and feet (the wrist and ankle joints turn them)."""

VITRUVIAN_HIP_DEGREES = 25.0


def vitruvian_pose(hip_degrees: float = VITRUVIAN_HIP_DEGREES) -> np.ndarray:
    """The canonical pose of docs/method.md#canonical-pose: arms as at rest, both hips turned
    outwards.

    Each hip rotates ``hip_degrees`` about the forward (+z) axis so the legs spread apart:
    the left leg (+x side) by +angle, the right leg by -angle.

    Returns:
        (72,) float64 axis-angle pose, radians.
    """
    pose = np.zeros((NUM_JOINTS, 3), dtype=np.float64)
    angle = np.deg2rad(hip_degrees)
    pose[JOINT_INDEX["left_hip"], 2] = angle
    pose[JOINT_INDEX["right_hip"], 2] = -angle
    return pose.reshape(-1)


def ancestors(joint: int, parents: np.ndarray = PARENTS) -> list[int]:
    """Joint indices from ``joint``'s parent up to the root (nearest first)."""
    out = []
    j = int(parents[joint])
    while j >= 0:
        out.append(j)
        j = int(parents[j])
    return out


def children(joint: int, parents: np.ndarray = PARENTS) -> list[int]:
    """Direct children of ``joint``."""
    return [int(c) for c in np.nonzero(parents == joint)[0]]
