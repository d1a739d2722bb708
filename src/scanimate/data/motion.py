"""Motion sequences for driving a body: SMPL poses + translations at a frame rate.

Readers (:func:`load_motion` picks one from the path):

* AMASS / SMPL-family ``.npz`` with ``poses`` (N, 72) SMPL, (N, 156) SMPL-H (22 body + 30 hand
  joints) or (N, 165) SMPL-X (22 body, jaw, 2 eyes, 30 hand joints), or ``root_orient`` (N, 3)
  plus ``pose_body`` (N, 63); ``trans`` (N, 3) (zeros, with a warning, when absent);
  ``mocap_framerate`` or ``mocap_frame_rate`` (30, with a warning, when absent). For SMPL-H/X
  the 22 body joints 0..21 are kept and SMPL's ``left_hand``/``right_hand`` (22, 23) are set to
  zero: those layouts replace SMPL's single hand joint by fingers, which are dropped. AMASS
  itself is z up: pass ``z_up=True`` to turn such a motion into scanimate's y-up world.
* CAPE per-frame ``.npz`` (``pose`` (72,), ``transl`` (3,)), or a folder of them (all ``*.npz``,
  sorted by file name).
* ``.bvh``, retargeted to the 24 SMPL joints of ``body`` by :mod:`scanimate.data.retarget`,
  with a given joint map or a shipped one chosen by the joint names (CMU cgspeed, Biovision /
  MotionBuilder, Mixamo, 3ds Max Biped); the up axis is detected.
* A built-in clip name (see :data:`BUILTIN_MOTIONS`), e.g. ``"cmu_01_01"``.

Poses are SMPL axis-angle (radians, joint 0 = global orientation about the rest root joint) and
``trans`` is added afterwards (metres): ``pelvis_world = J_0 + trans``.
Every problem with a file raises :class:`scanimate.errors.InputError` with a one-line message.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from scanimate.body.skeleton import NUM_POSE
from scanimate.errors import InputError

if TYPE_CHECKING:
    from scanimate.body.model import BodyModel
    from scanimate.data.retarget import JointMap

log = logging.getLogger(__name__)

DEFAULT_FPS = 30.0
ASSET_DIR = Path(__file__).parent / "assets"
BUILTIN_MOTIONS: dict[str, str] = {"cmu_01_01": "cmu/01_01.bvh", "cmu_01_03": "cmu/01_03.bvh"}
# values per frame -> number of leading body joints (x3) kept; the rest of SMPL's 24 are zero
POSE_LAYOUTS: dict[int, int] = {72: 24, 156: 22, 165: 22}


@dataclass
class Motion:
    """A motion clip.

    Attributes:
        poses: (N, 72) float64 SMPL axis-angle per frame, radians.
        trans: (N, 3) float64 translation per frame, metres.
        fps: frames per second.
        name: short name (file or folder stem).
        source: the reader that made it: "amass", "cape", "bvh" or "array".
    """

    poses: np.ndarray
    trans: np.ndarray
    fps: float
    name: str = "motion"
    source: str = "array"

    def __post_init__(self) -> None:
        self.poses = np.asarray(self.poses, dtype=np.float64).reshape(-1, NUM_POSE)
        self.trans = np.asarray(self.trans, dtype=np.float64).reshape(-1, 3)
        if len(self.poses) != len(self.trans):
            raise ValueError(f"{len(self.poses)} poses but {len(self.trans)} translations")
        if not self.fps > 0:
            raise ValueError(f"fps must be > 0, got {self.fps}")

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return max(len(self) - 1, 0) / self.fps

    def slice(self, start: int | None = None, stop: int | None = None, stride: int = 1) -> Motion:
        """Frames ``start:stop:stride`` (python slice rules); fps is divided by ``stride``."""
        if stride < 1:
            raise ValueError(f"stride must be >= 1, got {stride}")
        sel = slice(start, stop, stride)
        return replace(self, poses=self.poses[sel].copy(), trans=self.trans[sel].copy(),
                       fps=self.fps / stride)


# ---------------------------------------------------------------------------- resampling
def slerp_quaternions(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions along the shorter arc.

    Args:
        q0, q1: (..., 4) unit quaternions (any fixed component order).
        t: (...) or broadcastable weights in [0, 1] (0 gives q0).

    Returns:
        (..., 4) unit quaternions.
    """
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot).clip(max=1.0)
    theta = np.arccos(dot)
    sin = np.sin(theta)
    small = sin < 1e-8
    safe = np.where(small, 1.0, sin)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(small, t, np.sin(t * theta) / safe)
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def resample(motion: Motion, fps: float) -> Motion:
    """The motion at another frame rate over the same time span.

    Frame k is at time k / fps for every k with k / fps <= duration; joint rotations are
    slerped (quaternions), translations interpolated linearly. Going from 30 to 60 fps turns
    N frames into 2N - 1; from 60 to 30, N into (N - 1) // 2 + 1.

    Args:
        motion: the clip.
        fps: target frames per second (> 0).
    """
    if not fps > 0 or not np.isfinite(fps):
        raise ValueError(f"fps must be a positive number, got {fps}")
    n = len(motion)
    if n == 0 or np.isclose(fps, motion.fps, rtol=1e-9, atol=0):
        return replace(motion, poses=motion.poses.copy(), trans=motion.trans.copy(), fps=fps)
    count = int(np.floor((n - 1) * fps / motion.fps + 1e-9)) + 1
    src = np.arange(count) * (motion.fps / fps)
    lo = np.minimum(np.floor(src).astype(np.int64), n - 1)
    hi = np.minimum(lo + 1, n - 1)
    poses, trans = blend_frames(motion.poses, motion.trans, lo, hi, src - lo)
    return replace(motion, poses=poses, trans=trans, fps=float(fps))


def blend_frames(poses: np.ndarray, trans: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses between frames of a sequence: ``alpha`` of the way from frame ``lo`` to ``hi``.

    Args:
        poses: (T, 72) axis-angle, radians; trans: (T, 3).
        lo, hi: (Q,) frame indices; alpha: (Q,) in [0, 1].

    Returns:
        (Q, 72) poses, each joint's rotation slerped (:func:`slerp_quaternions`), and (Q, 3)
        translations interpolated linearly.
    """
    poses = np.asarray(poses, dtype=np.float64)
    trans = np.asarray(trans, dtype=np.float64)
    quat = Rotation.from_rotvec(poses.reshape(-1, 3)).as_quat().reshape(len(poses), -1, 4)
    q = slerp_quaternions(quat[lo], quat[hi], np.broadcast_to(alpha[:, None],
                                                              (len(alpha), quat.shape[1])))
    out = Rotation.from_quat(q.reshape(-1, 4)).as_rotvec().reshape(len(alpha), NUM_POSE)
    return out, (1.0 - alpha[:, None]) * trans[lo] + alpha[:, None] * trans[hi]


def to_y_up(motion: Motion, root_joint: np.ndarray) -> Motion:
    """Turn a z-up motion (AMASS) into scanimate's y-up world (x, y, z) -> (x, z, -y).

    The rotation M acts on the whole world, so the global orientation becomes ``M R0`` and the
    translation ``M (J0 + t) - J0`` (the root rotates about its rest joint ``J0``).

    Args:
        motion: the z-up clip.
        root_joint: (3,) rest pelvis position of the body that will play it, metres.
    """
    m = Rotation.from_euler("x", -90, degrees=True)
    poses = motion.poses.copy()
    poses[:, :3] = (m * Rotation.from_rotvec(poses[:, :3])).as_rotvec()
    j0 = np.asarray(root_joint, dtype=np.float64).reshape(3)
    trans = m.apply(motion.trans + j0) - j0
    return replace(motion, poses=poses, trans=trans)


# ------------------------------------------------------------------------------- readers
def builtin_motion_path(name: str) -> Path:
    """Path of a clip shipped with scanimate: "cmu_01_01" or "cmu_01_03" (CMU subject 1)."""
    if name not in BUILTIN_MOTIONS:
        raise InputError(f"unknown built-in motion {name!r}; choose from "
                         f"{', '.join(BUILTIN_MOTIONS)}")
    return ASSET_DIR / BUILTIN_MOTIONS[name]


def check_arrays(poses: np.ndarray, trans: np.ndarray, path: str | Path) -> None:
    """Raise InputError unless poses (N, 72) and trans (N, 3) are finite and N > 0."""
    if poses.ndim != 2 or poses.shape[1] != NUM_POSE:
        raise InputError(f"poses must be (N, {NUM_POSE}), got {poses.shape}", path)
    if trans.shape != (poses.shape[0], 3):
        raise InputError(f"trans must be ({poses.shape[0]}, 3), got {trans.shape}", path)
    if poses.shape[0] == 0:
        raise InputError("motion has no frames", path)
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(trans))):
        raise InputError("motion has NaN or infinite values", path)


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """All arrays of an ``.npz`` as float/int arrays (InputError on any read problem)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: np.asarray(data[k]) for k in data.files}
    except Exception as exc:  # numpy, zipfile and zlib raise many kinds on a corrupt file
        raise InputError(f"cannot read .npz ({type(exc).__name__})", path) from exc


def _float_array(data: dict, key: str, path: Path) -> np.ndarray:
    try:
        return np.asarray(data[key], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"'{key}' is not numeric", path) from exc


def smpl_poses_from_layout(poses: np.ndarray, path: str | Path) -> np.ndarray:
    """(N, 72 | 156 | 165) SMPL / SMPL-H / SMPL-X poses -> (N, 72) SMPL (see module doc)."""
    if poses.ndim != 2 or poses.shape[1] not in POSE_LAYOUTS:
        raise InputError(f"'poses' must be (N, 72), (N, 156) or (N, 165), got {poses.shape}",
                         path)
    keep = 3 * POSE_LAYOUTS[poses.shape[1]]
    out = np.zeros((poses.shape[0], NUM_POSE))
    out[:, :keep] = poses[:, :keep]
    return out


def _frame_rate(data: dict, path: Path, fps: float | None) -> tuple[float, bool]:
    """The file's frame rate and whether it was recorded in the file."""
    for key in ("mocap_framerate", "mocap_frame_rate"):
        if key in data:
            rate = _float_array(data, key, path).reshape(-1)
            if rate.size != 1 or not np.isfinite(rate[0]) or rate[0] <= 0:
                raise InputError(f"'{key}' must be one positive number", path)
            return float(rate[0]), True
    if fps is None:
        warnings.warn(f"{path}: no frame rate in the file; assuming {DEFAULT_FPS:g} fps",
                      stacklevel=3)
        return DEFAULT_FPS, False
    return float(fps), False


def load_amass(path: Path, fps: float | None = None) -> Motion:
    """An AMASS/SMPL-family sequence ``.npz`` (see the module docstring for the keys)."""
    data = _read_npz(path)
    if "poses" in data:
        poses = smpl_poses_from_layout(_float_array(data, "poses", path), path)
    elif "root_orient" in data and "pose_body" in data:
        root, body = _float_array(data, "root_orient", path), _float_array(data, "pose_body", path)
        if root.ndim != 2 or body.ndim != 2 or root.shape[1] != 3 or body.shape[1] != 63 or (
            len(root) != len(body)
        ):
            raise InputError(f"'root_orient' (N, 3) and 'pose_body' (N, 63) expected, got "
                             f"{root.shape} and {body.shape}", path)
        poses = np.zeros((len(root), NUM_POSE))
        poses[:, :66] = np.concatenate([root, body], axis=1)
    else:
        raise InputError("npz has neither 'poses', 'root_orient'+'pose_body' nor CAPE's 'pose'",
                         path)
    if "trans" in data:
        trans = _float_array(data, "trans", path)
    else:
        warnings.warn(f"{path}: no 'trans' in the file; using zeros", stacklevel=3)
        trans = np.zeros((len(poses), 3))
    check_arrays(poses, trans, path)
    rate, recorded = _frame_rate(data, path, fps)
    motion = Motion(poses, trans, rate, name=path.stem, source="amass")
    return resample(motion, fps) if recorded and fps is not None else motion


def _cape_frame(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(72,) pose and (3,) transl of one CAPE frame file."""
    data = _read_npz(path)
    if "pose" not in data:
        raise InputError("CAPE frame has no 'pose'", path)
    pose = _float_array(data, "pose", path)
    trans = _float_array(data, "transl", path) if "transl" in data else np.zeros(3)
    if pose.size != NUM_POSE:
        raise InputError(f"CAPE 'pose' must have {NUM_POSE} values, got {pose.size}", path)
    if trans.size != 3:
        raise InputError(f"CAPE 'transl' must have 3 values, got {trans.size}", path)
    return pose.reshape(NUM_POSE), trans.reshape(3)


def load_cape(path: Path, fps: float | None = None) -> Motion:
    """One CAPE frame file or a folder of them (sorted by name) at ``fps`` (default 30)."""
    files = sorted(path.glob("*.npz")) if path.is_dir() else [path]
    if not files:
        raise InputError("folder has no .npz frame files (motion has no frames)", path)
    frames = [_cape_frame(f) for f in files]
    poses = np.stack([p for p, _ in frames])
    trans = np.stack([t for _, t in frames])
    check_arrays(poses, trans, path)
    name = path.name if path.is_dir() else path.stem
    return Motion(poses, trans, DEFAULT_FPS if fps is None else float(fps), name, "cape")


def snap_rate(fps: float, tolerance: float = 1e-4) -> float:
    """A whole frame rate when ``fps`` is within ``tolerance`` (relative) of one, else ``fps``.

    BVH files store a rounded frame time (CMU: 0.0083333 s, i.e. 120.0005 fps).
    """
    whole = round(fps)
    return float(whole) if whole > 0 and abs(fps - whole) <= tolerance * whole else float(fps)


def load_bvh_motion(
    path: Path,
    body: BodyModel | None = None,
    fps: float | None = None,
    joint_map: str | Path | dict | JointMap | None = None,
) -> Motion:
    """A ``.bvh`` retargeted to ``body``'s rest joints (default body: anny24).

    Without ``joint_map`` a shipped map is chosen by the file's joint names. One INFO log line
    (on stderr from the command line) says which map, up axis and units were used
    (:func:`describe_retarget`).
    """
    from scanimate.data.bvh import read_bvh
    from scanimate.data.retarget import retarget_bvh

    bvh = read_bvh(path)
    if bvh.num_frames == 0:
        raise InputError("motion has no frames", path)
    if body is None:
        from scanimate.body.loaders import load_body_model

        body = load_body_model("anny24")
    rest = body.shape()[1][0].detach().double().cpu().numpy()
    report: dict = {}
    poses, trans, _ = retarget_bvh(bvh, rest, joint_map, source=path, report=report)
    log.info(describe_retarget(path, report))
    check_arrays(poses, trans, path)
    motion = Motion(poses, trans, snap_rate(bvh.fps), name=path.stem, source="bvh")
    return resample(motion, fps) if fps is not None else motion


def describe_retarget(path: str | Path, report: dict) -> str:
    """One line saying how a BVH was retargeted (``report`` from
    :func:`scanimate.data.retarget.retarget_bvh`)."""
    how = "chosen by its joint names" if report["chosen"] else "given"
    up = "up axis from the map" if report["up"] == "map" else f"{report['up']} up"
    units = report["units"]
    return (f"{Path(path).name}: joint map {report['map']} ({how}, {report['joints']} of 24 "
            f"joints), {up}, units {units} (hip height {report['hip_height']:.3g}), "
            f"scaled by the leg length to {report['scale']:.4g} m per unit")


def load_motion(
    path: str | Path,
    body: BodyModel | None = None,
    fps: float | None = None,
    joint_map: str | Path | dict | JointMap | None = None,
    *,
    z_up: bool = False,
) -> Motion:
    """Read a motion clip, picking the reader from the path (see the module docstring).

    Args:
        path: ``.npz`` (AMASS-style or one CAPE frame), a folder of CAPE frames, ``.bvh``, or a
            built-in name such as ``"cmu_01_01"``.
        body: the :class:`scanimate.body.model.BodyModel` that will play the motion; BVH
            retargeting uses its rest joints, ``z_up`` its rest pelvis (default: anny24).
        fps: for files that record their frame rate (BVH, AMASS with ``mocap_framerate``) the
            rate to resample to; for files that do not (CAPE, AMASS without it) the rate they
            were captured at (default 30). None keeps the file's rate.
        joint_map: BVH only: a joint-map JSON path, dict or
            :class:`scanimate.data.retarget.JointMap` (default: a shipped map chosen by the
            file's joint names, reported in one INFO log line).
        z_up: the file's world is z up (AMASS): rotate it into the y-up world.

    Raises:
        InputError: missing, unreadable or malformed file; wrong pose length; NaN/inf; no frames;
            BVH joints the map needs but the file lacks; a BVH skeleton no shipped map fits;
            a joint map for a file that is not a BVH; unsupported file type.
    """
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be a positive number, got {fps}")
    if isinstance(path, str) and path in BUILTIN_MOTIONS:
        path = builtin_motion_path(path)
    path = Path(path)
    if not path.exists():
        raise InputError("motion file not found", path)
    suffix = path.suffix.lower()
    if joint_map is not None and (path.is_dir() or suffix != ".bvh"):
        raise InputError("a joint map applies to .bvh motions only", path)
    if path.is_dir():
        motion = load_cape(path, fps)
    elif suffix == ".bvh":
        motion = load_bvh_motion(path, body, fps, joint_map)
    elif suffix == ".npz":
        keys = _npz_keys(path)
        motion = load_cape(path, fps) if "pose" in keys and "poses" not in keys else load_amass(
            path, fps)
    else:
        raise InputError(f"unsupported motion file type {suffix or '(none)'!r}; use .npz, a "
                         "folder of CAPE .npz frames, or .bvh", path)
    if z_up:
        if body is None:
            from scanimate.body.loaders import load_body_model

            body = load_body_model("anny24")
        motion = to_y_up(motion, body.shape()[1][0, 0].detach().double().cpu().numpy())
    return motion


def _npz_keys(path: Path) -> set[str]:
    """Array names in an ``.npz`` without loading them (InputError when unreadable)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return set(data.files)
    except Exception as exc:  # numpy and zipfile raise many kinds on a corrupt file
        raise InputError(f"cannot read .npz ({type(exc).__name__})", path) from exc
