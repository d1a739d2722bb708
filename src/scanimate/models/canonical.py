"""The canonical space of a run: the canonical pose and the canonical box
(docs/method.md#canonical-pose).

Both are fixed when a run starts and saved with it (``RUN/canonical.json``), so a trained run
is always posed, extracted and exported in the space it was trained in, whatever the defaults
of a later version say.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanimate.body.skeleton import JOINT_INDEX, vitruvian_pose
from scanimate.config import CanonicalConfig
from scanimate.errors import InputError
from scanimate.utils.io import atomic_write_json


@dataclass(frozen=True)
class CanonicalSpace:
    """Attributes:
    pose: (72,) float64 axis-angle (radians) of the canonical pose.
    box: (2, 3) float64 min and max corner (metres) of the canonical box: g^c normalises its
        input by it, f lives in it, the avatar is extracted in it.
    bridged: whether the pose was chosen for cloth that hangs between the legs
        (:func:`legs_bridged`; False for spaces saved before it was recorded).
    motion: whether the subject's training frames form sequences the surface's recent motion
        can be learned from (:func:`scanimate.data.motion_history.history_share`); None
        where it was not asked (a run without motion lags, or saved before it was
        recorded), which leaves the lags as configured.
    """

    pose: np.ndarray
    box: np.ndarray
    bridged: bool = False
    motion: bool | None = None

    @classmethod
    def for_body(cls, canonical_vertices: np.ndarray, cfg: CanonicalConfig,
                 pose: np.ndarray | None = None, bridged: bool = False) -> CanonicalSpace:
        """The space of a body already posed in the (72,) canonical ``pose`` (default
        ``cfg``'s): its (V, 3) vertices' bounding box grown by ``cfg.box_margin`` of its size
        on each side."""
        v = np.asarray(canonical_vertices, dtype=np.float64)
        lo, hi = v.min(0), v.max(0)
        size = hi - lo
        box = np.stack([lo - cfg.box_margin * size, hi + cfg.box_margin * size])
        return cls(canonical_pose(cfg) if pose is None else np.asarray(pose, np.float64), box,
                   bool(bridged))

    def to_json(self) -> dict:
        return {"pose": self.pose.tolist(), "box": self.box.tolist(), "bridged": self.bridged,
                "motion": self.motion}

    @classmethod
    def from_json(cls, data: dict, path: Path | None = None) -> CanonicalSpace:
        try:
            pose = np.asarray(data["pose"], dtype=np.float64)
            box = np.asarray(data["box"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError("canonical space file lacks a valid pose and box", path) from exc
        if pose.shape != (72,) or box.shape != (2, 3) or not np.all(box[1] > box[0]):
            raise InputError("canonical space file: pose must be 72 numbers and box 2 x 3 with "
                             "min < max", path)
        bridged = data.get("bridged", False)
        if not isinstance(bridged, bool):
            raise InputError("canonical space file: bridged must be true or false", path)
        motion = data.get("motion")
        if motion is not None and not isinstance(motion, bool):
            raise InputError("canonical space file: motion must be true, false or null", path)
        return cls(pose, box, bridged, motion)

    def save(self, path: Path) -> None:
        atomic_write_json(path, self.to_json())

    @classmethod
    def load(cls, path: Path) -> CanonicalSpace:
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise InputError("unreadable canonical space file", path) from exc
        return cls.from_json(data, path)


def canonical_pose(cfg: CanonicalConfig, bridged: bool = False) -> np.ndarray:
    """(72,) float64 canonical pose that ``cfg`` names: the Vitruvian pose, hips spread by
    ``cfg.hip_degrees`` (by ``cfg.bridged_hip_degrees`` for ``bridged`` scans, if set)."""
    if bridged and cfg.bridged_hip_degrees is not None:
        return vitruvian_pose(cfg.bridged_hip_degrees)
    return vitruvian_pose(cfg.hip_degrees)


def thigh_masks(body_weights: np.ndarray, share: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """(V, 24) body weights -> (V,) bool left and right thigh-and-shin vertices (hip and knee
    joints together over ``share``)."""
    w = np.asarray(body_weights)
    return ((w[:, JOINT_INDEX["left_hip"]] + w[:, JOINT_INDEX["left_knee"]]) > share,
            (w[:, JOINT_INDEX["right_hip"]] + w[:, JOINT_INDEX["right_knee"]]) > share)


def bridged_fraction(scan_points: np.ndarray, body_vertices: np.ndarray, left: np.ndarray,
                     right: np.ndarray, gap: float = 0.05, reach: float = 0.25) -> float:
    """Share of the scan points around the legs that hang between them, away from both.

    A point counts when its nearest body vertex is on a leg (``left`` / ``right``, (V,) bool:
    :func:`thigh_masks`), it lies more than ``gap`` and less than ``reach`` metres from the
    nearest vertex of each leg, and between the two (its projection on the segment joining
    them falls in the middle 60 %, the legs more than 2 ``gap`` apart there). Cloth that hugs
    each leg (trousers, tights) has next to none; a skirt or a dress spans the gap.

    Args:
        scan_points: (N, 3) scan points, metres, in the space of ``body_vertices``.
        body_vertices: (V, 3) the fitted body in the same pose.
        left, right: (V,) bool leg vertices.

    Returns:
        The share in [0, 1]; 0 when no point is near the legs.
    """
    from pykdtree.kdtree import KDTree

    p = np.ascontiguousarray(scan_points, dtype=np.float64)
    b = np.ascontiguousarray(body_vertices, dtype=np.float64)
    _, nearest = KDTree(b).query(p, k=1)
    legs = left | right
    q = p[legs[nearest]]
    if not len(q):
        return 0.0
    bl, br = np.ascontiguousarray(b[left]), np.ascontiguousarray(b[right])
    dl, il = KDTree(bl).query(q, k=1)
    dr, ir = KDTree(br).query(q, k=1)
    a, c = bl[il], br[ir]
    ac = c - a
    span = (ac * ac).sum(1)
    t = ((q - a) * ac).sum(1) / np.maximum(span, 1e-12)
    hangs = ((dl > gap) & (dr > gap) & (dl < reach) & (dr < reach) & (t > 0.2) & (t < 0.8)
             & (span > (2 * gap) ** 2))
    return float(hangs.mean())


def legs_bridged(frames: list, body, betas: np.ndarray, threshold: float,
                 max_frames: int = 24, stride: int = 3) -> tuple[bool, list[float]]:
    """Whether most of up to ``max_frames`` evenly spaced ``frames`` (their scans, every
    ``stride``-th vertex, against the body posed by their fits) have a
    :func:`bridged_fraction` over ``threshold``; also returns the fractions."""
    import torch

    if not frames:
        return False, []
    pick = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round())
    left, right = thigh_masks(body.weights)
    shares = []
    with torch.no_grad():
        for i in pick.astype(int):
            fr = frames[i]
            posed = body(np.asarray(fr.pose), betas, np.asarray(fr.transl)).vertices[0].numpy()
            points = np.asarray(fr.scan.vertices)[::stride]
            shares.append(bridged_fraction(points, posed, left, right))
    return sum(s > threshold for s in shares) * 2 > len(shares), shares
