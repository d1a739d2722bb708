"""Retargeting a BVH skeleton's motion onto the 24 SMPL joints of a scanimate body.

The two skeletons differ in rest pose (CMU's legs are spread about 20 degrees at rest), in
proportions and in units, so local BVH rotations cannot be copied. Instead each SMPL joint gets
a *world* rotation chosen so that its bone points where the corresponding BVH bone points, and
the world rotations are then turned into SMPL local rotations ``R_local = R_parent^T R_world``.
All rotations act on column vectors; BVH quantities are first carried into the body's axes
(metres after scaling, y up, facing +z, left = +x) by the joint map's ``axes`` matrix.

Per SMPL joint ``j`` mapped to BVH joint ``b`` (``Q_b(t)`` = BVH world rotation, which is
the rotation relative to the BVH rest pose since BVH rest world rotations are the identity):

* **aim** joints (hips, knees, ankles, spine1-3, neck, shoulders, elbows, wrists) have one child
  ``c``. ``A_j`` = minimal rotation taking the body's rest bone direction ``J_c - J_j`` onto the
  BVH rest direction ``P_map(c) - P_b``; then ``R_j(t) = S(t) Q_b(t) A_j`` where ``S`` is the
  minimal rotation that makes the bone point exactly along the BVH's ``P_map(c)(t) - P_b(t)``
  (``S`` is the identity when the BVH bone is rigidly driven by ``b``). Twist comes from ``Q_b``.
  spine3 aims at the neck (its twist is the BVH chest's twist).
* **frame** joint (pelvis): ``R_0(t) = Q_b(t) A_0`` with ``A_0`` the two-vector alignment of the
  rest frames (primary = left hip - right hip, secondary = up, pelvis -> spine3).
* **delta** joints (collars, head, feet/toes, hands) and aim joints whose child is not mapped or
  whose BVH rest bone has no length: ``R_j(t) = Q_b(t)``, the BVH rotation relative to its rest.
* unmapped joints (map value ``null``) keep the identity local rotation.

Translation: the BVH is scaled by ``s`` = body leg length (hip-knee-ankle) / BVH leg length, and
``transl`` is chosen so that the body's hip midpoint lands on ``s`` times the BVH's hip midpoint
(the pelvis itself if the hips are unmapped). The BVH world origin and floor thus map to the body
world's origin and ``y = 0``; with our conventions ``pelvis_world = J_0 + transl``.

Joint maps (JSON): ``{"joints": {smpl_name: bvh_name | [alternatives] | null}, "optional":
[smpl_name, ...], "axes": 3x3 | "auto"}``. A BVH joint matches a map name exactly, or else
after dropping a ``namespace:`` prefix and case (``mixamorig:Hips``, ``mixamorig1:hips`` and
``Hips`` match each other); the first alternative present wins. Optional joints the BVH lacks
stay unmapped; any other missing joint is an error. Without a map, :func:`choose_joint_map`
tries the shipped maps (:data:`SHIPPED_JOINT_MAPS`) and takes the one that fits the file's
joint names. Without ``axes`` (or with ``"auto"``) the up axis is detected from the rest
skeleton (:func:`detect_bvh_up_axis`: feet -> head snapped to the nearest signed axis) and
rotated onto +y; the units are guessed from the hip height
(:func:`scanimate.data.units.detect_bvh_units`) and only reported, since the leg-length scale
already converts them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from scanimate.body.skeleton import JOINT_INDEX, JOINT_NAMES, NUM_JOINTS, PARENTS
from scanimate.data.bvh import BVHData, rest_positions, world_pose
from scanimate.data.units import detect_bvh_units
from scanimate.errors import InputError

ASSETS = Path(__file__).parent / "assets"
DEFAULT_JOINT_MAP = ASSETS / "cmu_joint_map.json"
# shipped maps, tried in this order when no map is given
SHIPPED_JOINT_MAPS: dict[str, Path] = {
    "cmu": DEFAULT_JOINT_MAP,
    "biovision": ASSETS / "biovision_joint_map.json",
    "mixamo": ASSETS / "mixamo_joint_map.json",
    "biped": ASSETS / "biped_joint_map.json",
}
AIM_CHILD: dict[str, str] = {
    "left_hip": "left_knee", "right_hip": "right_knee",
    "left_knee": "left_ankle", "right_knee": "right_ankle",
    "left_ankle": "left_foot", "right_ankle": "right_foot",
    "spine1": "spine2", "spine2": "spine3", "spine3": "neck", "neck": "head",
    "left_shoulder": "left_elbow", "right_shoulder": "right_elbow",
    "left_elbow": "left_wrist", "right_elbow": "right_wrist",
    "left_wrist": "left_hand", "right_wrist": "right_hand",
}
EPS = 1e-9


@dataclass
class JointMap:
    """SMPL joint name -> BVH joint name(s) (None: unmapped), and the BVH -> body axes rotation.

    Attributes:
        joints: mapping for some or all of the 24 SMPL joints; "pelvis" is required. A value
            may be a list of alternative BVH names (the first present is used).
        axes: (3, 3) rotation taking BVH world coordinates to the body's (y up, facing +z), or
            None to detect the up axis from the rest skeleton.
        source: where the map came from (for messages).
        optional: SMPL joints left unmapped, without an error, when the BVH lacks them.
        name: short name ("cmu", "mixamo", or the file's name).
    """

    joints: dict[str, str | list[str] | None]
    axes: np.ndarray | None
    source: str = "<dict>"
    optional: frozenset[str] = frozenset()
    name: str = "<dict>"


def _map_name(path: Path) -> str:
    for name, shipped in SHIPPED_JOINT_MAPS.items():
        if path.resolve() == shipped.resolve():
            return name
    return path.name


def load_joint_map(spec: str | Path | dict | JointMap | None = None) -> JointMap:
    """A joint map from a JSON file, a dict (same layout as the file) or None (CMU's).

    The file holds ``{"joints": {smpl_name: bvh_name | [names] | null, ...}, "optional":
    [smpl_name, ...] (optional), "axes": 3x3 | "auto" (optional, default auto)}``.

    Raises:
        InputError: unreadable file, unknown SMPL joint names, bad axes, no pelvis.
    """
    if isinstance(spec, JointMap):
        return spec
    source = name = "<dict>"
    if spec is None or isinstance(spec, (str, Path)):
        path = Path(DEFAULT_JOINT_MAP if spec is None else spec)
        source, name = str(path), _map_name(path)
        try:
            spec = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot read joint map ({type(exc).__name__})", path) from exc
    if not isinstance(spec, dict) or not isinstance(spec.get("joints"), dict):
        raise InputError("joint map must be an object with a 'joints' object", source)
    joints = spec["joints"]
    unknown = sorted(str(k) for k in joints if k not in JOINT_INDEX)
    if unknown:
        raise InputError(f"joint map names unknown SMPL joints: {', '.join(unknown)}", source)
    for value in joints.values():
        names = value if isinstance(value, list) else [value]
        if value == [] or any(v is not None and not isinstance(v, str) for v in names) or (
            isinstance(value, list) and None in value
        ):
            raise InputError("joint map values must be BVH joint names, lists of them, or null",
                             source)
    if not joints.get("pelvis"):
        raise InputError("joint map must map 'pelvis' to the BVH root joint", source)
    optional = spec.get("optional", [])
    if not isinstance(optional, list) or any(o not in JOINT_INDEX for o in optional):
        raise InputError("joint map 'optional' must be a list of SMPL joint names", source)
    if "pelvis" in optional:
        raise InputError("joint map cannot make 'pelvis' optional", source)
    axes = spec.get("axes", "auto")
    if isinstance(axes, str) and axes == "auto":
        axes = None
    else:
        try:
            axes = np.asarray(axes, dtype=np.float64)
        except (TypeError, ValueError):
            axes = np.zeros(0)
        if axes.shape != (3, 3) or not np.allclose(axes @ axes.T, np.eye(3), atol=1e-6) or not (
            np.linalg.det(axes) > 0
        ):
            raise InputError("joint map 'axes' must be a 3x3 rotation matrix or \"auto\"",
                             source)
    return JointMap(dict(joints), axes, source, frozenset(optional), name)


def _plain(name: str) -> str:
    """A joint name without its ``namespace:`` prefix, lower case (``mixamorig:Hips`` -> hips)."""
    return name.rsplit(":", 1)[-1].strip().lower()


def find_joint(names: list[str], wanted: str | list[str]) -> int | None:
    """Index in ``names`` of the first of ``wanted`` present, exactly or else by
    :func:`_plain` (only when that is unique); None when none is."""
    wanted = [wanted] if isinstance(wanted, str) else list(wanted)
    for w in wanted:
        if w in names:
            return names.index(w)
    plain: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        plain.setdefault(_plain(n), []).append(i)
    for w in wanted:
        hits = plain.get(_plain(w), [])
        if len(hits) == 1:
            return hits[0]
    return None


def match_joints(joint_map: JointMap, bvh: BVHData) -> tuple[dict[int, int], list[str]]:
    """(SMPL -> BVH index for the joints found, BVH names of required joints not found)."""
    idx, missing = {}, []
    for smpl, wanted in joint_map.joints.items():
        if not wanted:
            continue
        found = find_joint(bvh.names, wanted)
        if found is not None:
            idx[JOINT_INDEX[smpl]] = found
        elif smpl not in joint_map.optional:
            missing.append(wanted if isinstance(wanted, str) else wanted[0])
    return idx, sorted(set(missing))


def resolve_joints(joint_map: JointMap, bvh: BVHData, source: str | None = None) -> dict[int, int]:
    """SMPL joint index -> BVH joint index for every mapped joint.

    Raises:
        InputError: the map needs BVH joints the file does not have.
    """
    idx, missing = match_joints(joint_map, bvh)
    if missing:
        raise InputError(
            f"BVH lacks joints the joint map needs: {', '.join(missing)} "
            f"(map: {Path(joint_map.source).name}); pass --joint-map FILE for this skeleton",
            source)
    return idx


def choose_joint_map(bvh: BVHData, source: str | None = None) -> tuple[JointMap, dict[int, int]]:
    """The shipped joint map that fits the BVH's joint names, and its SMPL -> BVH indices.

    A map fits when every joint it requires is found; among fitting maps the one that maps the
    most joints wins.

    Raises:
        InputError: no shipped map fits (naming the closest and what it lacks), or two fit
            equally well with different joints.
    """
    tried = []
    for path in SHIPPED_JOINT_MAPS.values():
        jmap = load_joint_map(path)
        tried.append((jmap, *match_joints(jmap, bvh)))
    fits = [t for t in tried if not t[2]]
    if not fits:
        jmap, _, missing = min(tried, key=lambda t: len(t[2]))
        shown = ", ".join(missing[:6]) + (", ..." if len(missing) > 6 else "")
        raise InputError(
            f"unknown BVH skeleton: no shipped joint map fits its joint names (closest: "
            f"{jmap.name}, which needs {shown}); pass --joint-map FILE", source)
    most = max(len(t[1]) for t in fits)
    best = [t for t in fits if len(t[1]) == most]
    if len({tuple(sorted(t[1].items())) for t in best}) > 1:
        raise InputError(
            f"ambiguous BVH skeleton: joint maps {' and '.join(t[0].name for t in best)} both "
            f"fit its joint names; pass --joint-map FILE", source)
    return best[0][0], best[0][1]


def _rest_points(bvh: BVHData) -> np.ndarray:
    """(J + E, 3) rest positions of the joints and their end sites, file axes and units."""
    rest = rest_positions(bvh)
    ends = [rest[j] + off for j, off in bvh.end_sites.items()]
    return np.concatenate([rest, np.reshape(ends, (-1, 3))])


def detect_bvh_up_axis(bvh_rest: np.ndarray, idx: dict[int, int]) -> tuple[np.ndarray, str]:
    """The rotation taking the BVH's up axis onto +y, and its name ("y", "z", "-x", ...).

    Up is the rest direction from the ankles (else knees, else pelvis) to the head (else neck,
    spine3..1), snapped to the nearest signed coordinate axis. The heading about the up axis
    is kept as the file has it. With neither end mapped, y up is assumed.

    Args:
        bvh_rest: (J, 3) BVH rest joint positions, file axes.
        idx: SMPL -> BVH joint index.
    """
    top = next((j for j in (15, 12, 9, 6, 3) if j in idx), None)
    feet = next(([a, b] for a, b in ((7, 8), (4, 5)) if a in idx and b in idx), None)
    low = bvh_rest[[idx[j] for j in feet]].mean(axis=0) if feet else bvh_rest[idx[0]]
    high = bvh_rest[idx[top]] if top is not None else bvh_rest[idx[0]]
    up = high - low
    if np.linalg.norm(up) < EPS:
        return np.eye(3), "y (assumed)"
    axis = int(np.argmax(np.abs(up)))
    sign = 1.0 if up[axis] > 0 else -1.0
    direction = np.zeros(3)
    direction[axis] = sign
    axes = np.round(rotation_between(direction, np.array([0.0, 1.0, 0.0])))
    return axes, ("" if sign > 0 else "-") + "xyz"[axis]


# ------------------------------------------------------------------------------ geometry
def normalize(v: np.ndarray) -> np.ndarray:
    """Unit vectors along the last axis (zero vectors stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, EPS)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimal rotations taking directions ``a`` onto ``b``.

    Args:
        a, b: (..., 3) non-zero directions (any length), broadcastable.

    Returns:
        (..., 3, 3) rotations R with R a/|a| = b/|b|; a half turn about an axis perpendicular
        to ``a`` when they are opposite.
    """
    a, b = np.broadcast_arrays(normalize(a), normalize(b))
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    k = np.zeros(a.shape + (3,))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    eye = np.broadcast_to(np.eye(3), k.shape)
    scale = (1.0 / np.maximum(1.0 + c, EPS))[..., None, None]
    out = eye + k + k @ k * scale
    opposite = c < -1.0 + 1e-9
    if np.any(opposite):
        ref = np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        u = normalize(np.cross(a, ref))
        half = 2.0 * u[..., :, None] * u[..., None, :] - eye
        out = np.where(opposite[..., None, None], half, out)
    return out


def frame_from(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """(..., 3, 3) right-handed orthonormal frame, columns (e1 = primary, e2 ~ secondary, e3)."""
    e1 = normalize(primary)
    e2 = normalize(secondary - np.sum(secondary * e1, axis=-1, keepdims=True) * e1)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


# ----------------------------------------------------------------------------- retarget
def leg_scale(rest_joints: np.ndarray, bvh_rest: np.ndarray, idx: dict[int, int]) -> float:
    """Body-per-BVH-unit scale: mean hip-knee-ankle length ratio (bounding-box fallback).

    Args:
        rest_joints: (24, 3) body rest joints, metres.
        bvh_rest: (J, 3) BVH rest positions, file units.
        idx: SMPL -> BVH joint index.
    """
    body_len, bvh_len = [], []
    for side in ("left", "right"):
        chain = [JOINT_INDEX[f"{side}_{n}"] for n in ("hip", "knee", "ankle")]
        if all(j in idx for j in chain):
            body = rest_joints[chain]
            ours = bvh_rest[[idx[j] for j in chain]]
            body_len.append(np.linalg.norm(np.diff(body, axis=0), axis=1).sum())
            bvh_len.append(np.linalg.norm(np.diff(ours, axis=0), axis=1).sum())
    if not bvh_len or min(bvh_len) < EPS:
        keys = sorted(idx)
        body_len = [np.ptp(rest_joints[keys], axis=0).max()]
        bvh_len = [np.ptp(bvh_rest[[idx[j] for j in keys]], axis=0).max()]
    if np.mean(bvh_len) < EPS:
        raise InputError("cannot scale the BVH: its mapped rest joints coincide")
    return float(np.mean(body_len) / np.mean(bvh_len))


def _pelvis_alignment(rest_joints: np.ndarray, bvh_rest: np.ndarray, idx: dict[int, int]):
    """Rest alignment A_0 of the pelvis frames (3, 3) (identity when the hips are unmapped)."""
    hips = (JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"])
    if not all(h in idx for h in hips):
        return np.eye(3)
    up_joint = next((j for j in (9, 6, 3) if j in idx), None)
    body_up = rest_joints[up_joint] - rest_joints[0] if up_joint else np.array([0.0, 1.0, 0.0])
    bvh_up = bvh_rest[idx[up_joint]] - bvh_rest[idx[0]] if up_joint else body_up
    body_lat = rest_joints[hips[0]] - rest_joints[hips[1]]
    bvh_lat = bvh_rest[idx[hips[0]]] - bvh_rest[idx[hips[1]]]
    if np.linalg.norm(bvh_lat) < EPS or np.linalg.norm(np.cross(bvh_lat, bvh_up)) < EPS:
        return np.eye(3)
    return frame_from(bvh_lat, bvh_up) @ frame_from(body_lat, body_up).T


def world_rotations(
    rest_joints: np.ndarray,
    bvh_rot: np.ndarray,
    bvh_pos: np.ndarray,
    bvh_rest: np.ndarray,
    idx: dict[int, int],
) -> np.ndarray:
    """World rotation of every SMPL joint per frame (see the module docstring).

    Args:
        rest_joints: (24, 3) body rest joints.
        bvh_rot: (F, J, 3, 3) BVH world rotations, body axes.
        bvh_pos: (F, J, 3) BVH world positions, body axes (any unit).
        bvh_rest: (J, 3) BVH rest positions, body axes, same unit.
        idx: SMPL -> BVH joint index.

    Returns:
        (F, 24, 3, 3).
    """
    frames = bvh_rot.shape[0]
    out = np.empty((frames, NUM_JOINTS, 3, 3))
    for j, name in enumerate(JOINT_NAMES):
        if j not in idx:
            out[:, j] = out[:, PARENTS[j]] if j > 0 else np.eye(3)
            continue
        q = bvh_rot[:, idx[j]]
        child = JOINT_INDEX.get(AIM_CHILD.get(name, ""), -1)
        if j == 0:
            out[:, j] = q @ _pelvis_alignment(rest_joints, bvh_rest, idx)
            continue
        if child not in idx:
            out[:, j] = q
            continue
        bvh_rest_dir = bvh_rest[idx[child]] - bvh_rest[idx[j]]
        if np.linalg.norm(bvh_rest_dir) < EPS * max(1.0, np.abs(bvh_rest).max()):
            out[:, j] = q
            continue
        body_dir = rest_joints[child] - rest_joints[j]
        first = q @ rotation_between(body_dir, bvh_rest_dir)
        target = bvh_pos[:, idx[child]] - bvh_pos[:, idx[j]]
        aimed = (first @ body_dir)
        good = np.linalg.norm(target, axis=-1) > EPS
        fix = rotation_between(aimed, np.where(good[:, None], target, aimed))
        out[:, j] = fix @ first
    return out


def local_from_world(world: np.ndarray, parents: np.ndarray = PARENTS) -> np.ndarray:
    """(F, J, 3, 3) world rotations -> local rotations R_parent^T R_world (root: its world)."""
    local = world.copy()
    for j, p in enumerate(parents):
        if p >= 0:
            local[:, j] = np.swapaxes(world[:, p], -1, -2) @ world[:, j]
    return local


def retarget_bvh(
    bvh: BVHData,
    rest_joints: np.ndarray,
    joint_map: str | Path | dict | JointMap | None = None,
    source: str | Path | None = None,
    report: dict | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """SMPL poses and translations that make a body follow a BVH motion.

    Args:
        bvh: parsed BVH.
        rest_joints: (24, 3) rest joints of the body to drive, metres.
        joint_map: see :func:`load_joint_map`; None chooses a shipped map by the file's joint
            names (:func:`choose_joint_map`).
        source: the BVH's path, for error messages.
        report: if given, filled with what was chosen: ``map`` (name), ``map_source``,
            ``chosen`` (True when picked automatically), ``joints`` (how many mapped), ``up``
            (the file's up axis, or "map" when the map gave ``axes``), ``units``,
            ``hip_height`` (file units) and ``scale``.

    Returns:
        poses: (F, 72) float64 axis-angle; transl: (F, 3) metres; scale: metres per BVH unit.

    Raises:
        InputError: the map needs joints the BVH lacks, no shipped map fits, or the BVH cannot
            be scaled.
    """
    src = None if source is None else str(source)
    if joint_map is None:
        jmap, idx = choose_joint_map(bvh, src)
    else:
        jmap = load_joint_map(joint_map)
        idx = resolve_joints(jmap, bvh, src)
    rest = np.asarray(rest_joints, dtype=np.float64).reshape(NUM_JOINTS, 3)
    axes, up = (jmap.axes, "map") if jmap.axes is not None else detect_bvh_up_axis(
        rest_positions(bvh), idx)
    rot, pos = world_pose(bvh)
    rot = axes @ rot @ axes.T
    pos = pos @ axes.T
    bvh_rest = rest_positions(bvh) @ axes.T
    scale = leg_scale(rest, bvh_rest, idx)
    world = world_rotations(rest, rot, pos, bvh_rest, idx)
    local = local_from_world(world)
    poses = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_rotvec().reshape(-1, 3 * NUM_JOINTS)
    hips = [JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"]]
    anchor = hips if all(h in idx for h in hips) else [0]
    bvh_anchor = pos[:, [idx[j] for j in anchor]].mean(axis=1) * scale
    body_anchor = rest[anchor].mean(axis=0) - rest[0]
    transl = bvh_anchor - rest[0] - world[:, 0] @ body_anchor
    if report is not None:
        units, height = detect_bvh_units(_rest_points(bvh) @ axes.T,
                                         bvh_rest[[idx[j] for j in anchor]].mean(axis=0))
        report.update(map=jmap.name, map_source=jmap.source, chosen=joint_map is None,
                      joints=len(idx), up=up, units=units, hip_height=height, scale=scale)
    return poses, transl, scale
