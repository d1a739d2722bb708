"""The training run's stage drivers: each stage in order, resumable, with progress bars,
TensorBoard logs and periodic atomic checkpoints. Where things are written, and how the models
are built and loaded, is :class:`~scanimate.models.trained_run.TrainedRun`'s business."""

from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np
import torch

from scanimate.config import GeometryConfig, SkinningConfig
from scanimate.data.subject import Subject
from scanimate.errors import ConfigError, InputError
from scanimate.models.canonical import CanonicalSpace
from scanimate.models.canonicalize import CanonicalScan, canonicalize_scan, learned_weights_fn
from scanimate.models.posed_scan import PosedScan
from scanimate.models.skinning import SkinningModel
from scanimate.models.trained_run import TrainedRun
from scanimate.train import distributed as D
from scanimate.train.logger import RunLogger
from scanimate.train.skinning import train_stage
from scanimate.utils.device import resolve_device, resolve_precision
from scanimate.utils.io import atomic_save_npz, atomic_write_json
from scanimate.utils.progress import progress_bar

log = logging.getLogger(__name__)
SKINNING_STAGES = ("pretrain", "joint")


def canonical_space(run: TrainedRun, subject: Subject) -> CanonicalSpace:
    """The run's canonical space, written with the run the first time (rank 0 only)."""
    space = run.canonical_space(subject)
    if D.is_main() and not run.canonical_space_path.is_file():
        run.save_canonical_space(space)
    return space


def train_skinning(run: TrainedRun, subject: Subject, resume: bool, progress: bool = True,
                   logger: RunLogger | None = None) -> dict:
    """Stages 1 and 2, resuming from the checkpoint when asked; returns the summary."""
    cfg = run.cfg
    logger = logger or RunLogger(run.log_dir, enabled=False)
    main = D.is_main()  # only rank 0 writes
    device = resolve_device(cfg.device)
    space = canonical_space(run, subject)
    scans = run.posed_scans(subject, space)
    torch.manual_seed(cfg.seed)  # same seed -> same initial nets (and so the same run)
    path = run.checkpoint_path("skinning")
    state = {"stage": 0, "iteration": 0, "optimizer": None, "times": {}, "losses": {}}
    if resume and path.is_file():
        model, ckpt = run.load_skinning(subject, space, device)
        state.update({k: ckpt[k] for k in ("stage", "iteration", "optimizer", "times",
                                           "losses")})
    else:
        model = run.build_skinning(subject, space, len(scans)).to(device)
    summary: dict = {"losses": dict(state["losses"]), "times": dict(state["times"])}

    def save(s_idx: int, it: int, opt, complete: bool = False) -> None:
        run.save("skinning", {"model": model.state_dict(), "num_scans": len(scans),
                              "stage": s_idx, "iteration": it, "optimizer": opt,
                              "times": summary["times"], "losses": summary["losses"],
                              "complete": complete})

    for s_idx, stage in enumerate(SKINNING_STAGES):
        if s_idx < state["stage"]:
            continue
        start = state["iteration"] if s_idx == state["stage"] else 0
        opt_state = state["optimizer"] if s_idx == state["stage"] else None
        bar = progress_bar(desc=f"skinning/{stage}", disable=not (progress and main),
                           unit="it", leave=True, mininterval=1.0)
        t0 = time.perf_counter()

        def on_step(it, total, losses, bar=bar, stage=stage):
            bar.total = total
            if losses:  # read back every cfg.log_every steps
                logger.scalars(f"skinning/{stage}", losses, it, last=it == total)
                bar.set_postfix({k: f"{v:.4f}" for k, v in losses.items()
                                 if k in ("total", "body", "scan_prior", "position_cycle")},
                                refresh=False)
            bar.update(it - bar.n)

        def checkpoint(it, opt, s_idx=s_idx):
            if main:
                save(s_idx, it, opt)

        last = train_stage(model, scans, stage, cfg.skinning, seed=cfg.seed + s_idx,
                           start_iteration=start, optimizer_state=opt_state, on_step=on_step,
                           checkpoint=checkpoint, checkpoint_every=cfg.checkpoint_every,
                           precision=resolve_precision(cfg.precision, device),
                           read_every=cfg.log_every)
        bar.close()
        summary["times"][stage] = summary["times"].get(stage, 0.0) + time.perf_counter() - t0
        summary["losses"][stage] = last
        if main:
            save(s_idx + 1, 0, None, complete=s_idx == len(SKINNING_STAGES) - 1)
    if not main:
        D.barrier()
        return summary
    t0 = time.perf_counter()
    model.eval()
    canon = write_canonical_scans(run, model, scans)
    summary["times"]["canonicalize"] = time.perf_counter() - t0
    summary["kept_area_fraction"] = float(np.mean([c.kept_area_fraction for c in canon]))
    atomic_write_json(run.summary_path("skinning"), summary)
    D.barrier()
    return summary


def canonicalize_all(model: SkinningModel, scans: list[PosedScan], cfg: SkinningConfig
                     ) -> list[CanonicalScan]:
    """Every scan canonicalised as the run's settings say (refinement, distortion limits)."""
    return [canonicalize_scan(s, learned_weights_fn(model, s, cfg.refine_iterations),
                              stretch=cfg.distortion_stretch, shrink=cfg.distortion_shrink)
            for s in scans]


def write_canonical_scans(run: TrainedRun, model: SkinningModel, scans: list[PosedScan]
                          ) -> list[CanonicalScan]:
    from scanimate.data.meshio import Mesh, write_mesh

    run.canonical_dir.mkdir(parents=True, exist_ok=True)
    device = model.canonical_body.device  # canonicalised where the model is
    canon = canonicalize_all(model, [s.to(device) for s in scans], run.cfg.skinning)
    for c in canon:
        mesh_path, keep_path = run.canonical_scan_paths(c.id)
        if mesh_path.suffix == ".ply":  # an older run's: replaced by the compact file
            mesh_path.unlink()
            mesh_path, keep_path = run.canonical_scan_paths(c.id)
        colors = None if c.colors is None else c.colors.cpu().numpy()
        # float32 tensors: the compact arrays' float32 positions lose nothing; the faces keep
        # the scan's order, which the keep mask follows
        write_mesh(mesh_path, Mesh(c.vertices.cpu().numpy().astype(np.float64),
                                   c.faces.cpu().numpy(), colors))
        atomic_save_npz(keep_path, keep=c.keep.cpu().numpy())
    return canon


def read_canonical_scans(run: TrainedRun, subject: Subject, space: CanonicalSpace):
    """Canonical scans written by the skinning stage (or by the geometry stage, carried with
    the refined poses), as geometry samples (train split order), each with the pose features
    of its refined pose where the run refined them, and its recent motion when the surface
    sees it (the motion lags of ``run.geometry_config(space)``)."""
    from scanimate.data.meshio import read_mesh
    from scanimate.models.geometry import frame_unit, subject_motions
    from scanimate.train.geometry import canonical_samples

    refined = run.refined_poses()
    geo = run.geometry_config(space)
    motions = subject_motions(subject.root, tuple(geo.motion_lags), frame_unit(subject.frames[0]),
                              geo.motion_break_speed)
    out = []
    for frame in subject.frames:
        found = None if refined is None else refined.get(frame.id)
        pose = frame.pose if found is None else found[0]
        mesh_path, keep_path = run.canonical_scan_paths(frame.id)
        if not mesh_path.is_file() or not keep_path.is_file():
            raise InputError("canonical scan missing; run the skinning stage first", mesh_path)
        mesh = read_mesh(mesh_path)
        with np.load(keep_path) as data:
            keep = torch.as_tensor(data["keep"])
        colors = None if mesh.colors is None else torch.as_tensor(mesh.colors)
        out.append(canonical_samples(torch.as_tensor(mesh.vertices, dtype=torch.float32),
                                     torch.as_tensor(mesh.faces), keep,
                                     torch.as_tensor(pose, dtype=torch.float32), colors,
                                     motions.get(frame.id)))
    return out


def body_samples(subject: Subject, space: CanonicalSpace):
    """Every triangle of the canonical minimal body, as geometry samples."""
    from scanimate.train.geometry import canonical_samples

    faces = torch.as_tensor(subject.body.faces)
    return canonical_samples(subject.canonical_body(space.pose), faces,
                             torch.ones(len(faces), dtype=torch.bool), torch.zeros(72))


def swap_hands_feet(scans: list, subject: Subject, space: CanonicalSpace) -> list:
    """The canonical scans with their hands and feet replaced by the minimal body's."""
    from scanimate.train.geometry import hand_foot_vertices, replace_hands_feet

    region = hand_foot_vertices(subject.body.tensor("weights"))
    return replace_hands_feet(scans, subject.canonical_body(space.pose),
                              torch.as_tensor(subject.body.faces), region)


def _resumable_stage(run: TrainedRun, name: str, model: torch.nn.Module, train_fn,
                     iterations: int, resume: bool, progress: bool, logger: RunLogger | None,
                     shown: tuple[str, ...], preview=None, extra_state=None) -> dict:
    """Shared driver of the geometry and texture stages: resume, progress bar, TensorBoard,
    periodic atomic checkpoints (rank 0 only), final checkpoint + ``<name>.json``.

    ``train_fn(start_iteration, optimizer_state, on_step, checkpoint, checkpoint_every)``
    runs the stage's loop and returns its last losses. ``preview()`` (optional) returns an
    image of the canonical avatar, logged every ``cfg.preview_every`` iterations.
    ``extra_state()`` (optional) returns more entries for every checkpoint (the geometry
    stage's pose corrections, which its final checkpoint must keep).
    """
    cfg = run.cfg
    logger = logger or RunLogger(run.log_dir, enabled=False)
    main = D.is_main()
    start, opt_state, elapsed = 0, None, 0.0
    if resume and run.checkpoint_path(name).is_file():
        ckpt = run.checkpoint(name)
        model.load_state_dict(ckpt["model"])
        start, opt_state, elapsed = int(ckpt["iteration"]), ckpt["optimizer"], ckpt["seconds"]
    bar = progress_bar(desc=name, disable=not (progress and main), unit="it", mininterval=1.0)
    t0 = time.perf_counter()

    def on_step(it, total, losses):
        if losses:  # read back every cfg.log_every steps
            logger.scalars(name, losses, it, last=it == total)
            bar.set_postfix({k: f"{v:.4f}" for k, v in losses.items() if k in shown},
                            refresh=False)
        if preview is not None and logger.enabled and (it % cfg.preview_every == 0 or
                                                       it == total):
            image = preview()
            if image is not None:
                logger.image(f"{name}/canonical_avatar", image, it)
        bar.total = total
        bar.update(it - bar.n)

    def state(it, opt, complete=False):
        return {"model": model.state_dict(), "iteration": it, "optimizer": opt,
                "seconds": elapsed + time.perf_counter() - t0, "complete": complete,
                **({} if extra_state is None else extra_state())}

    def checkpoint(it, opt):
        if main:
            run.save(name, state(it, opt))

    last = train_fn(start, opt_state, on_step, checkpoint, cfg.checkpoint_every)
    bar.close()
    summary = {"losses": last, "seconds": elapsed + time.perf_counter() - t0}
    if main:
        run.save(name, state(iterations, None, complete=True))
        atomic_write_json(run.summary_path(name), summary)
    D.barrier()
    return summary


def train_geometry_stage(run: TrainedRun, subject: Subject, resume: bool, progress: bool = True,
                         logger: RunLogger | None = None) -> dict:
    """Stage 3 with the skinning nets frozen; resumable; returns the summary. A run that
    refines its training poses (``poses.enabled``, :mod:`scanimate.train.pose_refine`) learns
    them here, then writes them (``RUN/poses.npz``) and its canonical scans carried with them."""
    from scanimate.train.geometry import train_geometry
    from scanimate.train.pose_refine import refinement_wanted

    cfg = run.cfg
    device = resolve_device(cfg.device)
    space = canonical_space(run, subject)
    skin, _ = run.load_skinning(subject, space, device)
    refiner = None
    if refinement_wanted(cfg.poses, subject_is_fitted(subject)):
        refiner = pose_refiner(run, subject, space, skin)
        with torch.no_grad():  # the scans at the fit, as the skinning stage left them
            scans = [refiner.samples(row) for row in range(len(subject.frames))]
    else:
        scans = read_canonical_scans(run, subject, space)
        if cfg.geometry.replace_hands_feet:
            scans = swap_hands_feet(scans, subject, space)
    prior = prior_body_pose(run, subject, space, scans, resume)
    torch.manual_seed(cfg.seed + 2)
    model = run.build_geometry(subject, space, prior_pose=None if prior is None else prior[0])
    model = model.to(device)
    body = body_samples(subject, space)
    geo = geometry_schedule(run.geometry_config(space), space, refiner is not None)

    def train_fn(start, opt_state, on_step, checkpoint, every):
        return train_geometry(model, skin.forward_net, scans, body, geo,
                              seed=cfg.seed + 2, start_iteration=start,
                              optimizer_state=opt_state, on_step=on_step,
                              checkpoint=checkpoint, checkpoint_every=every,
                              precision=resolve_precision(cfg.precision, device),
                              read_every=cfg.log_every, poses=refiner)

    def preview():
        return canonical_preview(model, skin.forward_net)

    shown = (("total", "surface", "normal", "eikonal", "near_surface")
             + (("pose_prior",) if refiner else ()))
    def extra() -> dict:
        out = {} if prior is None else {"prior_pose": torch.as_tensor(prior[0]),
                                        "prior_ends": prior[1]}
        if refiner is not None:
            out.update(poses=refiner.corrections.delta.detach().clone(),
                       skeleton=refiner.shape.detach().clone())
        return out

    summary = _resumable_stage(run, "geometry", model, train_fn, geo.iterations, resume,
                               progress, logger, shown, preview, extra)
    if prior is not None:
        summary["prior_ends"] = prior[1]
        if D.is_main():
            atomic_write_json(run.summary_path("geometry"), summary)
    if refiner is not None:
        summary["poses"] = finish_pose_refinement(run, subject, refiner)
        if D.is_main():
            atomic_write_json(run.summary_path("geometry"), summary)
        D.barrier()
    return summary


def prior_body_pose(run: TrainedRun, subject: Subject, space: CanonicalSpace, scans: list,
                    resume: bool) -> tuple[np.ndarray, dict] | None:
    """The (72,) pose of the body f's prior starts from, with its end segments turned to meet
    the canonical ``scans`` (geometry samples) and the fit's summary
    (:func:`scanimate.models.prior_body.fit_end_rotations`), when ``geometry.prior_ends``
    asks for it; None otherwise. A resumed stage takes the pose its checkpoint saved."""
    from scanimate.models.prior_body import fit_end_rotations, joint_indices

    geo = run.cfg.geometry
    if geo.prior_ends not in ("auto", "always", "never"):
        raise ConfigError(f"geometry.prior_ends must be auto, always or never, "
                          f"got {geo.prior_ends!r}")
    wanted = geo.prior_ends == "always" or (geo.prior_ends == "auto"
                                            and subject_is_fitted(subject))
    if not wanted or geo.prior != "body":
        return None
    joints = joint_indices(geo.prior_end_joints)
    if resume and run.checkpoint_path("geometry").is_file():
        ckpt = run.checkpoint("geometry")
        if ckpt.get("prior_pose") is not None:
            return (np.asarray(ckpt["prior_pose"], dtype=np.float64),
                    dict(ckpt.get("prior_ends", {})))
    rng = np.random.default_rng(run.cfg.seed + 3)
    points = []
    for s in scans:  # up to 8000 triangle centres a scan
        centres = s.corners.detach().mean(dim=1).cpu().numpy()
        points.append(centres[rng.choice(len(centres), min(len(centres), 8000),
                                         replace=False)])
    pose, summary = fit_end_rotations(subject.body, subject.betas_tensor(), space.pose,
                                      np.concatenate(points), joints,
                                      iterations=geo.prior_end_iterations)
    turns = ", ".join(f"{k} {v:.0f}" for k, v in summary["turn_deg"].items())
    log.info("prior body turned to meet the canonical scans (degrees: %s); its end segments "
             "%.2f -> %.2f mm from them (median)", turns, summary["median_before_mm"],
             summary["median_after_mm"])
    return pose, summary


def subject_is_fitted(subject: Subject) -> bool:
    """Whether the subject's fits came from ``scanimate fit`` (or a refit of its output), as
    its ``subject.json`` records."""
    from scanimate.data.subject_dir import SubjectDir

    folder = SubjectDir(subject.root)
    if not folder.has_meta():
        return False
    source = folder.meta.source or {}
    return source.get("kind") == "scanimate fit"


def pose_refiner(run: TrainedRun, subject: Subject, space: CanonicalSpace, skin: SkinningModel):
    """The :class:`~scanimate.train.pose_refine.PoseRefiner` of the run's training frames: each
    scan with the inverse-skinning weights of the skinning stage (canonicalised again where
    the model is, as the skinning stage did; the weights are kept on the CPU) and its kept
    triangles (less the hands and feet when ``geometry.replace_hands_feet`` swaps them for the
    body's)."""
    from scanimate.models.geometry import frame_unit, subject_motions
    from scanimate.train.geometry import hand_foot_vertices, hands_feet_part, outside_hands_feet
    from scanimate.train.pose_refine import (
        MovableScan,
        PoseCorrections,
        PoseRefiner,
        sequence_neighbours,
    )

    cfg = run.cfg
    posed = run.posed_scans(subject, space)
    device = skin.canonical_body.device  # canonicalised where the model is, as the stage did
    with torch.no_grad():
        canon = canonicalize_all(skin, [s.to(device) for s in posed], cfg.skinning)
    extra = region = body_canonical = None
    if cfg.geometry.replace_hands_feet:
        region = hand_foot_vertices(subject.body.tensor("weights"))
        body_canonical = subject.canonical_body(space.pose)
        extra = hands_feet_part(body_canonical, torch.as_tensor(subject.body.faces), region)
    geo = run.geometry_config(space)
    motions = subject_motions(subject.root, tuple(geo.motion_lags), frame_unit(subject.frames[0]),
                              geo.motion_break_speed)
    scans = []
    for frame, c in zip(subject.frames, canon, strict=True):
        faces = c.faces[c.keep].cpu()
        if region is not None:
            faces = faces[outside_hands_feet(c.vertices.cpu()[faces], body_canonical, region)]
        scans.append(MovableScan(torch.as_tensor(frame.scan.vertices, dtype=torch.float32),
                                 c.weights.detach().float().cpu(), faces, extra,
                                 torch.as_tensor(np.asarray(frame.scan.faces),
                                                 dtype=torch.int64), motions.get(frame.id)))
    fit_pose = np.stack([np.asarray(f.pose, dtype=np.float32) for f in subject.frames])
    fit_transl = np.stack([np.asarray(f.transl, dtype=np.float32) for f in subject.frames])
    corrections = PoseCorrections(torch.as_tensor(fit_pose), torch.as_tensor(fit_transl),
                                  sequence_neighbours(subject.ids, cfg.poses.neighbour_gap))
    body, shape_joints = subject.body, None
    if cfg.poses.skeleton and body.num_betas:  # (K, 24, 3): the joints' change per beta
        shape_joints = torch.as_tensor(body.joint_shapedirs().transpose(2, 0, 1),
                                       dtype=torch.float32)
    return PoseRefiner(corrections, scans, subject.rest_joints(), body.parents,
                       torch.as_tensor(space.pose, dtype=torch.float32), cfg.poses,
                       shape_joints, body.betas_std)


def finish_pose_refinement(run: TrainedRun, subject: Subject, refiner) -> dict:
    """Write the refined poses, their report (:mod:`scanimate.train.pose_report`) and the
    canonical scans carried with them (rank 0); returns
    the summary of how far the poses moved. A resumed, already finished stage has its poses
    on disk already: they are read back, not overwritten with the start's."""
    from scanimate.data.meshio import Mesh, write_mesh
    from scanimate.models.frame_poses import FramePoses

    ckpt = run.checkpoint("geometry")
    state = ckpt.get("poses")
    if state is not None:
        with torch.no_grad():
            refiner.corrections.delta.copy_(state)
            if ckpt.get("skeleton") is not None and len(ckpt["skeleton"]) == len(refiner.shape):
                refiner.shape.copy_(ckpt["skeleton"])
    pose, transl = refiner.corrections.refined()
    betas = fit_betas = None
    if refiner.cfg.skeleton and len(refiner.shape):
        fit_betas = np.zeros(len(refiner.shape))
        fit_betas[:len(subject.betas)] = subject.betas
        betas = fit_betas + refiner.shape.double().numpy()
    poses = FramePoses(list(subject.ids), pose, transl,
                       refiner.corrections.fit_pose.double().numpy(),
                       refiner.corrections.fit_transl.double().numpy(), betas, fit_betas)
    if D.is_main():
        from scanimate.train.pose_report import write_pose_report

        run.save_refined_poses(poses)
        write_pose_report(run, poses, subject, refiner.cfg.method, refiner.rounds,
                          refiner.round_distances)
        for row, frame in enumerate(subject.frames):
            mesh_path, _ = run.canonical_scan_paths(frame.id)
            with torch.no_grad():
                verts = refiner.canonical_vertices(row).double().numpy()
            colors = frame.scan.colors
            write_mesh(mesh_path, Mesh(verts, np.asarray(frame.scan.faces), colors))
    rot, moved = poses.rotation_change_degrees(), poses.translation_change_mm()
    out = {"frames": len(poses.ids), "method": refiner.cfg.method,
           "max_joint_change_deg_mean": float(rot.mean()),
           "max_joint_change_deg_max": float(rot.max()),
           "transl_change_mm_mean": float(moved.mean()),
           "transl_change_mm_max": float(moved.max())}
    if refiner.rounds:
        out["refit_rounds"] = refiner.rounds
    if refiner.skeleton_rounds:
        out["skeleton_rounds"] = refiner.skeleton_rounds
        out["rest_joints_moved_mm"] = float(1000.0 * (refiner.rest_joints - refiner.fit_joints)
                                            .norm(dim=-1).mean())
    return out


def geometry_schedule(cfg: GeometryConfig, space: CanonicalSpace,
                      refined: bool = False) -> GeometryConfig:
    """``cfg`` with ``bridged_iterations`` for its ``iterations`` when the run's canonical
    space was chosen for cloth between the legs (and the key is set), and at least
    ``refined_iterations`` when the run refines its training poses (``refined``, and the key
    is set); else ``cfg`` itself."""
    steps = cfg.iterations
    if space.bridged and cfg.bridged_iterations is not None:
        steps = int(cfg.bridged_iterations)
    if refined and cfg.refined_iterations is not None:
        steps = max(steps, int(cfg.refined_iterations))
    return cfg if steps == cfg.iterations else dataclasses.replace(cfg, iterations=steps)


@torch.no_grad()
def canonical_preview(model, forward_net, resolution: int = 64):
    """A small front/back render (uint8 image) of the canonical surface at the rest pose, for
    TensorBoard; None while the surface is empty."""
    from scanimate.mesh.extract import extract_mesh
    from scanimate.render.raster import render

    feats = torch.zeros(1, 23, 4, device=model.box.device)

    def fn(points):
        return model.sdf(points.to(model.box.device)[None].float(), feats, forward_net)[0].cpu()

    was_training = model.training
    model.eval()
    verts, faces, _ = extract_mesh(fn, model.box.cpu().numpy(), resolution=resolution,
                                   coarse=16, torch_input=True)
    model.train(was_training)
    if len(faces) == 0:
        return None
    views = [render(verts, faces, None, size=(160, 200), yaw=yaw) for yaw in (0.0, np.pi)]
    return np.concatenate(views, axis=1)


def train_texture_stage(run: TrainedRun, subject: Subject, resume: bool, progress: bool = True,
                        logger: RunLogger | None = None) -> dict:
    """Stage 4 with skinning and geometry frozen; resumable; returns the summary."""
    from scanimate.train.texture import train_texture

    cfg = run.cfg
    device = resolve_device(cfg.device)
    space = canonical_space(run, subject)
    skin, _ = run.load_skinning(subject, space, device)
    geometry = run.load_geometry(subject, space, device)
    scans = read_canonical_scans(run, subject, space)
    if all(s.corner_colors is None for s in scans):
        raise InputError("the scans have no vertex colours; leave out the texture stage",
                         subject.root)
    torch.manual_seed(cfg.seed + 3)
    model = run.build_texture(geometry).to(device)

    def train_fn(start, opt_state, on_step, checkpoint, every):
        return train_texture(model, geometry, skin.forward_net, scans, cfg.texture,
                             seed=cfg.seed + 3, start_iteration=start,
                             optimizer_state=opt_state, on_step=on_step,
                             checkpoint=checkpoint, checkpoint_every=every,
                             precision=resolve_precision(cfg.precision, device),
                             read_every=cfg.log_every)

    return _resumable_stage(run, "texture", model, train_fn, cfg.texture.iterations, resume,
                            progress, logger, ("color_l1",))
