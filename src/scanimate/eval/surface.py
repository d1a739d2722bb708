"""Surface figures of an animated avatar on held-out frames (docs/method.md#evaluation), with
baselines.

For every frame of a split (``interp``: held-out frames of motions seen in training, ``extrap``:
motions never seen) the avatar is posed and compared with the reference surface: the clean GT
posed mesh where the subject has one (``gt/<id>.ply``),
otherwise the held-out raw scan. Figures (all from :func:`scanimate.eval.metrics.surface_report`,
reference samples seeded so every method is scored on the same points):

* ``s2m_mm``: D_s2m, mean distance (mm) from points sampled on the reference to the prediction;
* ``normal``: D_n, mean ``1 - cos`` between the reference normal and the predicted face normal
  at the closest point;
* ``chamfer_mm``: two-way point-to-surface Chamfer distance (mm);
* ``between_legs``: the share of the reference surface in the region between the thighs within
  10 mm of the prediction (:mod:`scanimate.eval.between_legs`, on the same reference points),
  the region placed by the body posed in the pose the method is scored in; None where the
  reference has no cloth there (a split's figure is the mean over the frames that have some,
  ``between_legs_frames`` of them).

Baselines, scored by the same code on the same frames, one module each in
:mod:`scanimate.eval.baselines` (the scorer builds those of its registry that it is asked for):

* ``naked_body``: the fitted body posed with the frame's pose, translation and shape;
* ``rigged_scan``: one training scan canonicalised with nearest-body weights (kept triangles
  only) and reposed by LBS with those weights, what an auto-rigging tool would give;

and ``global_encoding``: another trained run, meant to be one with
``geometry.pose_encoding=global`` (the paper's ablation), passed in as an Avatar.

Poses (docs/method.md#per-method-poses): in the *per-method* table each method is scored in the
frame's pose refined against the frame's scan for its own surface
(:class:`scanimate.fit.surface_refine.SurfaceRefiner`: the avatars with their skinned canonical
surface, the rigged scan with its own skinned scan, the naked body in the fit, which is that
body fitted to the scan); in the *shared* table every method is scored in the frame's fit. A
fit's error then costs each method alike in the shared table, and no method in the per-method
one is scored in poses tuned to another's surface.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanimate.config import RefitConfig
from scanimate.errors import ConfigError, InputError
from scanimate.eval.baselines import REGISTRY, BaselineInputs, TriMesh
from scanimate.eval.baselines.base import frame_betas
from scanimate.eval.between_legs import (
    CM2_PER_M2,
    MIN_AREA,
    MIN_POINTS,
    THRESHOLD,
    BetweenLegsRegion,
    between_legs,
    sample_reference,
)
from scanimate.fit.surface_refine import RefineResult

log = logging.getLogger(__name__)

METRICS = ("s2m_mm", "normal", "chamfer_mm")
METRIC_LABELS = {"s2m_mm": "D_s2m (mm)", "normal": "D_n", "chamfer_mm": "Chamfer (mm)"}
BETWEEN_LEGS = "between_legs"
"""The key of the between-the-legs share in a frame's and a method's figures (None: no cloth
there); ``between_legs_cm2`` and ``between_legs_points`` (per frame) give the region's
reference area and samples, ``between_legs_frames`` (per method) the frames with a share."""
BETWEEN_LEGS_LABEL = "between legs"
BETWEEN_LEGS_NOTE = (
    f"between legs: share of the reference surface between the thighs (below the crotch, "
    f"above the knees, more than {100 * BetweenLegsRegion().skin_margin:g} cm off the posed "
    f"body) within {1000 * THRESHOLD:g} mm of the prediction, the mean over the frames with "
    f"cloth there; - where no frame has any (scanimate.eval.between_legs)")
"""The line under the tables that says what their between-the-legs column is."""
BASELINES = tuple(REGISTRY)
"""The registered baselines' names, in the order they are built and listed."""
METHOD_LABELS = {
    "ours": "ours",
    "global_encoding": "global pose encoding",
    **{name: baseline.label for name, baseline in REGISTRY.items()},
}
METHOD_ORDER = ("ours", "global_encoding", *BASELINES)


def reference_mesh(frame, units: str = "m") -> tuple[TriMesh, str]:
    """The reference surface of a dataset frame and its kind: the GT posed mesh ("gt") when the
    frame has one, else the raw scan ("scan"). A GT mesh is converted to metres like the scans
    are: ``units`` is the subject's scan unit as the loader resolved it
    (:attr:`~scanimate.data.dataset.SubjectDataset.units`), and the GT mesh goes through the
    same :func:`~scanimate.data.units.to_metres` (a metre subject's GT mesh with a bounding-box
    diagonal over :data:`~scanimate.data.units.MM_DIAGONAL` has its unit detected)."""
    from scanimate.data.dataset import check_scan
    from scanimate.data.meshio import read_mesh
    from scanimate.data.units import to_metres

    if frame.gt_path is not None:
        gt = read_mesh(frame.gt_path)
        check_scan(gt, frame.gt_path)
        gt, _ = to_metres(gt, units)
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


class PosedBodies:
    """The subject's body posed for the between-the-legs region, each pose of a frame once
    (the poses of the last frame asked for are kept).

    Args:
        body: the subject's :class:`~scanimate.body.BodyModel`.
        default_betas: (K,) shape for frames whose fit has none (the subject's), or None.
    """

    def __init__(self, body, default_betas: np.ndarray | None = None):
        self.body = body
        self.default_betas = default_betas
        self._posed: dict[tuple, tuple[np.ndarray, TriMesh]] = {}

    def __call__(self, frame, pose: np.ndarray, transl: np.ndarray
                 ) -> tuple[np.ndarray, TriMesh]:
        """(J, 3) posed joints (metres) and the posed body surface (world space) of ``frame``'s
        shape in ``pose`` (72,) radians at ``transl`` (3,) metres."""
        import torch

        key = (frame.id, np.asarray(pose, dtype=np.float64).tobytes(),
               np.asarray(transl, dtype=np.float64).tobytes())
        if any(k[0] != frame.id for k in self._posed):
            self._posed.clear()
        if key not in self._posed:
            with torch.no_grad():
                out = self.body.forward(torch.as_tensor(pose, dtype=torch.float32)[None],
                                        frame_betas(frame, self.default_betas),
                                        torch.as_tensor(transl, dtype=torch.float32)[None])
            self._posed[key] = (out.joints[0].double().numpy(), TriMesh(
                out.vertices[0].double().numpy(), np.asarray(self.body.faces, dtype=np.int64)))
        return self._posed[key]


def between_legs_figures(reference: tuple[np.ndarray, float], prediction: TriMesh,
                         joints: np.ndarray, body: TriMesh | None = None) -> dict:
    """A frame's between-the-legs figures (:func:`scanimate.eval.between_legs.between_legs`,
    default settings) of one prediction in the pose it is scored in.

    Args:
        reference: the reference's samples (N, 3) metres and its area (m^2), as
            :func:`~scanimate.eval.between_legs.sample_reference` gives them.
        prediction: the predicted mesh, world space.
        joints: (J, 3) the body's joints posed in the pose the prediction is scored in.
        body: the body's surface in that pose, or None.

    Returns:
        ``{"between_legs": share or None, "between_legs_cm2", "between_legs_points"}``.
    """
    points, area = reference
    return between_legs(points, area, joints, prediction.vertices, prediction.faces,
                        None if body is None else body.vertices,
                        None if body is None else body.faces).to_json()


def avatar_mesh(avatar, frame, resolution: int = 128, cache: dict | None = None,
                pose: np.ndarray | None = None, transl: np.ndarray | None = None,
                subject_dir: str | Path | None = None) -> TriMesh:
    """The avatar posed with a frame's fit (or with ``pose`` (72,) radians and ``transl`` (3,)
    metres when given), world space (marching cubes at ``resolution``), with its colours when
    it has a texture field. ``cache``: meshes by frame id of this avatar at this resolution
    and in these poses, read where present and filled otherwise (one pose per frame for the
    surface figures, the colours and the video). A surface that sees the recent motion gets
    the frame's, from the fits of ``subject_dir`` (default: the run's subject;
    :meth:`~scanimate.animate.avatar.Avatar.frame_motion`)."""
    if cache is not None and frame.id in cache:
        return cache[frame.id]
    posed = avatar.pose_mesh(frame.pose if pose is None else pose,
                             frame.transl if transl is None else transl, resolution=resolution,
                             motion=avatar.frame_motion(frame, subject_dir))
    mesh = TriMesh(posed.vertices, posed.faces, posed.colors, posed.canonical_vertices)
    if cache is not None:
        cache[frame.id] = mesh
    return mesh


POSE_CHOICES = ("per-method", "shared", "both")
"""What ``evaluate_split(poses=...)`` scores: each method in poses refined for its own surface,
every method in the frames' fits, or both tables."""
PER_METHOD = "per_method"
SHARED = "shared"
TABLE_TITLES = {
    PER_METHOD: "Per-method poses (the headline): each method scored in the frame's pose "
                "refined against the frame's scan for its own surface (ours with the avatar, "
                "the rigged scan with its own skinned scan; the naked body in the fit, which "
                "is the body fitted to the scan: no refinement)",
    SHARED: "Shared poses: every method scored in the data subject's poses (the fit's), "
            "unrefined",
}
"""The title of each table, by its key (the split result's ``poses``)."""
AVATAR_POSE_NOTE = "refined with the avatar's own skinned surface"


@dataclass
class _Method:
    """One scored method: its surface in a pose, and its refinement of a frame's pose."""

    mesh: Callable[[object, np.ndarray, np.ndarray], TriMesh]
    refine: Callable[[object, np.ndarray, np.ndarray], RefineResult | None]
    note: str


def _avatar_method(avatar, resolution: int, refit: RefitConfig | None, start_poses,
                   cache: dict | None = None, subject_dir: str | Path | None = None
                   ) -> _Method:
    """An avatar as a scored method: posed by marching cubes, refined with
    :func:`scanimate.animate.refine.avatar_refiner` from the run's refined training pose of a
    frame where it has one (``start_poses``: :class:`~scanimate.models.frame_poses.FramePoses`
    or None), from the given pose moved by the corrections of the training frames around it
    and from the given pose, the better of the two kept, for a frame between them
    (:meth:`~scanimate.models.frame_poses.FramePoses.starts`, neighbours as the run's
    ``poses.neighbour_gap`` says), else from the given pose.
    ``cache``: the per-method meshes, by frame id. A surface that sees the recent motion is
    posed and refined with the frame's, from the fits of ``subject_dir``."""
    refiner = None

    def mesh(frame, pose, transl):
        return avatar_mesh(avatar, frame, resolution, None, pose, transl, subject_dir)

    def refine(frame, pose, transl):
        nonlocal refiner
        from scanimate.animate.refine import avatar_refiner, avatar_samples_for

        if refiner is None:
            refiner = avatar_refiner(avatar, refit)
        starts = [(pose, transl)] if start_poses is None else start_poses.starts(
            frame.id, pose, transl, avatar.cfg.poses.neighbour_gap)
        motion = avatar.frame_motion(frame, subject_dir)
        draw = None if motion is None else avatar_samples_for(avatar, refiner.cfg, motion)
        return refiner.refine_best(frame.scan, starts, draw)

    return _Method(mesh, refine, AVATAR_POSE_NOTE)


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
    poses: str = "shared",
    refit: RefitConfig | None = None,
) -> dict:
    """Figures of the avatar and the baselines on every frame of one split.

    Args:
        avatar: :class:`~scanimate.animate.avatar.Avatar` of the run to score ("ours").
        subject_dir: the subject directory holding the split.
        split: "interp", "extrap" (or any split of subject.json).
        resolution: the avatars' marching cubes use about resolution^3 cubic cells.
        num_points: points sampled on each mesh.
        seed: sampling seed (the same reference points for every method).
        baselines: names of registered baselines (:data:`BASELINES`), built in the
            registry's order.
        global_avatar: an Avatar of a run trained with ``geometry.pose_encoding=global``, or None.
        rig_frame: id of the scan the rigged-scan baseline uses (default: first train frame).
        max_frames: keep at most this many frames, spread over the split.
        picture: write :func:`error_picture` of ``picture_frames`` frames of "ours" here.
        ours_meshes: the ``cache`` of :func:`avatar_mesh` for "ours" (read and filled) in the
            headline table's poses, for :func:`scanimate.eval.color.color_errors` and the
            split video to reuse.
        poses: one of :data:`POSE_CHOICES`. "per-method": each method in the frame's pose
            refined against the frame's scan for its own surface (the avatars with their
            skinned surface, starting from the run's refined training pose where it has one;
            a baseline with its :meth:`~scanimate.eval.baselines.base.Baseline.refine`);
            "shared": every method in the frame's fit; "both": the per-method table as the
            headline and the shared one beside it.
        refit: the settings of the per-method refinement (None: RefitConfig's defaults).

    Returns:
        JSON-able ``{"split", "frames": [ids], "reference": "gt"|"scan"|"mixed",
        "frame_references": {id: kind}, "poses": "per_method"|"shared" (the poses of
        ``methods``), "title": that table's title, "methods": {name: {"s2m_mm", "normal",
        "chamfer_mm" (means over frames), "between_legs" (the mean over the frames with cloth
        between the legs, None where none has any), "between_legs_frames" (how many),
        "per_frame": {id: {the three, "between_legs" (None: no cloth there),
        "between_legs_cm2", "between_legs_points"}}}}, "between_legs_settings": {...}, ...}``
        (the between-the-legs figure of :mod:`scanimate.eval.between_legs`, its region placed
        by the body posed in the pose each method is scored in); with
        ``poses="both"`` also ``"shared_poses": {"poses": "shared", "title", "methods"}``; with
        per-method poses ``"pose_refinement": {name: {"poses": how they were found,
        "seconds_per_frame", "kept" (frames whose refined pose was kept), "per_frame": {id:
        RefineResult.to_json()}}}`` (no ``per_frame`` for a method scored in the fit).
    """
    from scanimate.data.dataset import SubjectDataset, select_frames

    unknown = [b for b in baselines if b not in REGISTRY]
    if unknown:
        raise ConfigError(f"unknown baseline(s) {', '.join(unknown)}; choose from "
                          f"{', '.join(REGISTRY)}")
    if num_points < 1 or resolution < 8:
        raise ConfigError("num_points must be >= 1 and resolution >= 8")
    if poses not in POSE_CHOICES:
        raise ConfigError(f"unknown poses {poses!r}; choose from {', '.join(POSE_CHOICES)}")
    tables = {"per-method": (PER_METHOD,), "shared": (SHARED,), "both": (PER_METHOD, SHARED)}[
        poses]
    ds = SubjectDataset(subject_dir, split=split)
    ids = select_frames(ds.ids, max_frames)
    per_method = PER_METHOD in tables
    methods: dict[str, _Method] = {"ours": _avatar_method(
        avatar, resolution, refit, avatar.run.refined_poses() if per_method else None,
        subject_dir=subject_dir)}
    extra: dict = {}
    if global_avatar is not None:
        encoding = global_avatar.run.geometry_config(global_avatar.space).pose_encoding
        if encoding != "global":
            warnings.warn(f"the baseline run uses the {encoding!r} pose encoding, not 'global'",
                          stacklevel=2)
        extra["global_encoding_run"] = {"pose_encoding": encoding}
        methods["global_encoding"] = _avatar_method(
            global_avatar, resolution, refit,
            global_avatar.run.refined_poses() if per_method else None,
            subject_dir=subject_dir)
    inputs = BaselineInputs(avatar, Path(subject_dir), rig_frame, refit)
    bodies = PosedBodies(inputs.body, inputs.betas)
    for name, kind in REGISTRY.items():
        if name not in baselines:
            continue
        baseline = kind.build(inputs)
        info = baseline.info()
        if info is not None:
            extra[name] = info
        methods[name] = _Method(baseline.posed_mesh,
                                lambda f, p, t, b=baseline: b.refine(f, f.scan, p, t),
                                baseline.pose_note)

    per_frame = {table: {name: {} for name in methods} for table in tables}
    refined: dict[str, dict[str, dict]] = {name: {} for name in methods}
    references: dict[str, str] = {}
    picture_ids = set(select_frames(ids, picture_frames)) if picture else set()
    rows: list[PictureRow] = []
    for fid in ids:
        frame = ds[fid]
        reference, references[fid] = reference_mesh(frame, ds.units)
        samples = sample_reference(reference.vertices, reference.faces, num_points, seed)
        for name, method in methods.items():
            shared_figures = None
            if SHARED in tables:
                prediction = method.mesh(frame, frame.pose, frame.transl)
                shared_figures = _figures(reference, samples, prediction,
                                          bodies(frame, frame.pose, frame.transl), num_points,
                                          seed)
                per_frame[SHARED][name][fid] = shared_figures
            if per_method:
                result = method.refine(frame, frame.pose, frame.transl)
                if result is not None:
                    refined[name][fid] = result.to_json()
                pose, transl = ((frame.pose, frame.transl) if result is None
                                else (result.pose, result.transl))
                # in the fit (no refinement, or none kept): the shared figures stand
                same = (shared_figures is not None and np.array_equal(pose, frame.pose)
                        and np.array_equal(transl, frame.transl))
                if not same:
                    prediction = method.mesh(frame, pose, transl)
                per_frame[PER_METHOD][name][fid] = (
                    shared_figures if same else _figures(
                        reference, samples, prediction, bodies(frame, pose, transl), num_points,
                        seed))
            if name == "ours":
                if ours_meshes is not None:
                    ours_meshes[fid] = prediction  # the headline's: per-method when scored
                if fid in picture_ids:
                    rows.append(PictureRow(fid, reference, prediction))
        log.info("%s %s: %s", split, fid, "  ".join(
            f"{name} {per_frame[tables[0]][name][fid]['s2m_mm']:.2f} mm" for name in methods))
    kinds = set(references.values())

    def table(key: str) -> dict:
        return {"poses": key, "title": TABLE_TITLES[key], "methods": {
            name: {**{m: float(np.mean([v[m] for v in frames.values()])) for m in METRICS},
                   **_between_legs_summary(frames), "per_frame": frames}
            for name, frames in per_frame[key].items()}}

    result = {"split": split, "frames": ids,
              "reference": kinds.pop() if len(kinds) == 1 else "mixed",
              "frame_references": references, **table(tables[0]),
              "resolution": resolution, "num_points": num_points, "seed": seed,
              "between_legs_settings": {
                  "threshold_mm": THRESHOLD * 1000.0, "min_area_cm2": MIN_AREA * CM2_PER_M2,
                  "min_points": MIN_POINTS, "region": BetweenLegsRegion().to_json()},
              **extra}
    if len(tables) > 1:
        result["shared_poses"] = table(SHARED)
    if per_method:
        result["pose_refinement"] = {name: _refinement_summary(methods[name].note, frames)
                                     for name, frames in refined.items()}
    if picture:
        error_picture(picture, rows, title=split)
        result["picture"] = str(picture)
    return result


def _figures(reference: TriMesh, samples: tuple[np.ndarray, float], prediction: TriMesh,
             posed: tuple[np.ndarray, TriMesh], num_points: int, seed: int) -> dict:
    """A frame's figures of one prediction: :func:`frame_metrics` and
    :func:`between_legs_figures` (``posed``: the body's joints and surface in the pose the
    prediction is scored in, from :class:`PosedBodies`)."""
    return {**frame_metrics(reference, prediction, num_points, seed),
            **between_legs_figures(samples, prediction, *posed)}


def _between_legs_summary(frames: dict[str, dict]) -> dict:
    """A method's between-the-legs share over a split: the mean over the frames that have
    cloth between the legs (None where none has), and how many frames that is."""
    shares = [f[BETWEEN_LEGS] for f in frames.values() if f.get(BETWEEN_LEGS) is not None]
    return {BETWEEN_LEGS: float(np.mean(shares)) if shares else None,
            "between_legs_frames": len(shares)}


def _refinement_summary(note: str, frames: dict[str, dict]) -> dict:
    """One method's ``pose_refinement`` entry: how its poses were found and, where it refined
    them, each frame's :meth:`RefineResult.to_json` with the mean seconds and kept count."""
    if not frames:
        return {"poses": note}
    return {"poses": note, "seconds_per_frame": float(np.mean([f["seconds"]
                                                                for f in frames.values()])),
            "kept": sum(bool(f["kept"]) for f in frames.values()), "per_frame": frames}


def method_label(name: str) -> str:
    """A method's row label: :data:`METHOD_LABELS`'s, a registered baseline's own, or its
    name."""
    return METHOD_LABELS.get(name) or (REGISTRY[name].label if name in REGISTRY else name)


def _fmt(value: float | None, metric: str) -> str:
    if value is None:
        return "-"
    if metric == BETWEEN_LEGS:
        return f"{value:.3f}"
    return f"{value:.4f}" if metric == "normal" else f"{value:.2f}"


def _table(results_by_split: dict[str, dict], tables: dict[str, dict]) -> list[str]:
    """The markdown rows of one table: ``tables`` maps each split to that table's
    ``{"methods": ...}``."""
    splits = list(results_by_split)
    names = {n for res in tables.values() for n in res["methods"]}
    order = [n for n in METHOD_ORDER if n in names] + sorted(names - set(METHOD_ORDER))
    columns = (*METRICS, BETWEEN_LEGS)
    labels = {**METRIC_LABELS, BETWEEN_LEGS: BETWEEN_LEGS_LABEL}
    header = ["method"] + [f"{s} {labels[m]}" for s in splits for m in columns]
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
    for name in order:
        cells = [method_label(name)]
        for s in splits:
            figures = tables.get(s, {}).get("methods", {}).get(name)
            cells += [_fmt(None if figures is None else figures.get(m), m) for m in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def format_report(results_by_split: dict[str, dict]) -> str:
    """Markdown tables: one row per method (ours first), per split its D_s2m, D_n, Chamfer and
    between-the-legs share side by side ("-" where no frame has cloth between the legs, or the
    results predate the figure). The headline table (the split results' ``methods``) comes
    first, then the shared-pose table where the results hold one (``shared_poses``), each under
    its title (results without a ``poses`` key, as older versions wrote them, get no title). A
    line says what the between-the-legs share is; a line per split says how many frames and
    which reference were used, in how many frames ours had cloth between the legs (where any),
    and how long each method's pose refinement took per frame."""
    lines: list[str] = []
    first = next(iter(results_by_split.values()), {})
    if "poses" in first:
        lines += [TABLE_TITLES.get(first["poses"], first["poses"]) + ":", ""]
    lines += _table(results_by_split, results_by_split)
    if any("shared_poses" in res for res in results_by_split.values()):
        shared = {s: res["shared_poses"] for s, res in results_by_split.items()
                  if "shared_poses" in res}
        lines += ["", TABLE_TITLES[SHARED] + ":", "", *_table(results_by_split, shared)]
    lines += ["", BETWEEN_LEGS_NOTE]
    for s, res in results_by_split.items():
        line = f"{s}: {len(res['frames'])} frame(s), reference: {res['reference']}"
        cloth = res.get("methods", {}).get("ours", {}).get("between_legs_frames")
        if cloth:
            line += f"; cloth between the legs in {cloth} of them (ours' poses)"
        timed = [f"{method_label(n)} {r['seconds_per_frame']:.1f} s ({r['kept']} of "
                 f"{len(r['per_frame'])} kept)"
                 for n, r in res.get("pose_refinement", {}).items() if "per_frame" in r]
        if timed:
            line += "; pose refinement per frame: " + ", ".join(timed)
        lines.append(line)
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
    from scanimate.eval.metrics import MM_PER_M
    from scanimate.mesh.distance import closest_points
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
