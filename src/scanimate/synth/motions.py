"""Built-in procedural motions, and motion files through :func:`scanimate.data.motion.load_motion`.

A procedural motion is a deterministic function of the phase p = t / duration in [0, 1): it
returns local joint rotations (SMPL joints, axis-angle radians) and the root orientation. Joint
rotations are built from extrinsic x-y-z Euler angles (R = Rz Ry Rx) in the joint's rest-aligned
frame. Sign conventions on this skeleton (y up, facing +z, left = +x):

* hip flexion (thigh forwards): -x; knee flexion: +x; ankle: +x lifts the toes;
* hip abduction: +z left, -z right; spine forward bend: +x; twist: +y turns to the left;
* arm lowering from the T-pose: -z left, +z right; forward swing of a lowered arm: -x;
  elbow flexion (forearm forwards): -y left, +y right.

With bump(p) = (1 - cos 2 pi p) / 2 and w = 2 pi p cycles:

* ``walk``: walking in place (marching), 2 cycles in 2.5 s: hip flexion 45 deg lift^1.5
  (lift = max(0, +-sin w) per leg), knee 70 deg lift + 5, arms lowered 75 deg swinging
  +-25 deg against the legs, elbows 20-35 deg, spine twist +-6 deg, root yaw 20 deg sin(pi p).
* ``squat``: one squat in 2.5 s, depth q = bump(p): root tilts forwards 30q, hips -110q, knees
  110q, ankles -30q (feet flat), spine 10q, arms raised forwards 80q.
* ``arms``: lateral raise (arms from 75 deg down to 60 deg above horizontal) in the first half,
  frontal raise to 150 deg with elbows bending to 70 deg in the second; 2.5 s.
* ``twist``: torso twist, spine1-3 each 20 deg sin(w) about y, arms lowered 60 deg with elbows
  at 70 deg, 2.4 s.
* ``kick``: front kicks, left then right, 2.4 s: hip flexion 75 deg bump(s), knee
  70 deg sin(pi s)(1 - 0.7 bump(s)) for kick phase s, arms out 45 deg down.
* ``bend``: forward bow, root tilt 35 deg bump(p) with the thighs kept vertical, spine 30 deg.
* ``turn``: fast turns on the spot, root yaw 60 deg sin(w) over one cycle in 1.6 s (peak
  ~4 rad/s), arms lowered 65 deg, spine2 following 10 deg: the cloth lags behind the body.
* ``jacks``: jumping jacks without the jump, 2 cycles in 2.4 s: arms 75 deg down to 70 deg up,
  legs abducted 18 deg.

Procedural motions stand on the floor: :func:`ground` lifts or lowers ``transl`` so the lowest
ankle/foot joint stays at its rest height above y = 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from scanimate.body.skeleton import JOINT_INDEX as JI
from scanimate.body.skeleton import NUM_JOINTS
from scanimate.errors import ConfigError

DEG = np.pi / 180.0
Pose = dict[str, tuple]  # joint name -> (axes, *angles): extrinsic Euler, radians


@dataclass
class MotionClip:
    """A sampled motion: what one sequence of frames is rendered from.

    Attributes:
        name: sequence name (used in frame ids).
        poses: (N, 72) axis-angle, radians.
        trans: (N, 3) metres (world = posed with root rotation, then + trans).
        fps: frames per second of the samples.
        source: "procedural", or the motion file / built-in clip name.
        frames: (N,) indices of the samples in the source clip (procedural: 0..N-1).
    """

    name: str
    poses: np.ndarray
    trans: np.ndarray
    fps: float
    source: str
    frames: np.ndarray


def bump(p: float) -> float:
    """(1 - cos 2 pi p) / 2: 0 at p = 0 and 1, 1 at p = 1/2."""
    return 0.5 * (1.0 - np.cos(2.0 * np.pi * p))


def _arms(down: float, forward: float = 0.0, elbow: float = 0.0) -> Pose:
    """Both arms lowered by ``down`` from the T-pose, swung forwards, elbows flexed (radians)."""
    return {
        "left_shoulder": ("zx", -down, -forward), "right_shoulder": ("zx", down, -forward),
        "left_elbow": ("y", -elbow), "right_elbow": ("y", elbow),
    }


def _walk(p: float) -> tuple[Pose, tuple]:
    w = 2.0 * np.pi * 2.0 * p
    lifts = {"left": max(0.0, np.sin(w)) ** 1.5, "right": max(0.0, -np.sin(w)) ** 1.5}
    pose: Pose = {}
    for side, lift in lifts.items():
        pose[f"{side}_hip"] = ("x", -45 * DEG * lift)
        pose[f"{side}_knee"] = ("x", (70 * lift + 5) * DEG)
        pose[f"{side}_ankle"] = ("x", -10 * DEG * lift)
    swing = 25 * DEG * np.sin(w)
    pose.update(_arms(75 * DEG, 0.0, 0.0))
    pose["left_shoulder"] = ("zx", -75 * DEG, swing)
    pose["right_shoulder"] = ("zx", 75 * DEG, -swing)
    pose["left_elbow"] = ("y", -(20 + 15 * abs(np.sin(w))) * DEG)
    pose["right_elbow"] = ("y", (20 + 15 * abs(np.sin(w))) * DEG)
    pose["spine2"] = ("y", 6 * DEG * np.sin(w))
    return pose, ("y", 20 * DEG * np.sin(np.pi * p))


def _squat(p: float) -> tuple[Pose, tuple]:
    q = bump(p)
    pose: Pose = {}
    for side in ("left", "right"):
        pose[f"{side}_hip"] = ("x", -110 * DEG * q)
        pose[f"{side}_knee"] = ("x", 110 * DEG * q)
        pose[f"{side}_ankle"] = ("x", -30 * DEG * q)
    pose["spine1"] = ("x", 10 * DEG * q)
    pose.update(_arms(80 * DEG, 80 * DEG * q, 15 * DEG * q))
    return pose, ("x", 30 * DEG * q)


def _arms_motion(p: float) -> tuple[Pose, tuple]:
    if p < 0.5:
        return _arms((75 - 135 * bump(2 * p)) * DEG, 0.0, 10 * DEG), ("y", 0.0)
    b = bump(2 * p - 1)
    return _arms(80 * DEG, 150 * DEG * b, (10 + 60 * b) * DEG), ("y", 0.0)


def _twist(p: float) -> tuple[Pose, tuple]:
    a = 20 * DEG * np.sin(2 * np.pi * p)
    pose = _arms(60 * DEG, 10 * DEG, 70 * DEG)
    for joint in ("spine1", "spine2", "spine3"):
        pose[joint] = ("y", a)
    return pose, ("y", 0.0)


def _kick(p: float) -> tuple[Pose, tuple]:
    side = "left" if p < 0.5 else "right"
    s = (2 * p) % 1.0
    b = bump(s)
    pose = _arms(45 * DEG)
    pose[f"{side}_hip"] = ("x", -75 * DEG * b)
    pose[f"{side}_knee"] = ("x", 70 * DEG * np.sin(np.pi * s) * (1 - 0.7 * b))
    pose[f"{side}_ankle"] = ("x", -20 * DEG * b)
    return pose, ("y", 0.0)


def _bend(p: float) -> tuple[Pose, tuple]:
    b = bump(p)
    pose = _arms(80 * DEG, 35 * DEG * b)
    pose["left_hip"] = ("x", -35 * DEG * b)
    pose["right_hip"] = ("x", -35 * DEG * b)
    pose["spine1"] = ("x", 15 * DEG * b)
    pose["spine2"] = ("x", 15 * DEG * b)
    return pose, ("x", 35 * DEG * b)


def _jacks(p: float) -> tuple[Pose, tuple]:
    b = bump(2 * p % 1.0)
    pose = _arms((75 - 145 * b) * DEG)
    pose["left_hip"] = ("z", 18 * DEG * b)
    pose["right_hip"] = ("z", -18 * DEG * b)
    return pose, ("y", 0.0)


def _turn(p: float) -> tuple[Pose, tuple]:
    w = 2.0 * np.pi * p
    pose = _arms(65 * DEG)
    pose["spine2"] = ("y", 10 * DEG * np.sin(w))
    return pose, ("y", 60 * DEG * np.sin(w))


PROCEDURAL: dict[str, tuple[float, Callable[[float], tuple[Pose, tuple]]]] = {
    "walk": (2.5, _walk),
    "squat": (2.5, _squat),
    "arms": (2.5, _arms_motion),
    "twist": (2.4, _twist),
    "kick": (2.4, _kick),
    "bend": (2.5, _bend),
    "jacks": (2.4, _jacks),
    "turn": (1.6, _turn),
}


def _rotvec(spec: tuple) -> np.ndarray:
    axes, *angles = spec
    return Rotation.from_euler(axes, angles).as_rotvec()


def procedural_pose(name: str, phase: float) -> np.ndarray:
    """(72,) axis-angle pose of procedural motion ``name`` at ``phase`` in [0, 1)."""
    joints, root = PROCEDURAL[name][1](float(phase))
    pose = np.zeros((NUM_JOINTS, 3))
    pose[0] = _rotvec(root)
    for joint, spec in joints.items():
        pose[JI[joint]] = _rotvec(spec)
    return pose.reshape(-1)


def procedural_clip(name: str, n_frames: int, floor_height: float) -> MotionClip:
    """``n_frames`` samples evenly spread over one period of a procedural motion (phases
    (k + 0.3) / n).

    Args:
        floor_height: rest height of the lowest body point above the root joint's frame,
            i.e. ``transl[1] = -floor_height`` puts the rest body's soles on y = 0 (metres).
    """
    duration, _ = PROCEDURAL[name]
    # a 0.3-step offset: motions that pass through the same poses going and coming back
    # (squat down/up, f(p) = f(1 - p)) then never repeat a pose exactly
    phases = (np.arange(n_frames) + 0.3) / n_frames
    poses = np.stack([procedural_pose(name, p) for p in phases])
    trans = np.zeros((n_frames, 3))
    trans[:, 1] = -floor_height
    return MotionClip(name, poses, trans, n_frames / duration, "procedural", np.arange(n_frames))


def ground(poses: np.ndarray, trans: np.ndarray, posed_joints: np.ndarray,
           rest_joints: np.ndarray) -> np.ndarray:
    """Translations (N, 3) that keep the lowest ankle/foot joint at its rest height.

    Args:
        poses: (N, 72); trans: (N, 3) metres; posed_joints: (N, 24, 3) joints of the poses
            without translation; rest_joints: (24, 3).
    """
    feet = [JI[n] for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
    rest_low = rest_joints[feet, 1].min()
    low = posed_joints[:, feet, 1].min(1)
    out = np.array(trans, dtype=np.float64, copy=True)
    out[:, 1] += rest_low - low
    return out


def file_clip(token: str, n_frames: int, body, name: str | None = None) -> MotionClip:
    """``n_frames`` samples evenly spread over a motion file or built-in clip.

    The horizontal translation is shifted so the first sample stands at x = z = 0.

    Args:
        token: a built-in clip name (``cmu_01_01``) or a path to a ``.bvh`` / ``.npz`` motion.
        body: the body model that plays it (used for BVH retargeting).
    """
    from scanimate.data.motion import load_motion

    motion = load_motion(token, body=body)
    count = len(motion)
    idx = np.unique(np.round(np.linspace(0, count - 1, max(1, n_frames))).astype(np.int64))
    trans = motion.trans[idx].copy()
    trans[:, [0, 2]] -= trans[0, [0, 2]]
    span = (idx[-1] - idx[0]) / motion.fps if len(idx) > 1 else 1.0
    fps = (len(idx) - 1) / span if len(idx) > 1 and span > 0 else motion.fps
    label = name or (token if not Path(token).suffix else Path(token).stem)
    return MotionClip(label, motion.poses[idx], trans, float(fps), token, idx)


def parse_motion_list(text: str | list[str] | tuple, default_frames: int) -> list[tuple[str, int]]:
    """``"walk,squat:30,cmu_01_01"`` -> [("walk", default), ("squat", 30), ("cmu_01_01", d)].

    Raises:
        ConfigError: empty names or bad frame counts.
    """
    items = text.split(",") if isinstance(text, str) else list(text)
    out = []
    for item in items:
        item = str(item).strip()
        if not item:
            continue
        name, sep, count = item.rpartition(":")
        if not sep or not count.isdigit():
            name, count = item, str(default_frames)
        if not name or int(count) < 1:
            raise ConfigError(f"bad motion entry {item!r}; use NAME or NAME:FRAMES")
        out.append((name, int(count)))
    return out


def is_procedural(name: str) -> bool:
    """True for the names of :data:`PROCEDURAL`."""
    return name in PROCEDURAL
