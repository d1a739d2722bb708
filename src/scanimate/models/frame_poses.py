"""The training frames' poses as a run refined them (docs/method.md#poses-refined-in-training).

A run trained on fitted bodies learns a correction of each training frame's pose and
translation with the avatar; :class:`FramePoses` is what it keeps of them: the refined and the
fitted values side by side, one row per training frame, in ``RUN/poses.npz``. Readers
(``scanimate refit``, the evaluation of the training frames, the texture stage) take the
refined rows; the fitted ones say how far training moved each frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanimate.data.subject_dir import parse_frame_id
from scanimate.errors import InputError
from scanimate.utils.io import atomic_save_npz


@dataclass
class FramePoses:
    """Per training frame: refined and fitted pose and translation.

    Attributes:
        ids: (N,) frame ids, in the run's latent-table order.
        pose: (N, 72) refined axis-angle poses, radians (joint 0: the global orientation).
        transl: (N, 3) refined translations, metres.
        fit_pose: (N, 72) the subject's fitted poses the refinement started at, radians.
        fit_transl: (N, 3) the fitted translations, metres.
        betas: (K,) the shape whose rest joints the refined poses go with, when training
            refined the skeleton (``poses.skeleton``), else None; fit_betas: (K,) the fit's
            shape it started at (None with ``betas``).
    """

    ids: list[str]
    pose: np.ndarray
    transl: np.ndarray
    fit_pose: np.ndarray
    fit_transl: np.ndarray
    betas: np.ndarray | None = None
    fit_betas: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.ids)
        for name, cols in (("pose", 72), ("transl", 3), ("fit_pose", 72), ("fit_transl", 3)):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != (n, cols):
                raise ValueError(f"{name} must be ({n}, {cols}), got {value.shape}")
            setattr(self, name, value)
        if (self.betas is None) != (self.fit_betas is None):
            raise ValueError("betas and fit_betas come together")
        if self.betas is not None:
            self.betas = np.asarray(self.betas, dtype=np.float64).reshape(-1)
            self.fit_betas = np.asarray(self.fit_betas, dtype=np.float64).reshape(-1)
            if self.betas.shape != self.fit_betas.shape:
                raise ValueError("betas and fit_betas must have one length")

    def get(self, frame_id: str) -> tuple[np.ndarray, np.ndarray] | None:
        """(72,) refined pose and (3,) translation of a training frame, None for another."""
        try:
            row = self.ids.index(frame_id)
        except ValueError:
            return None
        return self.pose[row].copy(), self.transl[row].copy()

    def nearby_correction(self, frame_id: str, gap: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The correction (refined minus fitted: (72,) axis-angle radians, (3,) metres) that the
        training frames around a frame of a sequence were given: interpolated linearly in frame
        number between the nearest training frame before it and the nearest after it, or the
        one of them there is, among the frames of its sequence (by
        :func:`~scanimate.data.subject_dir.parse_frame_id`) at most ``gap`` frame numbers away;
        None where there is none (another sequence, a larger gap) or for a training frame."""
        if frame_id in self.ids or gap < 1:
            return None
        seq, index = parse_frame_id(frame_id)
        before: tuple[int, int] | None = None
        after: tuple[int, int] | None = None
        for row, fid in enumerate(self.ids):
            s, i = parse_frame_id(fid)
            if s != seq or abs(i - index) > gap:
                continue
            if i < index and (before is None or i > before[0]):
                before = (i, row)
            if i > index and (after is None or i < after[0]):
                after = (i, row)
        found = [n for n in (before, after) if n is not None]
        if not found:
            return None
        if len(found) == 1:
            share, rows = [1.0], [found[0][1]]
        else:
            t = (index - before[0]) / (after[0] - before[0])
            share, rows = [1.0 - t, t], [before[1], after[1]]
        pairs = list(zip(share, rows, strict=True))
        pose = sum(w * (self.pose[r] - self.fit_pose[r]) for w, r in pairs)
        transl = sum(w * (self.transl[r] - self.fit_transl[r]) for w, r in pairs)
        return np.asarray(pose, dtype=np.float64), np.asarray(transl, dtype=np.float64)

    def starts(self, frame_id: str, pose: np.ndarray, transl: np.ndarray, gap: int
               ) -> list[tuple[np.ndarray, np.ndarray]]:
        """The poses to refine a frame whose fit is ``pose`` (72,) and ``transl`` (3,) from,
        best guess first: a training frame's refined pose; for a frame between training
        frames its fit moved by their :meth:`nearby_correction` and the fit itself (a
        neighbour's correction can lead a refinement astray, the fit then does better);
        otherwise the fit alone."""
        own = self.get(frame_id)
        if own is not None:
            return [own]
        fit = (np.asarray(pose, dtype=np.float64).copy(),
               np.asarray(transl, dtype=np.float64).copy())
        near = self.nearby_correction(frame_id, gap)
        if near is None:
            return [fit]
        return [(fit[0] + near[0], fit[1] + near[1]), fit]

    def joint_change_degrees(self) -> np.ndarray:
        """(N, 24) change of each joint's axis-angle vector from the fit, degrees."""
        delta = (self.pose - self.fit_pose).reshape(len(self.ids), 24, 3)
        return np.degrees(np.linalg.norm(delta, axis=-1))

    def rotation_change_degrees(self) -> np.ndarray:
        """(N,) largest change of any joint's axis-angle vector (degrees) from the fit."""
        return self.joint_change_degrees().max(axis=1)

    def translation_change_mm(self) -> np.ndarray:
        """(N,) change of the translation from the fit, millimetres."""
        return 1000.0 * np.linalg.norm(self.transl - self.fit_transl, axis=1)

    def save(self, path: str | Path) -> None:
        """Write atomically as compressed arrays."""
        shape = {} if self.betas is None else {"betas": self.betas, "fit_betas": self.fit_betas}
        atomic_save_npz(path, ids=np.asarray(self.ids, dtype=str), pose=self.pose,
                        transl=self.transl, fit_pose=self.fit_pose, fit_transl=self.fit_transl,
                        **shape)

    @classmethod
    def load(cls, path: str | Path) -> FramePoses:
        """Read a file written by :meth:`save`; a one-line InputError when it is broken."""
        try:
            with np.load(path, allow_pickle=False) as data:
                shape = (data["betas"], data["fit_betas"]) if "betas" in data.files else ()
                return cls([str(i) for i in data["ids"]], data["pose"], data["transl"],
                           data["fit_pose"], data["fit_transl"], *shape)
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(f"cannot read the run's refined poses ({exc})", path) from exc
