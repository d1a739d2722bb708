"""Synthetic subjects end to end: presets, motions, ground truth, scans, the written layout.

:func:`synthesize_subject` dresses a random anny24 shape (betas drawn from the seed,
:mod:`scanimate.synth.clothed`), plays training and extrapolation motions
(:mod:`scanimate.synth.motions`), poses the clothed surface with its pose-dependent folds
(:mod:`scanimate.synth.deform`), scans every frame (:mod:`scanimate.synth.scanner`) and writes
the layout of :mod:`scanimate.synth.layout`.

Determinism: every random stream is seeded from the subject seed and a fixed stream tag
(shape, garments) or from (seed, crc32(sequence name), frame index) (scanner, pose noise), and
the per-frame work is plain numpy, so the same arguments give byte-identical files whether
frames run in one process or in worker processes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from scanimate import __version__
from scanimate.body.loaders import load_body_model
from scanimate.body.skeleton import VITRUVIAN_HIP_DEGREES
from scanimate.data.subject_dir import SubjectDir, SubjectMeta
from scanimate.errors import ConfigError
from scanimate.synth import layout as L
from scanimate.synth import motions as M
from scanimate.synth.cloth.simulate import ClothParams, default_cache_dir
from scanimate.synth.cloth.templates import split_garments
from scanimate.synth.clothed import ClothedBody, build_clothed
from scanimate.synth.deform import deform_model, local_transforms
from scanimate.synth.frames import FrameContext, FrameJob, bootstrapping, frame_rng, run_frames
from scanimate.synth.scanner import ScannerConfig, dense_topology
from scanimate.utils.io import check_output_dir


@dataclass(frozen=True)
class Preset:
    """A named subject recipe. Frame counts are per motion."""

    name: str
    body: str
    garments: tuple[str, ...]
    train: tuple[tuple[str, int], ...]
    extrap: tuple[tuple[str, int], ...]
    cell_mm: float
    subdivisions: int = 1
    workers: int = 2
    interp_every: int = 5


PRESETS: dict[str, Preset] = {
    "default": Preset("default", "anny24", ("tshirt", "trousers"),
                      (("walk", 25), ("squat", 25), ("arms", 25)),
                      (("twist", 12), ("kick", 12)), cell_mm=5.0),
    "tiny": Preset("tiny", "anny24-small", ("longsleeve", "shorts"),
                   (("walk", 5), ("arms", 5)), (("kick", 3),), cell_mm=10.0, workers=1),
}
# wide-stance moves in both splits (issue 29): cloth hanging between parted legs
LOOSE_TRAIN = (("walk", 16), ("jacks", 12), ("bend", 12), ("sidestep", 12), ("wide_squat", 10))
LOOSE_EXTRAP = (("kick", 12), ("turn", 10),  # kicks and fast turns: where cloth lags most
                ("lunge", 12), ("dance", 12))
for _name, _garments in (("loose", ("tshirt", "dress")),
                         ("loose-skirt", ("tshirt", "cloth_skirt")),
                         ("loose-trousers", ("tshirt", "wide_trousers"))):
    # Blender-simulated garments (needs the optional bpy, see scanimate.synth.cloth)
    PRESETS[_name] = Preset(_name, "anny24", _garments, LOOSE_TRAIN, LOOSE_EXTRAP, cell_mm=5.0)


@dataclass(frozen=True)
class SynthConfig:
    """Everything that defines a synthetic subject (a preset plus overrides)."""

    preset: str
    seed: int
    body: str
    garments: tuple[str, ...]
    train: tuple[tuple[str, int], ...]
    extrap: tuple[tuple[str, int], ...]
    units: str = "m"
    pose_noise: float = 0.0
    subdivisions: int = 1
    interp_every: int = 5
    workers: int = 2
    scanner: ScannerConfig = field(default_factory=ScannerConfig)
    cloth: ClothParams = field(default_factory=ClothParams)

    @property
    def scale(self) -> float:
        """Factor from metres to the written units."""
        return 1000.0 if self.units == "mm" else 1.0


def make_config(
    preset: str = "default",
    seed: int = 0,
    garments: str | list[str] | None = None,
    motions: str | list | None = None,
    extrap_motions: str | list | None = None,
    units: str = "m",
    noise_mm: float | None = None,
    pose_noise: float = 0.0,
    cell_mm: float | None = None,
    workers: int | None = None,
    cloth_lead_in: float | None = None,
) -> SynthConfig:
    """Resolve a preset and overrides into a :class:`SynthConfig`.

    Args:
        garments: "tshirt,trousers" or a list; motions / extrap_motions: "walk,squat:30,..."
            (frame counts default to the preset's first training / extrapolation count).
        noise_mm: scanner position noise (standard deviation, millimetres).
        pose_noise: standard deviation (radians) added to the written body-fit pose.
        cloth_lead_in: periods of each looping motion simulated before its first frame
            (:class:`~scanimate.synth.cloth.simulate.ClothParams`; None: its default, 0).

    Raises:
        ConfigError: unknown preset or units, bad numbers, repeated sequence names.
    """
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose from {', '.join(PRESETS)}")
    p = PRESETS[preset]
    if units not in ("m", "mm"):
        raise ConfigError(f"units must be 'm' or 'mm', got {units!r}")
    if pose_noise < 0 or (noise_mm is not None and noise_mm < 0):
        raise ConfigError("noise levels must be >= 0")
    if cell_mm is not None and not cell_mm > 0:
        raise ConfigError("the remeshing cell must be > 0 mm")
    lead_in = ClothParams.lead_in if cloth_lead_in is None else float(cloth_lead_in)
    if not (np.isfinite(lead_in) and lead_in >= 0):
        raise ConfigError(f"the cloth lead-in must be >= 0 periods, got {lead_in}")
    names = p.garments if garments is None else garments
    names = tuple(n.strip() for n in (names.split(",") if isinstance(names, str) else names)
                  if n.strip())
    split_garments(names)  # one simulated garment at most, and no formula bottom with it
    train = p.train if motions is None else tuple(M.parse_motion_list(motions, p.train[0][1]))
    extrap = p.extrap if extrap_motions is None else tuple(
        M.parse_motion_list(extrap_motions, p.extrap[0][1]))
    seqs = [n for n, _ in train + extrap]
    if not train:
        raise ConfigError("at least one training motion is needed")
    if len(set(seqs)) != len(seqs):
        raise ConfigError(f"each motion may appear once, got {', '.join(seqs)}")
    scanner = ScannerConfig(cell=(cell_mm or p.cell_mm) / 1000.0)
    if noise_mm is not None:
        scanner = replace(scanner, noise=noise_mm / 1000.0)
    return SynthConfig(
        preset=preset, seed=int(seed), body=p.body, garments=names, train=train, extrap=extrap,
        units=units, pose_noise=float(pose_noise), subdivisions=p.subdivisions,
        interp_every=p.interp_every, workers=p.workers if workers is None else int(workers),
        scanner=scanner, cloth=ClothParams(lead_in=lead_in),
    )


def draw_betas(seed: int, num_betas: int, std: np.ndarray | None = None) -> np.ndarray:
    """(K,) shape coefficients ~ N(0, std^2) clipped to +-2 std, from the subject seed."""
    std = np.ones(num_betas) if std is None else np.asarray(std, dtype=np.float64)
    return np.clip(np.random.default_rng([seed, 0xBE7A5]).normal(size=num_betas), -2, 2) * std


def load_clips(cfg: SynthConfig, body, clothed: ClothedBody) -> list[tuple[M.MotionClip, str]]:
    """Sample every motion; procedural ones are put on the floor (and travel as their feet
    step, :func:`scanimate.synth.motions.plant`). Returns (clip, role)."""
    floor = float(clothed.rest_vertices[:, 1].min())
    out = []
    for role, items in (("train", cfg.train), ("extrap", cfg.extrap)):
        for name, count in items:
            if M.is_procedural(name):
                clip = M.procedural_clip(name, count, floor)
                joints = M.posed_joints(clip.poses, clothed.rest_joints)
                clip.trans = M.ground(clip.poses, clip.trans, joints, clothed.rest_joints)
                clip.trans = M.plant(name, clip.trans, clothed.rest_joints)
            else:
                clip = M.file_clip(name, count, body, name=_seq_name(name))
            out.append((clip, role))
    return out


def _seq_name(token: str) -> str:
    stem = Path(token).stem if Path(token).suffix else token
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in stem).strip("-_") or "motion"


def frame_jobs(cfg: SynthConfig, clips, clothed: ClothedBody) -> list[FrameJob]:
    """One :class:`FrameJob` per sampled frame, in sequence order."""
    jobs = []
    for clip, _ in clips:
        transforms = local_transforms(clip.poses, clothed.rest_joints, clothed.canonical_pose)
        for i in range(len(clip.poses)):
            fit = clip.poses[i].copy()
            if cfg.pose_noise > 0:
                fit = fit + frame_rng(cfg.seed, clip.name, i, 1).normal(0, cfg.pose_noise, 72)
            jobs.append(FrameJob(L.frame_id(clip.name, i), clip.name, i, clip.poses[i],
                                 clip.trans[i], fit, transforms[i], cfg.seed))
    return jobs


def subject_metadata(cfg: SynthConfig, subject: SubjectDir, betas, clothed, clips, split,
                     stats, garment=None) -> SubjectMeta:
    """The contents of ``subject.json`` of ``subject`` (``garment``: the simulated garment, if
    any)."""
    motions = {
        clip.name: {"frames": int(len(clip.poses)), "source": clip.source, "role": role,
                    "fps": round(float(clip.fps), 6), "source_frames": clip.frames.tolist()}
        for clip, role in clips
    }
    gt = {"vertices": clothed.num_vertices, "faces": int(len(clothed.faces))} | {
        key: subject.relative(path) for key, path in (
            ("canonical", subject.gt_canonical_path), ("rest", subject.gt_rest_path),
            ("weights", subject.gt_weights_path), ("poses", subject.gt_poses_path))}
    extra = {
        "preset": cfg.preset,
        "garments": list(cfg.garments),
        "seed": cfg.seed,
        "noise": {"position_mm": cfg.scanner.noise * 1000.0, "color": cfg.scanner.color_noise,
                  "color_gain": cfg.scanner.gain_noise, "pose_rad": cfg.pose_noise},
        "scanner": {k: (list(v) if isinstance(v, tuple) else v)
                    for k, v in asdict(cfg.scanner).items()} | {"units": "m"},
        "scans": {"vertices": L.summarise([s["vertices"] for s in stats]),
                  "faces": L.summarise([s["faces"] for s in stats]),
                  "holes": L.summarise([s["holes"] for s in stats])},
    }
    if garment is not None:
        for clip, _ in clips:  # the clip played in a loop before its first frame
            lead = garment.stats["sequences"][clip.name].get("lead_in_frames", 0)
            if lead:
                motions[clip.name]["lead_in"] = int(lead)
        gt |= {
            "vertices": clothed.num_vertices + len(garment.rest), "faces": int(
                len(clothed.faces) + len(garment.faces)),
            "canonical": None, "weights": None, "skinning_weights": False,
            "note": "the simulated garment moves on its own: there are no ground-truth skinning "
                    "weights and no canonical mesh; each gt/<id>.npz is the clothed body "
                    f"({clothed.num_vertices} vertices) followed by the garment"}
        extra["cloth"] = garment.stats
    return SubjectMeta(
        name=subject.name, body_model=cfg.body, betas=[float(b) for b in betas], units=cfg.units,
        fps=motions[clips[0][0].name]["fps"], split=split,
        canonical_pose={"name": "vitruvian", "hip_degrees": VITRUVIAN_HIP_DEGREES},
        motions=motions, gt=gt, scanimate_version=__version__, extra=extra)


def synthesize_subject(
    out_dir: str | Path,
    preset: str = "default",
    seed: int = 0,
    garments: str | list[str] | None = None,
    motions: str | list | None = None,
    extrap_motions: str | list | None = None,
    units: str = "m",
    noise_mm: float | None = None,
    pose_noise: float = 0.0,
    preview: bool = False,
    force: bool = False,
    workers: int | None = None,
    progress: bool = False,
    config: SynthConfig | None = None,
    cloth_cache: str | Path | None = None,
) -> Path:
    """Make one synthetic scanned subject with exact ground truth; returns ``out_dir``.

    Arguments as :func:`make_config` (or a ready ``config``); ``preview`` also writes
    ``preview.png``; ``force`` allows a non-empty ``out_dir`` (replaced as a whole).
    A simulated garment (:data:`scanimate.synth.cloth.templates.CLOTH_GARMENTS`) is solved by
    Blender in a separate process, once per motion, cached under ``cloth_cache`` (default
    :func:`~scanimate.synth.cloth.simulate.default_cache_dir`).

    Raises:
        InputError: ``out_dir`` not empty without ``force``; bad motion files.
        ConfigError: bad options.
    """
    if bootstrapping():
        raise RuntimeError("synthesize_subject() ran while a worker process was starting: "
                           "guard the calling script with `if __name__ == '__main__':`")
    cfg = config or make_config(preset, seed, garments, motions, extrap_motions, units,
                                noise_mm, pose_noise, workers=workers)
    out = Path(out_dir)
    check_output_dir(out, force)  # refuse before any work; clear only once inputs are good
    body = load_body_model(cfg.body)
    betas = draw_betas(cfg.seed, body.num_betas, body.betas_std)
    formula, cloth_name = split_garments(cfg.garments)
    clothed = build_clothed(body, betas, formula, cfg.seed, cfg.subdivisions)
    clips = load_clips(cfg, body, clothed)
    jobs = frame_jobs(cfg, clips, clothed)
    faces, colors, garment = clothed.faces, clothed.colors, None
    if cloth_name is not None:
        from scanimate.synth.cloth.dressing import simulate_garment

        cache = default_cache_dir() if cloth_cache is None else Path(cloth_cache)
        garment = simulate_garment(cloth_name, body, clothed, clips, cfg.seed, cfg.cloth, cache,
                                   log=_progress_log if progress else None)
        for job in jobs:
            job.cloth = garment.positions[job.seq][job.index]
        faces = np.concatenate([faces, garment.faces + clothed.num_vertices])
        colors = np.concatenate([colors, garment.colors])
    dense_faces, dense_matrix = dense_topology(faces, len(colors), clothed.edge_length,
                                               cfg.scanner)
    with SubjectDir.create(out, force) as subject:  # written whole, or not at all
        ctx = FrameContext(deform_model(clothed), clothed.canonical_vertices, faces, colors,
                           dense_faces, dense_matrix, clothed.rest_joints[0], betas,
                           cfg.scanner, subject.root, cfg.scale)
        write_static(subject, cfg, body, betas, clothed, jobs, garment)
        stats = run_frames(ctx, jobs, cfg.workers, progress)
        split = L.split_ids([(c.name, len(c.poses)) for c, r in clips if r == "train"],
                            [(c.name, len(c.poses)) for c, r in clips if r == "extrap"],
                            cfg.interp_every)
        subject.write_meta(subject_metadata(cfg, subject, betas, clothed, clips, split, stats,
                                            garment))
        if preview:
            L.write_preview(subject.root, [j.id for j in jobs],
                            clothed if garment is None else None)
    return out


def _progress_log(line: str) -> None:
    import sys

    sys.stderr.write(line + "\n")
    sys.stderr.flush()


def write_static(subject: SubjectDir, cfg: SynthConfig, body, betas, clothed: ClothedBody,
                 jobs, garment=None) -> None:
    """minimal_body.ply, gt/rest.ply, gt/topology.npz, gt/canonical.ply, gt/weights.npy,
    gt/poses.npz; with a simulated ``garment`` gt/rest.ply and gt/topology.npz hold it too
    (its rest template) and there is no canonical mesh or weights file (free cloth has no
    skinning weights)."""
    from scanimate.utils.io import atomic_save_npz

    v_shaped, _ = body.shape(np.asarray(betas), dtype=torch.float64)
    s = cfg.scale
    L.write_mesh_scaled(subject.minimal_body_path, v_shaped[0].numpy(), body.faces, None, s)
    if garment is not None:
        rest = (np.concatenate([clothed.rest_vertices, garment.rest]),
                np.concatenate([clothed.faces, garment.faces + clothed.num_vertices]),
                np.concatenate([clothed.colors, garment.colors]))
    else:
        rest = (clothed.rest_vertices, clothed.faces, clothed.colors)
    subject.gt_dir.mkdir(parents=True, exist_ok=True)
    L.write_mesh_scaled(subject.gt_rest_path, *rest, s)
    L.write_mesh_scaled(subject.gt_topology_path, *rest, s)  # every frame's faces, colours
    if garment is None:
        L.write_mesh_scaled(subject.gt_canonical_path, clothed.canonical_vertices,
                            clothed.faces, clothed.colors, s)
        L.save_npy(subject.gt_weights_path, clothed.weights.astype(np.float32))
    atomic_save_npz(subject.gt_poses_path, ids=np.array([j.id for j in jobs]),
                    pose=np.stack([j.pose for j in jobs]),
                    transl=np.stack([j.transl for j in jobs]) * s)
