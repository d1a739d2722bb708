"""A run directory and everything in it: :class:`TrainedRun` is the one place that knows the
layout, reads and writes the resolved configuration and the canonical space, and builds, saves
and loads the three models. Training fills a run through it; inference (animate, eval, export,
the benchmarks) reads a run through it, and never imports the training code.

Layout::

    RUN/config.yaml                resolved configuration (scanimate.config.RunConfig)
    RUN/canonical.json             canonical pose (72,) and canonical box (2, 3), metres
    RUN/checkpoints/skinning.pt    g^c, g^s and the latents, stage progress (resumable)
    RUN/checkpoints/geometry.pt    f (stage 3);  RUN/checkpoints/texture.pt  f^c (stage 4)
    RUN/canonical/<id>.mesh.npz    canonicalised scans (all triangles, colours kept; compact
                                   arrays, scanimate.data.meshio.ARRAYS_SUFFIX)
    RUN/canonical/<id>.keep.npz    keep: (F,) bool, triangles kept by the distortion filter
    RUN/poses.npz                  training frames' refined and fitted poses (a run that
                                   refined them: scanimate.models.frame_poses.FramePoses)
    RUN/poses_report.json|.html    how far training moved each frame from its fit, with
                                   poses_overlay.png (scanimate.train.pose_report)
    RUN/<stage>.json               losses and timings of each stage
    RUN/logs/                      TensorBoard event files

Runs written before ``canonical.json`` existed still load: their canonical pose is the config's
(the Vitruvian pose of the time), their box the one the formula gives, and each loaded net keeps
the normalisation box stored in its own checkpoint.
"""

from __future__ import annotations

import dataclasses
import logging
import shutil
from pathlib import Path

import numpy as np
import torch

from scanimate.config import (
    STAGES,
    GeometryConfig,
    RunConfig,
    SkinningNetConfig,
    from_yaml,
    to_yaml,
)
from scanimate.data.meshio import SCAN_ARRAYS_SUFFIX
from scanimate.data.subject import Subject
from scanimate.errors import InputError
from scanimate.models.canonical import CanonicalSpace, canonical_pose, legs_bridged
from scanimate.models.checkpoint import load_checkpoint, save_checkpoint
from scanimate.models.frame_poses import FramePoses
from scanimate.models.geometry import GeometryModel
from scanimate.models.posed_scan import PosedScan, prepare_scans
from scanimate.models.skinning import SkinningModel
from scanimate.models.texture import TextureModel
from scanimate.utils.io import atomic_write_text
from scanimate.utils.layout import LayoutPath

log = logging.getLogger(__name__)

BRIDGED_GEOMETRY_KEYS = ("pose_encoding", "near_surface", "gap_share", "motion_lags")
"""The geometry keys ``key`` whose ``bridged_<key>``, when set, a run takes instead for a
subject whose cloth hangs between the legs (:meth:`TrainedRun.geometry_config`)."""


class TrainedRun:
    """One run directory.

    Args:
        root: the run directory.
        cfg: its resolved configuration.
        subject_dir: the subject to read (default: the one the run was trained on,
            ``cfg.subject``).
    """

    def __init__(self, root: str | Path, cfg: RunConfig, subject_dir: str | Path | None = None):
        self.root = Path(root)
        self.cfg = cfg
        self.subject_dir = Path(subject_dir or cfg.subject)

    # -- opening and creating ---------------------------------------------------------------

    @classmethod
    def open(cls, root: str | Path, subject_dir: str | Path | None = None) -> TrainedRun:
        """An existing run (its ``config.yaml`` read back)."""
        path = Path(root) / "config.yaml"
        if not path.is_file():
            raise InputError("not a run directory (no config.yaml)", root)
        return cls(root, from_yaml(path.read_text()), subject_dir)

    @classmethod
    def create(cls, root: str | Path, cfg: RunConfig, resume: bool = False,
               force: bool = False) -> TrainedRun:
        """Make the run directory and write ``config.yaml``; an existing non-empty directory
        needs ``resume`` (continue it) or ``force`` (delete it first)."""
        root = Path(root)
        cls.check_creatable(root, resume, force)
        if force and root.exists() and any(root.iterdir()):
            shutil.rmtree(root)
        root.mkdir(parents=True, exist_ok=True)
        atomic_write_text(root / "config.yaml", to_yaml(cfg))
        return cls(root, cfg)

    @staticmethod
    def check_creatable(root: str | Path, resume: bool = False, force: bool = False) -> None:
        """The one-line InputError :meth:`create` gives for an existing non-empty ``root``
        without ``resume`` or ``force``; nothing is written (a cheap check before a long read)."""
        root = Path(root)
        if root.exists() and any(root.iterdir()) and not (resume or force):
            raise InputError("run directory exists; pass --resume to continue it or --force "
                             "to start over", root)

    # -- layout -----------------------------------------------------------------------------

    config_path = LayoutPath("config.yaml")
    canonical_space_path = LayoutPath("canonical.json")
    log_dir = LayoutPath("logs")
    canonical_dir = LayoutPath("canonical")
    poses_path = LayoutPath("poses.npz")
    pose_report_path = LayoutPath("poses_report.json")
    pose_report_html_path = LayoutPath("poses_report.html")

    def checkpoint_path(self, stage: str) -> Path:
        """``RUN/checkpoints/<stage>.pt`` for stage "skinning", "geometry" or "texture"."""
        if stage not in STAGES:
            raise ValueError(f"unknown stage {stage!r}")
        return self.root / "checkpoints" / f"{stage}.pt"

    def summary_path(self, stage: str) -> Path:
        return self.root / f"{stage}.json"

    def canonical_scan_paths(self, frame_id: str) -> tuple[Path, Path]:
        """(mesh, keep mask ``.keep.npz``) of one canonicalised scan. The mesh is compact
        arrays, ``<id>.mesh.npz``; a run written before they were keeps ``<id>.ply``, which
        is returned while it is the only one there."""
        mesh = self.canonical_dir / f"{frame_id}{SCAN_ARRAYS_SUFFIX}"
        legacy = self.canonical_dir / f"{frame_id}.ply"
        if not mesh.is_file() and legacy.is_file():
            mesh = legacy
        return mesh, self.canonical_dir / f"{frame_id}.keep.npz"

    def refined_poses(self) -> FramePoses | None:
        """The training frames' poses as training refined them, None for a run that kept the
        subject's fits."""
        return FramePoses.load(self.poses_path) if self.poses_path.is_file() else None

    def save_refined_poses(self, poses: FramePoses) -> None:
        poses.save(self.poses_path)

    def rest_joints(self, subject: Subject) -> torch.Tensor:
        """(24, 3) float32 rest joints (metres) the run's avatar is skinned with: those of the
        shape training refined the skeleton to (``poses.skeleton``, kept in ``poses.npz``), or
        the subject's. The body mesh of the canonical space stays the subject's either way."""
        poses = self.refined_poses()
        if poses is None or poses.betas is None:
            return subject.rest_joints()
        _, joints = subject.body.shape(poses.betas)
        return joints[0].float()

    def stage_complete(self, stage: str) -> bool:
        path = self.checkpoint_path(stage)
        return path.is_file() and bool(load_checkpoint(path).get("complete", False))

    # -- subject and canonical space ----------------------------------------------------------

    def subject(self, split: str = "train", all_frames: bool = True) -> Subject:
        """The run's subject (every frame of ``split``, or just the first fit)."""
        if not str(self.subject_dir) or str(self.subject_dir) == ".":
            raise InputError("the run names no subject; pass the subject directory", self.root)
        return Subject.load(self.subject_dir, self.cfg.body_path, split, all_frames)

    def canonical_space(self, subject: Subject) -> CanonicalSpace:
        """The space saved with the run, or (a new run, or one written before it was saved)
        the one its configuration gives for the subject's body: with
        ``canonical.bridged_hip_degrees`` set, the subject's scans decide between the two hip
        angles (:func:`~scanimate.models.canonical.legs_bridged`)."""
        if self.canonical_space_path.is_file():
            return CanonicalSpace.load(self.canonical_space_path)
        cfg = self.cfg.canonical
        bridged = False
        if cfg.bridged_hip_degrees is not None:
            bridged, shares = legs_bridged(subject.frames, subject.body, subject.betas,
                                           cfg.bridged_threshold, cfg.bridged_frames)
        pose = canonical_pose(cfg, bridged)
        space = CanonicalSpace.for_body(subject.canonical_body(pose).numpy(), cfg, pose, bridged)
        space = dataclasses.replace(space, motion=self.motion_learnable(subject, space))
        if bridged:
            angle = (f"at {cfg.bridged_hip_degrees:g} degrees instead of {cfg.hip_degrees:g}"
                     if cfg.bridged_hip_degrees != cfg.hip_degrees else
                     f"kept at {cfg.hip_degrees:g} degrees")
            settings = self.bridged_settings(motion_off=space.motion is False)
            log.info("cloth hangs between the legs in most scans (%s of the points around "
                     "the thighs): canonical hips %s%s", ", ".join(f"{s:.0%}" for s in shares),
                     angle, f"; {settings}" if settings else "")
        return space

    def motion_learnable(self, subject: Subject, space: CanonicalSpace) -> bool | None:
        """Whether the subject's training frames can teach the surface its recent motion
        (``geometry.motion_min_share`` of them with a past,
        :func:`~scanimate.data.motion_history.history_share`); None where the surface sees
        no motion in ``space``. Says so in the log when they cannot."""
        from scanimate.data.motion_history import history_share

        geo = self.geometry_config(space)
        if not geo.motion_lags:
            return None
        with_past, total = history_share(subject.root, tuple(geo.motion_lags),
                                         geo.motion_break_speed,
                                         [frame.id for frame in subject.frames])
        if total and with_past >= geo.motion_min_share * total:
            return True
        reach = max(float(lag) for lag in geo.motion_lags)
        log.info("recent motion off: %d of %d training frames follow on from a frame of "
                 "their sequence within %g s (scans that are not a sequence); the surface "
                 "sees the pose alone", with_past, total, reach)
        return False

    def bridged_settings(self, motion_off: bool = False) -> str:
        """The settings the configuration gives a subject whose cloth hangs between the legs
        (its ``bridged_*`` keys that are set), as one phrase for the log; "" where none is.
        ``motion_off``: the subject's frames were found not to be a sequence, so its recent
        motion lags are not used (:meth:`motion_learnable`)."""
        net, geo = self.cfg.skinning.net, self.cfg.geometry
        parts = []
        if net.bridged_prior_field is not None:
            parts.append(f"{net.bridged_prior_field!r} prior weights")
        if geo.bridged_pose_encoding is not None:
            parts.append(f"{geo.bridged_pose_encoding} pose encoding")
        if geo.bridged_near_surface is not None:
            parts.append(f"near-surface distances at weight {geo.bridged_near_surface:g}")
        if geo.bridged_gap_share is not None:
            parts.append(f"{geo.bridged_gap_share:g} of E_LS's points between the legs")
        if geo.bridged_motion_lags is not None:
            lags = ", ".join(f"{float(lag):g}" for lag in geo.bridged_motion_lags)
            parts.append("the pose alone" if not lags else
                         "the pose alone (the scans are not a sequence)" if motion_off else
                         f"recent motion over {lags} s")
        if geo.bridged_iterations is not None:
            parts.append(f"{geo.bridged_iterations} geometry steps")
        return ", ".join(parts)

    def save_canonical_space(self, space: CanonicalSpace) -> None:
        space.save(self.canonical_space_path)

    def posed_scans(self, subject: Subject, space: CanonicalSpace) -> list[PosedScan]:
        """The subject's loaded frames in posed space, as the skinning stages see them."""
        skin = self.cfg.skinning
        return prepare_scans(subject.frames, subject.body, space.pose, skin.concave_threshold,
                             skin.curvature_scale, skin.curvature_offset)

    # -- building -------------------------------------------------------------------------

    def build_skinning(self, subject: Subject, space: CanonicalSpace, num_scans: int,
                       box: torch.Tensor | None = None) -> SkinningModel:
        """Untrained skinning nets (``box``: g^c's, default the canonical space's)."""
        box = torch.as_tensor(space.box, dtype=torch.float32) if box is None else box
        return SkinningModel(subject.canonical_body(space.pose), subject.body.tensor("weights"),
                             num_scans, self.skinning_config(space), box)

    def skinning_config(self, space: CanonicalSpace) -> SkinningNetConfig:
        """The run's skinning-net settings as its nets are built in ``space``: the config's,
        with ``bridged_prior_field`` for its ``prior_field`` when the space was chosen for
        cloth between the legs and the key is set; the "legs" field takes
        ``prior_legs_margin`` for ``prior_diffusion_margin``."""
        net = self.cfg.skinning.net
        if space.bridged and net.bridged_prior_field is not None:
            net = dataclasses.replace(net, prior_field=net.bridged_prior_field)
        if net.prior_field == "legs":
            net = dataclasses.replace(net, prior_diffusion_margin=net.prior_legs_margin)
        return net

    def build_geometry(self, subject: Subject, space: CanonicalSpace,
                       box: torch.Tensor | None = None,
                       prior_pose: np.ndarray | torch.Tensor | None = None) -> GeometryModel:
        """An untrained implicit surface (``box``: f's, default the canonical space's;
        ``prior_pose``: (72,) the pose of the body its prior starts from, default the
        canonical space's, see :mod:`scanimate.models.prior_body`)."""
        box = torch.as_tensor(space.box, dtype=torch.float32) if box is None else box
        pose = space.pose if prior_pose is None else np.asarray(
            torch.as_tensor(prior_pose).detach().cpu(), dtype=np.float64)
        return GeometryModel(box, self.geometry_config(space), subject.canonical_body(pose),
                             subject.body.faces)

    def geometry_config(self, space: CanonicalSpace) -> GeometryConfig:
        """The run's geometry settings as its surface is built in ``space``: the config's,
        with ``bridged_pose_encoding`` for its ``pose_encoding``, ``bridged_near_surface``
        for its ``near_surface``, ``bridged_gap_share`` for its ``gap_share`` and
        ``bridged_motion_lags`` for its ``motion_lags`` when the space was chosen for cloth
        between the legs and the key is set; no motion lags where the subject's frames were
        found not to be a sequence (``space.motion`` False)."""
        geo = self.cfg.geometry
        if space.bridged:
            chosen = {key: getattr(geo, f"bridged_{key}") for key in BRIDGED_GEOMETRY_KEYS}
            geo = dataclasses.replace(geo, **{k: v for k, v in chosen.items() if v is not None})
        geo = dataclasses.replace(geo, motion_lags=tuple(geo.motion_lags))
        if space.motion is False:
            geo = dataclasses.replace(geo, motion_lags=())
        return geo

    def build_texture(self, geometry: GeometryModel) -> TextureModel:
        return TextureModel(geometry, self.cfg.texture)

    # -- saving and loading -------------------------------------------------------------------

    def save(self, stage: str, state: dict) -> None:
        """Write a stage's checkpoint (``state["model"]`` the state dict) atomically."""
        save_checkpoint(self.checkpoint_path(stage), state)

    def checkpoint(self, stage: str, map_location: str | torch.device = "cpu") -> dict:
        return load_checkpoint(self.checkpoint_path(stage), map_location=map_location)

    def _load_state(self, model: torch.nn.Module, state: dict, stage: str) -> None:
        try:
            model.load_state_dict(state)
        except RuntimeError as exc:
            raise InputError(f"{stage} checkpoint does not match this configuration (net sizes "
                             "differ)", self.checkpoint_path(stage)) from exc

    def load_skinning(self, subject: Subject, space: CanonicalSpace,
                      device: torch.device | str = "cpu") -> tuple[SkinningModel, dict]:
        """The trained skinning model and its checkpoint dict."""
        ckpt = self.checkpoint("skinning")
        box = _saved_box(ckpt["model"], "forward_net.box")
        model = self.build_skinning(subject, space, int(ckpt["num_scans"]), box)
        self._load_state(model, ckpt["model"], "skinning")
        return model.to(device), ckpt

    def load_geometry(self, subject: Subject, space: CanonicalSpace,
                      device: torch.device | str = "cpu") -> GeometryModel:
        """The trained implicit surface, in eval mode."""
        ckpt = self.checkpoint("geometry", map_location=device)
        model = self.build_geometry(subject, space, _saved_box(ckpt["model"], "box"),
                                    ckpt.get("prior_pose"))
        model = model.to(device)
        self._load_state(model, ckpt["model"], "geometry")
        return model.eval()

    def load_texture(self, geometry: GeometryModel, device: torch.device | str = "cpu"
                     ) -> TextureModel | None:
        """The trained colour field, in eval mode; None when the run has no texture stage."""
        if not self.checkpoint_path("texture").is_file():
            return None
        model = self.build_texture(geometry).to(device)
        self._load_state(model, self.checkpoint("texture", map_location=device)["model"],
                         "texture")
        return model.eval()


def _saved_box(state: dict, key: str) -> torch.Tensor | None:
    """The (2, 3) normalisation box a checkpoint's state dict holds under ``key``, on the CPU."""
    box = state.get(key)
    if box is None:
        return None
    box = torch.as_tensor(box).detach().cpu().float()
    return box if box.shape == (2, 3) and bool(np.all((box[1] > box[0]).numpy())) else None
