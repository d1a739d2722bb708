"""The auto-rigging baseline: one scan with nearest-body skinning weights, reposed by LBS (what
an auto-rigging tool would give)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from scanimate.config import RefitConfig
from scanimate.errors import ConfigError, InputError
from scanimate.eval.baselines.base import Baseline, BaselineInputs, TriMesh, frame_betas
from scanimate.fit.surface_refine import RefineResult, SurfaceRefiner, sample_skinned_mesh


def rig_frame_of(subject_dir: str | Path, frame_id: str | None = None):
    """The frame to rig: ``frame_id`` (any frame of the subject) or the first training frame."""
    from scanimate.data.dataset import SubjectDataset

    if frame_id is None:
        return SubjectDataset(subject_dir, split="train")[0]
    ds = SubjectDataset(subject_dir)
    if frame_id not in ds.ids:
        raise ConfigError(f"rig frame {frame_id!r} is not a frame of {subject_dir}")
    return ds[frame_id]


class RiggedScan(Baseline):
    """One scan with nearest-body skinning weights.

    The scan is taken to posed space, canonicalised by inverse LBS with the weights of the
    nearest posed body vertex (:func:`~scanimate.models.canonicalize.nearest_body_weights_fn`),
    its distorted triangles dropped, and reposed to any target pose by LBS with the same
    weights (bone transforms canonical -> target, root rotation removed, then the root rotation
    and translation re-applied). Its per-method poses (:meth:`refine`) are refined for that
    skinned surface: vertices of the kept canonical triangles with their weights, posed by the
    same LBS (:class:`~scanimate.fit.surface_refine.SurfaceRefiner`).

    Args:
        body: the subject's :class:`~scanimate.body.BodyModel`.
        frame: the dataset frame of the scan to rig.
        canonical_pose: (72,) canonical pose to rig in (the avatar's, so both baselines and
            the avatar share one canonical space; the rigged scan's poses do not depend on it).
        stretch, shrink: distortion limits of its canonicalisation (the avatar run's).
        default_betas: (K,) shape for target frames whose fit has none (the subject's), or None.
        refit: the settings of :meth:`refine` (None: RefitConfig's defaults).
    """

    name = "rigged_scan"
    label = "rigged scan"
    pose_note = "refined with the rigged scan's own skinned surface"

    def __init__(self, body, frame, canonical_pose: np.ndarray, stretch: float = 4.0,
                 shrink: float = 0.1, default_betas: np.ndarray | None = None,
                 refit: RefitConfig | None = None):
        from scanimate.models.canonicalize import canonicalize_scan, nearest_body_weights_fn
        from scanimate.models.posed_scan import prepare_scans

        self.body = body
        self.default_betas = default_betas
        self.frame_id = frame.id
        self.canonical_pose = torch.as_tensor(canonical_pose, dtype=torch.float32)
        scan = prepare_scans([frame], body, self.canonical_pose.numpy())[0]
        canon = canonicalize_scan(scan, nearest_body_weights_fn(body.tensor("weights"), scan),
                                  stretch=stretch, shrink=shrink)
        faces = canon.faces[canon.keep]
        if len(faces) == 0:
            raise InputError(f"rigging scan {frame.id}: canonicalisation kept no triangle")
        used, faces = torch.unique(faces, return_inverse=True)
        self.source_index = used.numpy()  # (N,) scan vertex of each rigged vertex
        self.vertices = canon.vertices[used]  # (N, 3) canonical
        self.weights = canon.weights[used]  # (N, 24)
        self.faces = faces.reshape(-1, 3).numpy().astype(np.int64)
        self.colors = None if canon.colors is None else canon.colors[used].numpy()
        self.kept_area_fraction = canon.kept_area_fraction
        self.refit = refit or RefitConfig()
        self._refiners: dict[bytes, SurfaceRefiner] = {}  # by the shape's bytes
        self._prior = None

    @classmethod
    def build(cls, inputs: BaselineInputs) -> RiggedScan:
        """Rig ``inputs.rig_frame`` (default: the first training frame) in the avatar's
        canonical pose, with the avatar run's distortion limits."""
        skin = inputs.avatar.cfg.skinning
        return cls(inputs.body, rig_frame_of(inputs.subject_dir, inputs.rig_frame),
                   inputs.avatar.space.pose, skin.distortion_stretch, skin.distortion_shrink,
                   default_betas=inputs.betas, refit=inputs.refit)

    def info(self) -> dict:
        """The rigged frame and the fraction of its area that canonicalisation kept."""
        return {"frame": self.frame_id, "kept_area_fraction": self.kept_area_fraction}

    def posed_mesh(self, frame, pose: np.ndarray, transl: np.ndarray) -> TriMesh:
        """The rigged scan in ``pose`` (72,) radians at ``transl`` (3,) metres, with the
        frame's shape: (N, 3) world-space vertices, the kept triangles, the scan's colours."""
        return self.pose(pose, transl, frame_betas(frame, self.default_betas))

    def refine(self, frame, scan, pose: np.ndarray, transl: np.ndarray) -> RefineResult:
        """The frame's (72,) ``pose`` (radians) and (3,) ``transl`` (metres) refined so that
        the rigged scan, skinned by its own weights, meets ``scan`` (world space, metres)."""
        return self._refiner(frame_betas(frame, self.default_betas)).refine(scan, pose, transl)

    def _refiner(self, betas: np.ndarray | None) -> SurfaceRefiner:
        """The refiner for one shape: the same canonical samples, that shape's rest joints."""
        from scanimate.fit.prior import PosePrior

        key = b"" if betas is None else np.asarray(betas, dtype=np.float32).tobytes()
        if key not in self._refiners:
            if self._prior is None:
                self._prior = PosePrior.load()
            cfg = self.refit
            samples = sample_skinned_mesh(self.vertices, torch.as_tensor(self.faces),
                                          self.weights, cfg.avatar_points, cfg.seed)
            betas_t = None if betas is None or not len(betas) else torch.as_tensor(
                betas, dtype=torch.float32)
            with torch.no_grad():
                rest = self.body.forward(torch.zeros(1, 72), betas_t).rest_joints[0]
            self._refiners[key] = SurfaceRefiner(lambda _pose: samples, rest,
                                                 self.body.parents, self.canonical_pose, cfg,
                                                 self._prior)
        return self._refiners[key]

    @torch.no_grad()
    def pose(self, pose: np.ndarray, transl: np.ndarray, betas: np.ndarray | None = None
             ) -> TriMesh:
        """The rigged scan in a pose (72,) axis-angle, transl (3,) metres and shape betas (K,)
        (None or empty: the body's mean shape) -> world-space mesh."""
        from scanimate.body import lbs
        from scanimate.models.posed_scan import posed_body

        pose_t = torch.as_tensor(pose, dtype=torch.float32)[None]
        betas_t = None if betas is None or not len(betas) else torch.as_tensor(
            betas, dtype=torch.float32)
        _, transforms, rest_joints = posed_body(self.body, pose_t, betas_t, self.canonical_pose)
        posed = lbs.lbs(self.vertices[None], self.weights, transforms)
        world = lbs.apply_global(posed, pose_t[:, :3], rest_joints[None, 0],
                                 torch.as_tensor(transl, dtype=torch.float32)[None])
        return TriMesh(world[0].double().numpy(), self.faces, self.colors)
