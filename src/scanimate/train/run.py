"""A training run: the run directory, the stages in order, checkpoints and canonical scans.

Run directory::

    RUN_DIR/config.yaml                resolved configuration
    RUN_DIR/checkpoints/skinning.pt    nets, latents, stage progress (resumable)
    RUN_DIR/canonical/<id>.ply         canonicalised scans (all triangles, colours kept)
    RUN_DIR/canonical/<id>.keep.npz    keep: (F,) bool, triangles kept by the distortion filter
    RUN_DIR/checkpoints/geometry.pt    SDF net (stage 3), RUN_DIR/checkpoints/texture.pt (stage 4)
    RUN_DIR/skinning.json              losses and timings of the skinning stages (and
                                       geometry.json, texture.json)
    RUN_DIR/logs/                      TensorBoard event files (every loss and learning rate)
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from scanimate.body import BodyModel, load_body_model
from scanimate.errors import InputError
from scanimate.train import config as C
from scanimate.train import distributed as D
from scanimate.train.canonicalize import CanonicalScan, canonicalize_scan, learned_weights_fn
from scanimate.train.checkpoint import load_checkpoint, save_checkpoint
from scanimate.train.logger import RunLogger
from scanimate.train.scan_data import PosedScan, prepare_scans
from scanimate.train.skinning import SkinningModel, train_stage
from scanimate.utils.io import atomic_save_npz, atomic_write_json, atomic_write_text

log = logging.getLogger(__name__)
SKINNING_STAGES = ("pretrain", "joint")


def resolve_device(name: str) -> torch.device:
    """"auto" -> CUDA when available (this rank's GPU under torchrun), else the CPU."""
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        return torch.device("cpu")
    try:
        return torch.device(name)
    except RuntimeError as exc:
        raise InputError(f"unknown device {name!r}") from exc


@dataclass
class Subject:
    """What the stages read from a subject directory."""

    root: Path
    body: BodyModel
    betas: np.ndarray
    frames: list  # scanimate.data.dataset.Frame, train split (only the first when not loaded)
    ids: list[str]  # every frame id of the split, in latent-table order

    @classmethod
    def load(cls, root: Path, cfg: C.RunConfig, split: str = "train",
             all_frames: bool = True) -> Subject:
        """Read the subject; ``all_frames=False`` reads just the first frame's fit (enough
        for posing a trained avatar: body, shape and ids)."""
        from scanimate.data.dataset import SubjectDataset
        from scanimate.data.fitcheck import fit_check

        ds = SubjectDataset(root, split=split)
        name = ds.meta.get("body_model", "anny24")
        body = load_body_model(name, path=cfg.body_path or None)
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

    def canonical_body(self) -> torch.Tensor:
        """(V, 3) the subject's minimal body in the canonical pose."""
        betas = torch.as_tensor(self.betas) if self.betas.size else None
        return self.body.canonical(betas).vertices[0]


def build_skinning_model(subject: Subject, cfg: C.RunConfig, num_scans: int) -> SkinningModel:
    weights = subject.body.tensor("weights")
    return SkinningModel(subject.canonical_body(), weights, num_scans, cfg.skinning.net)


def skinning_checkpoint_path(run_dir: Path) -> Path:
    return Path(run_dir) / "checkpoints" / "skinning.pt"


def load_skinning(run_dir: Path, subject: Subject, cfg: C.RunConfig,
                  device: torch.device | str = "cpu") -> tuple[SkinningModel, dict]:
    """The trained skinning model of a run (and its checkpoint dict)."""
    ckpt = load_checkpoint(skinning_checkpoint_path(run_dir))
    model = build_skinning_model(subject, cfg, int(ckpt["num_scans"]))
    try:
        model.load_state_dict(ckpt["model"])
    except RuntimeError as exc:
        raise InputError("checkpoint does not match this configuration (net sizes differ)",
                         skinning_checkpoint_path(run_dir)) from exc
    return model.to(device), ckpt


def train_skinning(run_dir: Path, subject: Subject, cfg: C.RunConfig, resume: bool,
                   progress: bool = True, logger: RunLogger | None = None) -> dict:
    """Stages 1 and 2, resuming from the checkpoint when asked; returns the summary."""
    logger = logger or RunLogger(Path(run_dir) / "logs", enabled=False)
    main = D.is_main()  # only rank 0 writes
    device = resolve_device(cfg.device)
    scans = prepare_scans(subject.frames, subject.body, cfg.skinning.concave_threshold)
    torch.manual_seed(cfg.seed)  # same seed -> same initial nets (and so the same run)
    model = build_skinning_model(subject, cfg, len(scans)).to(device)
    path = skinning_checkpoint_path(run_dir)
    state = {"stage": 0, "iteration": 0, "optimizer": None, "times": {}, "losses": {}}
    if resume and path.is_file():
        ckpt = load_checkpoint(path)
        model.load_state_dict(ckpt["model"])
        state.update({k: ckpt[k] for k in ("stage", "iteration", "optimizer", "times",
                                           "losses")})
    summary: dict = {"losses": dict(state["losses"]), "times": dict(state["times"])}
    for s_idx, stage in enumerate(SKINNING_STAGES):
        if s_idx < state["stage"]:
            continue
        start = state["iteration"] if s_idx == state["stage"] else 0
        opt_state = state["optimizer"] if s_idx == state["stage"] else None
        bar = tqdm(desc=f"skinning/{stage}", disable=not (progress and main), unit="it",
                   leave=True,
                   mininterval=1.0)
        t0 = time.perf_counter()

        def on_step(it, total, losses, bar=bar, stage=stage):
            logger.scalars(f"skinning/{stage}", losses, it, last=it == total)
            bar.total = total
            bar.set_postfix({k: f"{v:.4f}" for k, v in losses.items()
                             if k in ("total", "body", "scan_prior", "position_cycle")},
                            refresh=False)
            bar.update(it - bar.n)

        def checkpoint(it, opt, s_idx=s_idx):
            if main:
                save_checkpoint(path, {"model": model.state_dict(), "num_scans": len(scans),
                                       "stage": s_idx, "iteration": it, "optimizer": opt,
                                       "times": summary["times"],
                                       "losses": summary["losses"], "complete": False})

        last = train_stage(model, scans, stage, cfg.skinning, seed=cfg.seed + s_idx,
                           start_iteration=start, optimizer_state=opt_state, on_step=on_step,
                           checkpoint=checkpoint, checkpoint_every=cfg.checkpoint_every)
        bar.close()
        summary["times"][stage] = summary["times"].get(stage, 0.0) + time.perf_counter() - t0
        summary["losses"][stage] = last
        if not main:
            continue
        save_checkpoint(path, {"model": model.state_dict(), "num_scans": len(scans),
                               "stage": s_idx + 1, "iteration": 0, "optimizer": None,
                               "times": summary["times"], "losses": summary["losses"],
                               "complete": s_idx == 1})
    if not main:
        D.barrier()
        return summary
    t0 = time.perf_counter()
    model.eval()
    canon = write_canonical_scans(run_dir, model.cpu(), scans, cfg.skinning.refine_iterations)
    summary["times"]["canonicalize"] = time.perf_counter() - t0
    summary["kept_area_fraction"] = float(np.mean([c.kept_area_fraction for c in canon]))
    atomic_write_json(Path(run_dir) / "skinning.json", summary)
    D.barrier()
    return summary


def canonicalize_all(model: SkinningModel, scans: list[PosedScan], refine_iterations: int = 0
                     ) -> list[CanonicalScan]:
    return [canonicalize_scan(s, learned_weights_fn(model, s, refine_iterations))
            for s in scans]


def write_canonical_scans(run_dir: Path, model: SkinningModel, scans: list[PosedScan],
                          refine_iterations: int = 0) -> list[CanonicalScan]:
    from scanimate.data.meshio import Mesh, write_mesh

    out = Path(run_dir) / "canonical"
    out.mkdir(parents=True, exist_ok=True)
    canon = canonicalize_all(model, scans, refine_iterations)
    for c in canon:
        colors = None if c.colors is None else c.colors.numpy()
        write_mesh(out / f"{c.id}.ply", Mesh(c.vertices.numpy().astype(np.float64),
                                              c.faces.numpy(), colors))
        atomic_save_npz(out / f"{c.id}.keep.npz", keep=c.keep.numpy())
    return canon


def skinning_complete(run_dir: Path) -> bool:
    path = skinning_checkpoint_path(run_dir)
    if not path.is_file():
        return False
    return bool(load_checkpoint(path).get("complete", False))


def prepare_run_dir(run_dir: Path, cfg: C.RunConfig, resume: bool, force: bool) -> None:
    """Create the run dir; an existing one needs ``resume`` or ``force``."""
    import shutil

    run_dir = Path(run_dir)
    if run_dir.exists() and any(run_dir.iterdir()):
        if force:
            shutil.rmtree(run_dir)
        elif not resume:
            raise InputError("run directory exists; pass --resume to continue it or --force "
                             "to start over", run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / "config.yaml", C.to_yaml(cfg))


def geometry_checkpoint_path(run_dir: Path) -> Path:
    return Path(run_dir) / "checkpoints" / "geometry.pt"


def read_canonical_scans(run_dir: Path, subject: Subject):
    """Canonical scans written by the skinning stage, as geometry samples (train split order)."""
    from scanimate.data.meshio import read_mesh
    from scanimate.train.geometry import canonical_samples

    out = []
    for frame in subject.frames:
        mesh_path = Path(run_dir) / "canonical" / f"{frame.id}.ply"
        keep_path = Path(run_dir) / "canonical" / f"{frame.id}.keep.npz"
        if not mesh_path.is_file() or not keep_path.is_file():
            raise InputError("canonical scan missing; run the skinning stage first", mesh_path)
        mesh = read_mesh(mesh_path)
        with np.load(keep_path) as data:
            keep = torch.as_tensor(data["keep"])
        colors = None if mesh.colors is None else torch.as_tensor(mesh.colors)
        out.append(canonical_samples(torch.as_tensor(mesh.vertices, dtype=torch.float32),
                                     torch.as_tensor(mesh.faces), keep,
                                     torch.as_tensor(frame.pose, dtype=torch.float32), colors))
    return out


def build_geometry_model(subject: Subject, cfg: C.RunConfig):
    from scanimate.train.geometry import GeometryModel

    return GeometryModel(subject.canonical_body(), cfg.geometry, subject.body.faces)


def body_samples(subject: Subject):
    from scanimate.train.geometry import canonical_samples

    faces = torch.as_tensor(subject.body.faces)
    return canonical_samples(subject.canonical_body(), faces,
                             torch.ones(len(faces), dtype=torch.bool), torch.zeros(72))


def swap_hands_feet(scans: list, subject: Subject) -> list:
    """The canonical scans with their hands and feet replaced by the minimal body's."""
    from scanimate.train.geometry import hand_foot_vertices, replace_hands_feet

    region = hand_foot_vertices(subject.body.tensor("weights"))
    return replace_hands_feet(scans, subject.canonical_body(),
                              torch.as_tensor(subject.body.faces), region)


def _resumable_stage(run_dir: Path, name: str, model: torch.nn.Module, train_fn, iterations: int,
                     cfg: C.RunConfig, resume: bool, progress: bool, logger: RunLogger | None,
                     shown: tuple[str, ...], preview=None) -> dict:
    """Shared driver of the geometry and texture stages: resume, progress bar, TensorBoard,
    periodic atomic checkpoints (rank 0 only), final checkpoint + ``<name>.json``.

    ``train_fn(start_iteration, optimizer_state, on_step, checkpoint, checkpoint_every)``
    runs the stage's loop and returns its last losses. ``preview()`` (optional) returns an
    image of the canonical avatar, logged every ``cfg.preview_every`` iterations.
    """
    logger = logger or RunLogger(Path(run_dir) / "logs", enabled=False)
    main = D.is_main()
    path = Path(run_dir) / "checkpoints" / f"{name}.pt"
    start, opt_state, elapsed = 0, None, 0.0
    if resume and path.is_file():
        ckpt = load_checkpoint(path)
        model.load_state_dict(ckpt["model"])
        start, opt_state, elapsed = int(ckpt["iteration"]), ckpt["optimizer"], ckpt["seconds"]
    bar = tqdm(desc=name, disable=not (progress and main), unit="it", mininterval=1.0)
    t0 = time.perf_counter()

    def on_step(it, total, losses):
        logger.scalars(name, losses, it, last=it == total)
        if preview is not None and logger.enabled and (it % cfg.preview_every == 0 or
                                                       it == total):
            image = preview()
            if image is not None:
                logger.image(f"{name}/canonical_avatar", image, it)
        bar.total = total
        bar.set_postfix({k: f"{v:.4f}" for k, v in losses.items() if k in shown}, refresh=False)
        bar.update(it - bar.n)

    def state(it, opt, complete=False):
        return {"model": model.state_dict(), "iteration": it, "optimizer": opt,
                "seconds": elapsed + time.perf_counter() - t0, "complete": complete}

    def checkpoint(it, opt):
        if main:
            save_checkpoint(path, state(it, opt))

    last = train_fn(start, opt_state, on_step, checkpoint, cfg.checkpoint_every)
    bar.close()
    summary = {"losses": last, "seconds": elapsed + time.perf_counter() - t0}
    if main:
        save_checkpoint(path, state(iterations, None, complete=True))
        atomic_write_json(Path(run_dir) / f"{name}.json", summary)
    D.barrier()
    return summary


def train_geometry_stage(run_dir: Path, subject: Subject, cfg: C.RunConfig, resume: bool,
                         progress: bool = True, logger: RunLogger | None = None) -> dict:
    """Stage 3 with the skinning nets frozen; resumable; returns the summary."""
    from scanimate.train.geometry import train_geometry

    device = resolve_device(cfg.device)
    skin, _ = load_skinning(run_dir, subject, cfg, device)
    scans = read_canonical_scans(run_dir, subject)
    if cfg.geometry.replace_hands_feet:
        scans = swap_hands_feet(scans, subject)
    torch.manual_seed(cfg.seed + 2)
    model = build_geometry_model(subject, cfg).to(device)
    body = body_samples(subject)

    def train_fn(start, opt_state, on_step, checkpoint, every):
        return train_geometry(model, skin.forward_net, scans, body, cfg.geometry,
                              seed=cfg.seed + 2, start_iteration=start,
                              optimizer_state=opt_state, on_step=on_step,
                              checkpoint=checkpoint, checkpoint_every=every)

    def preview():
        return canonical_preview(model, skin.forward_net)

    return _resumable_stage(run_dir, "geometry", model, train_fn, cfg.geometry.iterations, cfg,
                            resume, progress, logger, ("total", "surface", "normal", "eikonal"),
                            preview)


@torch.no_grad()
def canonical_preview(model, forward_net, resolution: int = 64):
    """A small front/back render (uint8 image) of the canonical surface at the rest pose, for
    TensorBoard; None while the surface is empty."""
    from scanimate.mesh.extract import extract_mesh
    from scanimate.synth.preview import render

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


def load_geometry(run_dir: Path, subject: Subject, cfg: C.RunConfig,
                  device: torch.device | str = "cpu"):
    """The trained geometry model of a run."""
    path = geometry_checkpoint_path(run_dir)
    ckpt = load_checkpoint(path, map_location=device)
    model = build_geometry_model(subject, cfg).to(device)
    try:
        model.load_state_dict(ckpt["model"])
    except RuntimeError as exc:
        raise InputError("checkpoint does not match this configuration", path) from exc
    return model.eval()


def train_texture_stage(run_dir: Path, subject: Subject, cfg: C.RunConfig, resume: bool,
                        progress: bool = True, logger: RunLogger | None = None) -> dict:
    """Stage 4 with skinning and geometry frozen; resumable; returns the summary."""
    from scanimate.train.texture import TextureModel, train_texture

    device = resolve_device(cfg.device)
    skin, _ = load_skinning(run_dir, subject, cfg, device)
    geometry = load_geometry(run_dir, subject, cfg, device)
    scans = read_canonical_scans(run_dir, subject)
    if all(s.corner_colors is None for s in scans):
        raise InputError("the scans have no vertex colours; leave out the texture stage",
                         subject.root)
    torch.manual_seed(cfg.seed + 3)
    model = TextureModel(geometry, cfg.texture).to(device)

    def train_fn(start, opt_state, on_step, checkpoint, every):
        return train_texture(model, geometry, skin.forward_net, scans, cfg.texture,
                             seed=cfg.seed + 3, start_iteration=start,
                             optimizer_state=opt_state, on_step=on_step,
                             checkpoint=checkpoint, checkpoint_every=every)

    return _resumable_stage(run_dir, "texture", model, train_fn, cfg.texture.iterations, cfg,
                            resume, progress, logger, ("color_l1",))


def stage_complete(run_dir: Path, stage: str) -> bool:
    path = Path(run_dir) / "checkpoints" / f"{stage}.pt"
    return path.is_file() and bool(load_checkpoint(path).get("complete", False))
