"""A subject as the stages read it: its body model, shape, and the frames of one split.

:class:`Subject` is the loaded view of a subject folder; the folder itself (layout,
``subject.json``, files) is :class:`scanimate.data.subject_dir.SubjectDir`, which
:meth:`Subject.load` reads it through (via :class:`~scanimate.data.dataset.SubjectDataset`,
which converts the frames to metres).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from scanimate.body import BodyModel, load_body_model
from scanimate.errors import InputError

log = logging.getLogger(__name__)


@dataclass
class Subject:
    """What the stages read from a subject directory.

    Attributes:
        root: the subject directory.
        body: its body model.
        betas: (K,) float32 shape coefficients (empty for a body without shape space).
        frames: ``scanimate.data.dataset.Frame`` s of the split (only the first when loaded
            with ``all_frames=False``).
        ids: every frame id of the split, in latent-table order.
    """

    root: Path
    body: BodyModel
    betas: np.ndarray
    frames: list
    ids: list[str]

    @classmethod
    def load(cls, root: Path, body_path: str = "", split: str = "train",
             all_frames: bool = True) -> Subject:
        """Read the subject; ``all_frames=False`` reads just the first frame's fit (enough
        for posing a trained avatar: body, shape and ids). ``body_path``: the SMPL model file
        when the subject's body model is "smpl"."""
        from scanimate.data.dataset import SubjectDataset
        from scanimate.data.fitcheck import fit_check

        ds = SubjectDataset(root, split=split)
        body = load_body_model(ds.info.body_model, path=body_path or None)
        if not len(ds):
            raise InputError(f"no frames in split {split!r}", root)
        if not all_frames:
            first = ds[0]
            return cls(Path(root), body, np.asarray(first.betas, dtype=np.float32), [first],
                       list(ds.ids))
        frames = list(ds)  # reads and checks every frame (one-line InputError on bad input)
        if not frames:
            raise InputError(f"no frames in split {split!r}", root)
        check = fit_check(body)
        messages = [m for frame in frames for m in check(frame)]
        if messages:  # one line for the lot: the first case and a count
            more = f" (and {len(messages) - 1} more scans)" if len(messages) > 1 else ""
            log.warning(messages[0] + more)
        return cls(Path(root), body, np.asarray(frames[0].betas, dtype=np.float32), frames,
                   [f.id for f in frames])

    def betas_tensor(self) -> torch.Tensor | None:
        """(K,) float32 betas, or None when the body has no shape space."""
        return torch.as_tensor(self.betas) if self.betas.size else None

    def canonical_body(self, canonical_pose: np.ndarray) -> torch.Tensor:
        """(V, 3) float32 the subject's minimal body in the (72,) canonical pose (metres)."""
        return self.body.canonical(self.betas_tensor(), canonical_pose).vertices[0]

    def rest_joints(self) -> torch.Tensor:
        """(24, 3) float32 rest-pose joints of the subject's shape (metres)."""
        _, rest = self.body.shape(self.betas_tensor())
        return rest[0]
