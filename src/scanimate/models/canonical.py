"""The canonical space of a run: the canonical pose and the canonical box (METHOD.md section 1).

Both are fixed when a run starts and saved with it (``RUN/canonical.json``), so a trained run
is always posed, extracted and exported in the space it was trained in, whatever the defaults
of a later version say.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanimate.body.skeleton import vitruvian_pose
from scanimate.config import CanonicalConfig
from scanimate.errors import InputError
from scanimate.utils.io import atomic_write_json


@dataclass(frozen=True)
class CanonicalSpace:
    """Attributes:
    pose: (72,) float64 axis-angle (radians) of the canonical pose.
    box: (2, 3) float64 min and max corner (metres) of the canonical box: g^c normalises its
        input by it, f lives in it, the avatar is extracted in it.
    """

    pose: np.ndarray
    box: np.ndarray

    @classmethod
    def for_body(cls, canonical_vertices: np.ndarray, cfg: CanonicalConfig) -> CanonicalSpace:
        """The space of a body already posed in ``cfg``'s canonical pose: its (V, 3) vertices'
        bounding box grown by ``cfg.box_margin`` of its size on each side."""
        v = np.asarray(canonical_vertices, dtype=np.float64)
        lo, hi = v.min(0), v.max(0)
        size = hi - lo
        box = np.stack([lo - cfg.box_margin * size, hi + cfg.box_margin * size])
        return cls(canonical_pose(cfg), box)

    def to_json(self) -> dict:
        return {"pose": self.pose.tolist(), "box": self.box.tolist()}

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
        return cls(pose, box)

    def save(self, path: Path) -> None:
        atomic_write_json(path, self.to_json())

    @classmethod
    def load(cls, path: Path) -> CanonicalSpace:
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise InputError("unreadable canonical space file", path) from exc
        return cls.from_json(data, path)


def canonical_pose(cfg: CanonicalConfig) -> np.ndarray:
    """(72,) float64 canonical pose that ``cfg`` names (the Vitruvian pose, hips spread by
    ``cfg.hip_degrees``)."""
    return vitruvian_pose(cfg.hip_degrees)
