"""Built-in procedural motions, and motion files through :func:`scanimate.data.motion.load_motion`.

A procedural motion is a deterministic function of the phase p = t / duration in [0, 1): it
returns local joint rotations (SMPL joints, axis-angle radians) and the root orientation. Joint
rotations are built from extrinsic x-y-z Euler angles (R = Rz Ry Rx) in the joint's rest-aligned
frame. Sign conventions on this skeleton (y up, facing +z, left = +x):

* hip flexion (thigh forwards): -x; knee flexion: +x; ankle: +x points the toes down;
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

Wide-stance motions (issue 29: legs parted, so cloth hangs between them). With
plateau(s) = 0 at s = 0 and 1, 1 on [0.4, 0.6] (half-cosine ramps) and a hip "abducted a,
turned out t, flexed f" meaning R = Rz(+-a) Ry(+-t) Rx(-f) (mirrored on the right); the ankles
of the feet on the floor are set so that the foot is level whatever the leg above (:func:`_foot`):

* ``sidestep``: a side step to the left, then one back to the right, 2.4 s: per step (phase s)
  both hips abducted 3 + 25 plateau(s) deg; while the stance opens the leading foot, while it
  closes the trailing one, lifts (hip flexion 20 deg, knee 40 deg, toes down 15 deg, times
  sin(pi s / 0.4) on the ramps); arms lowered 70 deg rising to 50 deg, elbows 20 deg. The body
  travels sideways (:func:`plant`; 0.66 m a step on the anny24 body at betas 0).
* ``wide_squat``: one sumo squat in 2.0 s, depth q = bump(p): hips abducted
  25 + 5q - 20q(1 - q) deg (the stance keeps its width within ~3 cm), turned out 30 deg, flexed
  70q, knees 90q, feet level and turned out 30 deg; root tilts forwards 20q, spine1 5q, arms
  raised forwards 70q with the elbows at 60q.
* ``lunge``: a forward lunge on the left, then one on the right, 2.4 s, depth
  q = plateau(s) with ramps of 0.35: front hip flexed 75q and abducted 8q, knee 85q, foot level;
  back hip extended 20q and abducted 8q, knee 66q, toes pointed 50q (heel up, on the ball of the
  foot); arms forwards 30q with the elbows at 40q. The back foot stays planted: the body
  travels forwards (about 0.5 m on the anny24 body at betas 0) and back.
* ``dance``: a wide-stance groove with side taps, left then right, 2.4 s: hips abducted 20 deg
  and turned out 15 deg, both knees bouncing 30 deg bump(2s) (hips flexed half of it); the tapping
  leg swings out to 35 deg abduction (bump(s)) with the toes pointed 25 deg and its arm rising
  to 80 deg above horizontal; the other hand at the hip (arm 60 deg down, elbow 90 deg);
  spine2 twists 10 deg and rolls 6 deg.

Procedural motions stand on the floor: :func:`ground` lifts or lowers ``transl`` so the lowest
ankle/foot joint stays at its rest height above y = 0, and for the motions of :data:`STANCE`
:func:`plant` moves it horizontally so that the foot on the floor does not slide.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from scanimate.body import lbs
from scanimate.body.skeleton import JOINT_INDEX as JI
from scanimate.body.skeleton import NUM_JOINTS, PARENTS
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


def _plateau(s: float, ramp: float) -> float:
    """0 at s = 0 and s = 1, 1 on [ramp, 1 - ramp], half-cosine ramps between (ramp <= 1/2)."""
    u = min(s, 1.0 - s) / ramp
    return 1.0 if u >= 1.0 else 0.5 * (1.0 - np.cos(np.pi * u))


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


def _leg(side: str, abduction: float, turn_out: float = 0.0, flexion: float = 0.0,
         knee: float = 0.0) -> Pose:
    """Hip and knee of one leg (radians, mirrored for the right): the hip flexed, turned out
    about y, then abducted (R = Rz Ry Rx); the knee flexed."""
    sign = 1.0 if side == "left" else -1.0
    return {f"{side}_hip": ("xyz", -flexion, sign * turn_out, sign * abduction),
            f"{side}_knee": ("x", knee)}


def _foot(pose: Pose, root: tuple, side: str, turn_out: float = 0.0, point: float = 0.0) -> None:
    """Set ``side``'s ankle so that the foot's world orientation is Ry(+-turn_out) Rx(point):
    flat, toes turned out, then pointed down by ``point`` (radians), whatever the leg above."""
    sign = 1.0 if side == "left" else -1.0
    above = _rotation(root)
    for joint in (f"{side}_hip", f"{side}_knee"):
        if joint in pose:
            above = above * _rotation(pose[joint])
    world = Rotation.from_euler("xy", [point, sign * turn_out])
    pose[f"{side}_ankle"] = ("xyz", *(above.inv() * world).as_euler("xyz"))


def _sidestep(p: float) -> tuple[Pose, tuple]:
    lead = "left" if p < 0.5 else "right"
    s = (2.0 * p) % 1.0
    abduction = (3 + 25 * _plateau(s, 0.4)) * DEG
    # the free foot: the leading one while the stance opens, the trailing one as it closes
    free = lead if s < 0.5 else _other(lead)
    edge = min(s, 1.0 - s)
    lift = np.sin(np.pi * edge / 0.4) if edge < 0.4 else 0.0
    pose = _arms((70 - 20 * _plateau(s, 0.4)) * DEG, 0.0, 20 * DEG)
    pose.update(_leg(_other(free), abduction))
    pose.update(_leg(free, abduction, 0.0, 20 * DEG * lift, 40 * DEG * lift))
    pose["spine2"] = ("z", (-4 if lead == "left" else 4) * DEG * _plateau(s, 0.4))
    root = ("y", 0.0)
    _foot(pose, root, _other(free))
    _foot(pose, root, free, 0.0, 15 * DEG * lift)
    return pose, root


def _wide_squat(p: float) -> tuple[Pose, tuple]:
    q = bump(p)
    root = ("x", 20 * DEG * q)
    pose = _arms(80 * DEG, 70 * DEG * q, 60 * DEG * q)
    pose["spine1"] = ("x", 5 * DEG * q)
    for side in ("left", "right"):
        # the abduction dips at mid depth so that the stance keeps its width within ~3 cm
        pose.update(_leg(side, (25 + 5 * q - 20 * q * (1 - q)) * DEG, 30 * DEG, 70 * DEG * q,
                         90 * DEG * q))
        _foot(pose, root, side, 30 * DEG)
    return pose, root


def _lunge(p: float) -> tuple[Pose, tuple]:
    front = "left" if p < 0.5 else "right"
    back = _other(front)
    q = _plateau((2.0 * p) % 1.0, 0.35)
    root = ("y", 0.0)
    pose = _arms(75 * DEG, 30 * DEG * q, 40 * DEG * q)
    pose.update(_leg(front, 8 * DEG * q, 0.0, 75 * DEG * q, 85 * DEG * q))
    # back knee and toes chosen so that both feet reach the floor at full depth
    pose.update(_leg(back, 8 * DEG * q, 0.0, -20 * DEG * q, 66 * DEG * q))
    _foot(pose, root, front)
    _foot(pose, root, back, 0.0, 50 * DEG * q)
    return pose, root


def _dance(p: float) -> tuple[Pose, tuple]:
    free = "left" if p < 0.5 else "right"
    s = (2.0 * p) % 1.0
    b = bump((2.0 * s) % 1.0)
    tap = bump(s)
    sign = 1.0 if free == "left" else -1.0
    root = ("y", 0.0)
    pose = _arms(60 * DEG, 20 * DEG, 90 * DEG)
    pose[f"{free}_shoulder"] = ("zx", -sign * (60 - 140 * tap) * DEG, -20 * DEG)
    pose[f"{free}_elbow"] = ("y", -sign * (90 - 60 * tap) * DEG)
    pose["spine2"] = ("yz", sign * 10 * DEG * tap, -sign * 6 * DEG * tap)
    pose.update(_leg(_other(free), 20 * DEG, 15 * DEG, 15 * DEG * b, 30 * DEG * b))
    pose.update(_leg(free, (20 + 15 * tap) * DEG, 15 * DEG, 15 * DEG * b, 30 * DEG * b))
    _foot(pose, root, _other(free), 15 * DEG)
    _foot(pose, root, free, 15 * DEG, 25 * DEG * tap)
    return pose, root


def _sidestep_stance(p: float) -> str:
    lead = "left" if p < 0.5 else "right"
    s = (2.0 * p) % 1.0
    return _other(lead) if s < 0.4 else lead if s > 0.6 else "both"


PROCEDURAL: dict[str, tuple[float, Callable[[float], tuple[Pose, tuple]]]] = {
    "walk": (2.5, _walk),
    "squat": (2.5, _squat),
    "arms": (2.5, _arms_motion),
    "twist": (2.4, _twist),
    "kick": (2.4, _kick),
    "bend": (2.5, _bend),
    "jacks": (2.4, _jacks),
    "turn": (1.6, _turn),
    "sidestep": (2.4, _sidestep),
    "wide_squat": (2.0, _wide_squat),
    "lunge": (2.4, _lunge),
    "dance": (2.4, _dance),
}
STANCE: dict[str, Callable[[float], str]] = {
    "sidestep": _sidestep_stance, "wide_squat": lambda p: "both",
    "lunge": lambda p: "right" if p < 0.5 else "left",
    "dance": lambda p: "right" if p < 0.5 else "left",
}
"""The planted foot ("left", "right" or "both") at a phase, for the motions whose feet would
otherwise slide (:func:`plant`)."""


def _rotation(spec: tuple) -> Rotation:
    axes, *angles = spec
    return Rotation.from_euler(axes, angles)


def _rotvec(spec: tuple) -> np.ndarray:
    return _rotation(spec).as_rotvec()


def procedural_pose(name: str, phase: float) -> np.ndarray:
    """(72,) axis-angle pose of procedural motion ``name`` at ``phase`` in [0, 1)."""
    joints, root = PROCEDURAL[name][1](float(phase))
    pose = np.zeros((NUM_JOINTS, 3))
    pose[0] = _rotvec(root)
    for joint, spec in joints.items():
        pose[JI[joint]] = _rotvec(spec)
    return pose.reshape(-1)


def _phases(n_frames: int) -> np.ndarray:
    """(N,) phases of the samples of :func:`procedural_clip`."""
    return (np.arange(n_frames) + 0.3) / n_frames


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
    phases = _phases(n_frames)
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


def posed_joints(poses: np.ndarray, rest_joints: np.ndarray) -> np.ndarray:
    """(N, 24, 3) joints of (N, 72) poses (root rotation included, no translation), metres."""
    pose = torch.as_tensor(np.asarray(poses, dtype=np.float64))
    _, joints = lbs.pose_transforms(pose, torch.as_tensor(rest_joints), PARENTS)
    return joints.numpy()


def plant(name: str, trans: np.ndarray, rest_joints: np.ndarray, substeps: int = 8) -> np.ndarray:
    """Translations (N, 3) of the samples of :func:`procedural_clip` whose x and z keep the
    planted foot still: the body travels as its feet step.

    Each gap between two samples is cut into ``substeps`` steps; over each step the foot that
    :data:`STANCE` plants at its mid phase (its ankle; "both": the mean of the two ankles) keeps
    its horizontal world position. Sample 0 and every y are kept; motions not in
    :data:`STANCE` come back unchanged.

    Args:
        trans: (N, 3) metres, from :func:`procedural_clip` (after :func:`ground`);
        rest_joints: (24, 3) metres.
    """
    out = np.array(trans, dtype=np.float64, copy=True)
    if name not in STANCE or len(out) < 2:
        return out
    n = len(out)
    fine = _phases(n)[0] + np.arange((n - 1) * substeps + 1) / (n * substeps)
    joints = posed_joints(np.stack([procedural_pose(name, p) for p in fine]), rest_joints)
    ankles = {"left": [JI["left_ankle"]], "right": [JI["right_ankle"]],
              "both": [JI["left_ankle"], JI["right_ankle"]]}
    shift = np.zeros((len(fine), 2))
    for i, phase in enumerate(0.5 * (fine[1:] + fine[:-1])):
        idx = ankles[STANCE[name](phase)]
        shift[i + 1] = shift[i] + (joints[i, idx].mean(0) - joints[i + 1, idx].mean(0))[[0, 2]]
    out[:, [0, 2]] += shift[::substeps]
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
