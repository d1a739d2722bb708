"""The naked-body baseline: the fitted minimal body, posed with the frame's pose, translation
and shape (no clothing at all)."""

from __future__ import annotations

import numpy as np
import torch

from scanimate.eval.baselines.base import Baseline, BaselineInputs, TriMesh, frame_betas


class NakedBody(Baseline):
    """The subject's body model in each frame's pose.

    Args:
        body: the subject's :class:`~scanimate.body.BodyModel`.
        default_betas: (K,) shape for frames whose fit has none (the subject's), or None.
    """

    name = "naked_body"
    label = "naked body"
    pose_note = "the fit itself: the body fitted to the scan is this method (no refinement)"

    def __init__(self, body, default_betas: np.ndarray | None = None):
        self.body = body
        self.default_betas = default_betas

    @classmethod
    def build(cls, inputs: BaselineInputs) -> NakedBody:
        return cls(inputs.body, inputs.betas)

    def refine(self, frame, scan, pose: np.ndarray, transl: np.ndarray) -> None:
        """None: the fit is already the naked body's pose refined against the scan (the
        body fitted to it), so the body is scored in the fit unchanged."""
        return None

    @torch.no_grad()
    def posed_mesh(self, frame, pose: np.ndarray, transl: np.ndarray) -> TriMesh:
        """The body posed with ``pose`` (72,) radians, ``transl`` (3,) metres and the frame's
        shape: (Vb, 3) world-space vertices and the body's faces."""
        out = self.body.forward(torch.as_tensor(pose, dtype=torch.float32)[None],
                                frame_betas(frame, self.default_betas),
                                torch.as_tensor(transl, dtype=torch.float32)[None])
        return TriMesh(out.vertices[0].double().numpy(),
                       np.asarray(self.body.faces, dtype=np.int64))
