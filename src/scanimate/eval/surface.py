"""Surface figures of an animated avatar on held-out frames (METHOD.md section 7), with baselines.

For every frame of a split (``interp``: held-out frames of motions seen in training, ``extrap``:
motions never seen) the avatar is posed with the frame's body fit and compared with the
reference surface: the clean GT posed mesh where the subject has one (``gt/<id>.ply``),
otherwise the held-out raw scan. Figures (all from :func:`scanimate.eval.metrics.surface_report`,
reference samples seeded so every method is scored on the same points):

* ``s2m_mm``: D_s2m, mean distance (mm) from points sampled on the reference to the prediction;
* ``normal``: D_n, mean ``1 - cos`` between the reference normal and the predicted face normal
  at the closest point;
* ``chamfer_mm``: two-way point-to-surface Chamfer distance (mm).

Baselines, scored by the same code on the same frames:

* ``naked_body``: the fitted body posed with the frame's pose, translation and shape;
* ``rigged_scan``: one training scan canonicalised with nearest-body weights (kept triangles
  only) and reposed by LBS with those weights, what an auto-rigging tool would give;
* ``global_encoding``: another trained run, meant to be one with
  ``geometry.pose_encoding=global`` (the paper's ablation), passed in as an Avatar.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from scanimate.errors import ConfigError, InputError

log = logging.getLogger(__name__)

METRICS = ("s2m_mm", "normal", "chamfer_mm")
METRIC_LABELS = {"s2m_mm": "D_s2m (mm)", "normal": "D_n", "chamfer_mm": "Chamfer (mm)"}
BASELINES = ("naked_body", "rigged_scan")
METHOD_LABELS = {
    "ours": "ours",
    "global_encoding": "global pose encoding",
    "rigged_scan": "rigged scan",
    "naked_body": "naked body",
}
METHOD_ORDER = ("ours", "global_encoding", "rigged_scan", "naked_body")


@dataclass
class TriMesh:
    """A triangle mesh in world space: vertices (V, 3) float64 metres, faces (F, 3) int64."""

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None = None  # (V, 3) in [0, 1], for pictures only
    canonical: np.ndarray | None = None  # (V, 3) an avatar mesh's canonical vertices


def reference_mesh(frame, units: str = "m") -> tuple[TriMesh, str]:
    """The reference surface of a dataset frame and its kind: the GT posed mesh ("gt") when the
    frame has one, else the raw scan ("scan"). A GT mesh is converted to metres like the scans
    are: ``units`` is the subject's scan unit as the loader resolved it
    (:attr:`~scanimate.data.dataset.SubjectDataset.units`); a metre subject's GT mesh with a
    bounding-box diagonal over 20 is read as millimetres."""
    from scanimate.data.dataset import MM_DIAGONAL, check_scan
    from scanimate.data.meshio import read_mesh
    from scanimate.data.units import UNITS

    if frame.gt_path is not None:
        gt = read_mesh(frame.gt_path)
        check_scan(gt, frame.gt_path)
        scale = UNITS.get(units, 1.0)
        if scale == 1.0 and gt.diagonal() > MM_DIAGONAL:
            scale = 1e-3
        if scale != 1.0:
            gt = gt.scaled(scale)
        return TriMesh(gt.vertices, gt.faces, gt.colors), "gt"
    return TriMesh(frame.scan.vertices, frame.scan.faces, frame.scan.colors), "scan"


def frame_metrics(reference: TriMesh, prediction: TriMesh, num_points: int = 20000,
                  seed: int = 0) -> dict[str, float]:
    """D_s2m (mm), D_n and Chamfer (mm) of one prediction against one reference."""
    from scanimate.eval.metrics import surface_report

    if len(prediction.faces) == 0:
        raise InputError("a predicted mesh has no triangles")
    rep = surface_report(reference.vertices, reference.faces, prediction.vertices,
                         prediction.faces, n=num_points, seed=seed)
    return {"s2m_mm": rep.s2m_mm, "normal": rep.normal_error, "chamfer_mm": rep.chamfer_mm}


def _betas(frame, default: np.ndarray | None = None) -> np.ndarray | None:
    if len(frame.betas):
        return np.asarray(frame.betas, dtype=np.float32)
    return default if default is not None and default.size else None


def naked_body_mesh(body, frame, default_betas: np.ndarray | None = None) -> TriMesh:
    """The body model posed with the frame's fit (pose (72,), transl (3,), betas), world space."""
    out = body.forward(torch.as_tensor(frame.pose, dtype=torch.float32)[None],
                       _betas(frame, default_betas),
                       torch.as_tensor(frame.transl, dtype=torch.float32)[None])
    return TriMesh(out.vertices[0].double().numpy(), np.asarray(body.faces, dtype=np.int64))


class RiggedScan:
    """The auto-rigging baseline: one scan with nearest-body skinning weights.

    The scan is taken to posed space, canonicalised by inverse LBS with the weights of the
    nearest posed body vertex (:func:`~scanimate.models.canonicalize.nearest_body_weights_fn`),
    its distorted triangles dropped, and reposed to any target pose by LBS with the same
    weights (bone transforms canonical -> target, root rotation removed, then the root rotation
    and translation re-applied).

    Args:
        body: the subject's :class:`~scanimate.body.BodyModel`.
        frame: the dataset frame of the scan to rig.
        canonical_pose: (72,) canonical pose to rig in (the avatar's, so both baselines and
            the avatar share one canonical space; the rigged scan's poses do not depend on it).
        stretch, shrink: distortion limits of its canonicalisation (the avatar run's).
    """

    def __init__(self, body, frame, canonical_pose: np.ndarray, stretch: float = 4.0,
                 shrink: float = 0.1):
        from scanimate.models.canonicalize import canonicalize_scan, nearest_body_weights_fn
        from scanimate.models.posed_scan import prepare_scans

        self.body = body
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

    @torch.no_grad()
    def pose(self, pose: np.ndarray, transl: np.ndarray, betas: np.ndarray | None = None
             ) -> TriMesh:
        """The rigged scan in a pose (72,) axis-angle, transl (3,) metres -> world-space mesh."""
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


def avatar_mesh(avatar, frame, resolution: int = 128, cache: dict | None = None) -> TriMesh:
    """The avatar posed with a frame's fit, world space (marching cubes at ``resolution``),
    with its colours when it has a texture field. ``cache``: meshes by frame id of this avatar
    at this resolution, read where present and filled otherwise (one pose per frame for the
    surface figures, the colours and the video)."""
    if cache is not None and frame.id in cache:
        return cache[frame.id]
    posed = avatar.pose_mesh(frame.pose, frame.transl, resolution=resolution)
    mesh = TriMesh(posed.vertices, posed.faces, posed.colors, posed.canonical_vertices)
    if cache is not None:
        cache[frame.id] = mesh
    return mesh


def rig_frame_of(subject_dir: str | Path, frame_id: str | None = None):
    """The frame to rig: ``frame_id`` (any frame of the subject) or the first training frame."""
    from scanimate.data.dataset import SubjectDataset

    if frame_id is None:
        return SubjectDataset(subject_dir, split="train")[0]
    ds = SubjectDataset(subject_dir)
    if frame_id not in ds.ids:
        raise ConfigError(f"rig frame {frame_id!r} is not a frame of {subject_dir}")
    return ds[frame_id]


def evaluate_split(
    avatar,
    subject_dir: str | Path,
    split: str,
    resolution: int = 128,
    num_points: int = 20000,
    seed: int = 0,
    baselines: Sequence[str] = BASELINES,
    global_avatar=None,
    rig_frame: str | None = None,
    max_frames: int | None = None,
    picture: str | Path | None = None,
    picture_frames: int = 3,
    ours_meshes: dict | None = None,
) -> dict:
    """Figures of the avatar and the baselines on every frame of one split.

    Args:
        avatar: :class:`~scanimate.animate.avatar.Avatar` of the run to score ("ours").
        subject_dir: the subject directory holding the split.
        split: "interp", "extrap" (or any split of subject.json).
        resolution: the avatars' marching cubes use about resolution^3 cubic cells.
        num_points: points sampled on each mesh.
        seed: sampling seed (the same reference points for every method).
        baselines: any of "naked_body", "rigged_scan".
        global_avatar: an Avatar of a run trained with ``geometry.pose_encoding=global``, or None.
        rig_frame: id of the scan the rigged-scan baseline uses (default: first train frame).
        max_frames: keep at most this many frames, spread over the split.
        picture: write :func:`error_picture` of ``picture_frames`` frames of "ours" here.
        ours_meshes: the ``cache`` of :func:`avatar_mesh` for "ours" (read and filled), for
            :func:`scanimate.eval.color.color_errors` and the split video to reuse.

    Returns:
        JSON-able ``{"split", "frames": [ids], "reference": "gt"|"scan"|"mixed",
        "frame_references": {id: kind}, "methods": {name: {"s2m_mm", "normal", "chamfer_mm"
        (means over frames), "per_frame": {id: {...}}}}, ...}``.
    """
    from scanimate.data.dataset import SubjectDataset, select_frames

    unknown = [b for b in baselines if b not in BASELINES]
    if unknown:
        raise ConfigError(f"unknown baseline(s) {', '.join(unknown)}; choose from "
                          f"{', '.join(BASELINES)}")
    if num_points < 1 or resolution < 8:
        raise ConfigError("num_points must be >= 1 and resolution >= 8")
    ds = SubjectDataset(subject_dir, split=split)
    ids = select_frames(ds.ids, max_frames)
    body, betas = avatar.subject.body, avatar.subject.betas
    predictors: dict[str, Callable[[object], TriMesh]] = {
        "ours": lambda f: avatar_mesh(avatar, f, resolution, ours_meshes)}
    extra: dict = {}
    if global_avatar is not None:
        encoding = global_avatar.cfg.geometry.pose_encoding
        if encoding != "global":
            warnings.warn(f"the baseline run uses the {encoding!r} pose encoding, not 'global'",
                          stacklevel=2)
        extra["global_encoding_run"] = {"pose_encoding": encoding}
        predictors["global_encoding"] = lambda f: avatar_mesh(global_avatar, f, resolution)
    if "rigged_scan" in baselines:
        skin_cfg = avatar.cfg.skinning
        rig = RiggedScan(body, rig_frame_of(subject_dir, rig_frame), avatar.space.pose,
                         skin_cfg.distortion_stretch, skin_cfg.distortion_shrink)
        extra["rigged_scan"] = {"frame": rig.frame_id,
                                "kept_area_fraction": rig.kept_area_fraction}
        predictors["rigged_scan"] = lambda f: rig.pose(f.pose, f.transl, _betas(f, betas))
    if "naked_body" in baselines:
        predictors["naked_body"] = lambda f: naked_body_mesh(body, f, betas)

    per_frame: dict[str, dict[str, dict[str, float]]] = {name: {} for name in predictors}
    references: dict[str, str] = {}
    picture_ids = set(select_frames(ids, picture_frames)) if picture else set()
    rows: list[PictureRow] = []
    for fid in ids:
        frame = ds[fid]
        reference, references[fid] = reference_mesh(frame, ds.units)
        for name, predict in predictors.items():
            prediction = predict(frame)
            per_frame[name][fid] = frame_metrics(reference, prediction, num_points, seed)
            if name == "ours" and fid in picture_ids:
                rows.append(PictureRow(fid, reference, prediction))
        log.info("%s %s: %s", split, fid, "  ".join(
            f"{name} {per_frame[name][fid]['s2m_mm']:.2f} mm" for name in predictors))
    kinds = set(references.values())
    methods = {name: {**{m: float(np.mean([v[m] for v in frames.values()])) for m in METRICS},
                      "per_frame": frames}
               for name, frames in per_frame.items()}
    result = {"split": split, "frames": ids,
              "reference": kinds.pop() if len(kinds) == 1 else "mixed",
              "frame_references": references, "methods": methods,
              "resolution": resolution, "num_points": num_points, "seed": seed, **extra}
    if picture:
        error_picture(picture, rows, title=split)
        result["picture"] = str(picture)
    return result


def _fmt(value: float | None, metric: str) -> str:
    if value is None:
        return "-"
    return f"{value:.4f}" if metric == "normal" else f"{value:.2f}"


def format_report(results_by_split: dict[str, dict]) -> str:
    """A markdown table: one row per method (ours first), per split its D_s2m, D_n and Chamfer
    side by side; a line per split says how many frames and which reference were used."""
    splits = list(results_by_split)
    names = {n for res in results_by_split.values() for n in res["methods"]}
    order = [n for n in METHOD_ORDER if n in names] + sorted(names - set(METHOD_ORDER))
    header = ["method"] + [f"{s} {METRIC_LABELS[m]}" for s in splits for m in METRICS]
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
    for name in order:
        cells = [METHOD_LABELS.get(name, name)]
        for s in splits:
            figures = results_by_split[s]["methods"].get(name)
            cells += [_fmt(None if figures is None else figures[m], m) for m in METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    for s in splits:
        res = results_by_split[s]
        lines.append(f"{s}: {len(res['frames'])} frame(s), reference: {res['reference']}")
    return "\n".join(lines)


# --- pictures ---------------------------------------------------------------------------

@dataclass
class PictureRow:
    """One frame of an error picture: its id, reference and predicted meshes (world space)."""

    frame_id: str
    reference: TriMesh
    prediction: TriMesh


def error_picture(path: str | Path, rows: Sequence[PictureRow], max_error_mm: float = 20.0,
                  size: tuple[int, int] = (200, 280), title: str = "") -> Path:
    """PNG with one row per frame: reference | prediction | prediction coloured by the distance
    of each vertex to the reference (blue 0 mm .. red >= ``max_error_mm``).

    Args:
        path: the PNG to write.
        rows: the frames to show.
        max_error_mm: top of the colour scale, millimetres.
        size: (width, height) of one tile, pixels.
        title: prefix of the labels (e.g. the split).
    """
    from scanimate.eval.metrics import MM_PER_M, closest_points
    from scanimate.render.colormap import HEAT, colormap
    from scanimate.render.raster import contact_sheet, render, write_png

    if not rows:
        raise InputError("no frame to draw")
    tiles, labels = [], []
    grey = np.array([0.75, 0.75, 0.78])
    prefix = f"{title}: " if title else ""
    for row in rows:
        ref, pred = row.reference, row.prediction
        both = np.concatenate([ref.vertices, pred.vertices])
        bounds = np.stack([both.min(0), both.max(0)])
        dist_mm = closest_points(pred.vertices, ref.vertices, ref.faces)[0] * MM_PER_M
        ref_colors = ref.colors if ref.colors is not None else np.tile(grey, (len(ref.vertices),
                                                                              1))
        pred_colors = pred.colors if pred.colors is not None else np.tile(
            grey, (len(pred.vertices), 1))
        tiles += [render(ref.vertices, ref.faces, ref_colors, size, 0.0, bounds),
                  render(pred.vertices, pred.faces, pred_colors, size, 0.0, bounds),
                  render(pred.vertices, pred.faces, colormap(dist_mm, max_error_mm, stops=HEAT),
                         size, 0.0, bounds)]
        labels += [f"{prefix}{row.frame_id} reference", "prediction",
                   f"to reference: mean {dist_mm.mean():.1f} mm (red >= {max_error_mm:g})"]
    path = Path(path)
    write_png(path, contact_sheet(tiles, labels, columns=3))
    return path
