"""Fitting a folder of scans end to end (without writing anything): :func:`fit_scans`.

Reads the scans (:mod:`scanimate.fit.scans`), rejects those that are not a standing person,
takes the shape as the mean of the shapes fitted alone to the first frames of the first
sequences (:func:`mean_shape`), fits the first frame of each sequence, and every scan that is
not a small step from the previous one (:func:`scanimate.fit.checks.scan_step`: sparse or
unordered scans), from the hypotheses and tracks the others
(:class:`scanimate.fit.solver.Solver`), refines all frames together (smoothing only between
scans a small step apart), checks every fit (:mod:`scanimate.fit.checks`: residual outside the
scan, feet, unexplained scan points, pose jumps), re-fits the frames that fail from the
hypotheses and rejects those that still fail, with the reasons. Returns a :class:`FitResult`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from scanimate.body.model import BodyModel
from scanimate.body.skeleton import JOINT_INDEX, NUM_JOINTS
from scanimate.config import FitConfig
from scanimate.errors import InputError
from scanimate.fit import energy as E
from scanimate.fit.checks import (
    REGION_NAMES,
    FitCheck,
    judge,
    loose_regions,
    measure_fit,
    pose_jumps,
    sample_points,
    scan_lowest,
    scan_step,
    surface_samples,
    vertex_regions,
)
from scanimate.fit.prior import PosePrior
from scanimate.fit.scans import (
    Frame,
    ScanFile,
    WorldFrame,
    check_person,
    find_scans,
    prepare_frame,
    read_scan,
    resolve_world,
)
from scanimate.fit.solver import FitState, Solver, Target
from scanimate.utils.workers import default_workers, map_in_workers

log = logging.getLogger(__name__)


@dataclass
class FitOptions:
    """What ``scanimate fit`` is asked (see its ``--help``)."""

    units: str = "auto"
    up: str = "auto"
    max_faces: int = 300_000
    fit_faces: int = 20_000
    pool_points: int = 12_000
    reject_mm: float = 30.0
    """A frame whose body lies on average this far outside its scan (mm) is rejected."""
    workers: int = 0
    """Processes that read and simplify the scans (0: one per core, at most 4)."""
    solver: FitConfig = field(default_factory=FitConfig)


@dataclass
class FrameFit:
    """The fit of one frame: pose (72,) radians, transl (3,) metres (y up), residuals in mm."""

    file: ScanFile
    pose: np.ndarray
    transl: np.ndarray
    outside_mm: float
    median_mm: float
    seconds: float
    reinitialised: bool = False
    floor: float | None = None
    step: float | None = None
    """Distance (m) of the scan to the previous one of its sequence (:func:`scan_step`)."""
    fresh: bool = False
    """Whether it was fitted from the starting hypotheses (a first frame, or not a small step
    from the previous scan) rather than tracked."""
    check: FitCheck | None = None
    refit_reasons: list[str] = field(default_factory=list)
    """Why the fit was re-fitted from the hypotheses after the checks (empty: it was not)."""


@dataclass
class FitResult:
    """A fitted folder: shared ``betas`` (K,), accepted fits with their frames, rejections."""

    betas: np.ndarray
    fits: list[FrameFit]
    frames: dict[str, Frame]
    rejected: list[dict]
    world: WorldFrame
    detected: dict
    seconds: dict[str, float]
    warnings: list[str] = field(default_factory=list)


def parse_landmarks(path: Path, world: WorldFrame, ids: list[str]) -> dict[str, np.ndarray]:
    """Landmarks JSON -> frame id -> (24, 3) targets in the fitting world (NaN where none).

    The file is either ``{joint: [x, y, z], ...}`` (every frame) or ``{"frames": {id: {joint:
    xyz}}, "all": {joint: xyz}}``, coordinates in the scan files' own units and axes.

    Raises:
        InputError: unreadable JSON, an unknown joint or frame, or a bad coordinate.
    """
    import json

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read landmarks ({exc})", path) from exc
    if not isinstance(data, dict):
        raise InputError("landmarks must be a JSON object", path)
    if "frames" in data or "all" in data:
        per_frame, common = data.get("frames", {}), data.get("all", {})
    else:
        per_frame, common = {}, data

    def table(entries: dict, where: str) -> np.ndarray:
        out = np.full((NUM_JOINTS, 3), np.nan)
        if not isinstance(entries, dict):
            raise InputError(f"{where}: expected {{joint: [x, y, z]}}", path)
        for name, xyz in entries.items():
            if name not in JOINT_INDEX:
                raise InputError(f"{where}: unknown joint {name!r} (joints: "
                                 f"{', '.join(JOINT_INDEX)})", path)
            arr = np.asarray(xyz, dtype=np.float64) if isinstance(xyz, list) else None
            if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise InputError(f"{where}: joint {name!r} needs three finite numbers", path)
            out[JOINT_INDEX[name]] = world.apply(arr[None])[0]
        return out

    base = table(common, "all frames")
    unknown = sorted(set(per_frame) - set(ids))
    if unknown:
        raise InputError(f"landmarks for unknown frame {unknown[0]!r}", path)
    out = {}
    for fid in ids:
        t = base.copy()
        if fid in per_frame:
            own = table(per_frame[fid], f"frame {fid}")
            t[np.isfinite(own)] = own[np.isfinite(own)]
        if np.isfinite(t).any():
            out[fid] = t
    return out


POOL_SEED_STRIDE = 1_000_003
"""Frame k's point pool is drawn with seed ``k + POOL_SEED_STRIDE * FitConfig.seed``: the
solver's seed (``scanimate fit ... seed=N``) redraws every pool too, so that fits with other
seeds show how much the figures owe to the draws (``scripts/bench_fit.py --seeds``)."""


@dataclass
class _ReadJob:
    """One scan to read and prepare (:func:`_read_frame`, possibly in a worker process)."""

    index: int
    file: ScanFile
    world: WorldFrame
    check_units: bool
    first_name: str
    max_faces: int
    fit_faces: int
    pool_points: int
    seed: int
    """Seed of the scan's point pool: the frame's index, moved on by the solver's seed."""


def _read_frame(job: _ReadJob) -> tuple[Frame, str | None]:
    """Read, check and prepare one scan: the frame and why it is not a person (or None).

    Raises:
        InputError: unreadable scan, or (``check_units``) units other than the first scan's.
    """
    mesh = read_scan(job.file.path)
    if job.check_units:
        from scanimate.data.units import detect_units

        unit, _ = detect_units(mesh.vertices, job.world.up)
        if unit != job.world.units:
            raise InputError(f"this scan looks like {unit} but {job.first_name} like "
                             f"{job.world.units}; pass --units to say which", job.file.path)
    frame = prepare_frame(job.file, mesh, job.world, job.max_faces, job.fit_faces,
                          job.pool_points, seed=job.seed)
    return frame, check_person(frame)


def mean_shape(solver: Solver, order: list[ScanFile], targets: dict[str, Target],
               count: int) -> tuple[torch.Tensor, list[str]]:
    """(1, K) betas: the mean of the shapes fitted alone (:meth:`Solver.initialise`, shape
    free) to the first frame of each of the first ``count`` (>= 1) sequences of ``order``;
    and those frames' ids. One frame's shape follows its own scan's clothing and point draws;
    the mean of a few is steadier (``scripts/bench_fit.py --seeds`` measures both)."""
    shapes, ids, seqs = [], [], set()
    for f in order:
        if f.seq in seqs:
            continue
        seqs.add(f.seq)
        state, _ = solver.initialise(targets[f.id], None, fit_shape=True)
        shapes.append(state.betas.detach())
        ids.append(f.id)
        if len(ids) >= max(count, 1):
            break
    return torch.stack(shapes).mean(0), ids


def fit_scans(
    folder: Path, body: BodyModel, options: FitOptions, device: torch.device | None = None,
    landmarks: Path | None = None, prior: PosePrior | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> FitResult:
    """Fit ``body`` to every scan of ``folder``. See the module docstring.

    Raises:
        InputError: no scans, an unreadable one, mixed units, or no scan left to fit.
    """
    t0 = time.perf_counter()
    files = find_scans(folder)
    picks = sorted({0, *np.linspace(0, len(files) - 1, min(len(files), 5)).round().astype(int)})
    # a few scans vote on units and up axis (read again below: no large arguments to send)
    world, detected = resolve_world([read_scan(files[k].path) for k in picks], options.units,
                                    options.up)
    frames: dict[str, Frame] = {}
    rejected: list[dict] = []
    warnings: list[str] = []
    jobs = [_ReadJob(k, f, world, options.units == "auto" and k > 0, files[0].path.name,
                     options.max_faces, options.fit_faces, options.pool_points,
                     k + POOL_SEED_STRIDE * options.solver.seed)
            for k, f in enumerate(files)]
    workers = options.workers or default_workers()
    prepared = map_in_workers(_read_frame, jobs, workers)
    for k, (f, (frame, reason)) in enumerate(zip(files, prepared, strict=True)):
        if reason:
            rejected.append({"id": f.id, "file": f.path.name, "reason": reason})
        else:
            frames[f.id] = frame
        if progress:
            progress("read", k + 1, len(files))
    if not frames:
        raise InputError("no scan in the folder looks like a person (see the reasons above)"
                         if rejected else "no scans to fit", folder)
    t_read = time.perf_counter() - t0

    fit_body = E.FitBody.from_model(body, options.solver.body_points, options.solver.seed)
    solver = Solver(fit_body, options.solver, prior, device)
    marks = parse_landmarks(landmarks, world, list(frames)) if landmarks else {}
    targets = {fid: Target(E.ScanTarget.build(fr.points, fr.normals), fr.floor, marks.get(fid))
               for fid, fr in frames.items()}

    # the shape: fitted alone to the first frame of each of the first sequences, then averaged
    t1 = time.perf_counter()
    order = [f for f in files if f.id in frames]
    betas, shape_ids = mean_shape(solver, order, targets, options.solver.shape_sequences)
    log.info("shape: the mean of the shapes fitted to %d frames alone (%s)", len(shape_ids),
             ", ".join(shape_ids))

    # tracking, sequence by sequence
    states: dict[str, FitState] = {}
    fits: dict[str, FrameFit] = {}
    previous: FitState | None = None
    before: FitState | None = None
    history: list[float] = []
    cfg = options.solver
    steps: list[float | None] = []
    for n, f in enumerate(order):
        ts = time.perf_counter()
        target = targets[f.id]
        reinit = False
        step = (scan_step(frames[order[n - 1].id].points, frames[f.id].points)
                if n > 0 and f.seq == order[n - 1].seq else None)
        steps.append(step)
        fresh = previous is None or step is None or step > cfg.step
        if fresh:
            extra = None
            if step is not None:  # a large step: the previous fit, moved along, also starts
                extra = previous.detach()
                extra.transl += torch.as_tensor(
                    np.median(frames[f.id].points, 0) - np.median(frames[order[n - 1].id].points,
                                                                  0)).to(extra.transl)
            state, terms = solver.initialise(target, betas, fit_shape=False, extra=extra)
            history, before = [], None
        else:
            state, terms = solver.track(previous, target, before)
            if terms["uncovered"] > min(history) + options.solver.lost_share:
                again, terms2 = solver.recover(state, target)
                reinit = True
                if solver.score(terms2) < solver.score(terms):
                    state, terms = again, terms2
            before = previous
        history.append(terms["uncovered"])
        states[f.id] = state
        fits[f.id] = FrameFit(f, state.pose[0].detach().cpu().numpy().astype(np.float64),
                              state.transl[0].detach().cpu().numpy().astype(np.float64),
                              1000 * terms["outside"], 1000 * terms["median"],
                              time.perf_counter() - ts, reinit, target.floor, step, fresh)
        previous = state
        if progress:
            progress("fit", n + 1, len(order))
    t_track = time.perf_counter() - t1

    # joint refinement: all frames, shared shape, temporal smoothness
    t2 = time.perf_counter()
    ids = [f.id for f in order]
    joint = FitState(torch.cat([states[i].pose for i in ids]),
                     torch.cat([states[i].transl for i in ids]), betas.clone())
    # neighbours: scans a small step apart of one sequence (smoothed, and judged for jumps)
    linked = np.array([s is not None and s <= cfg.step for s in steps[1:]], dtype=bool)
    pairs = [(k, k + 1) for k in range(len(order) - 1) if linked[k]]
    pairs_t = torch.as_tensor(pairs, dtype=torch.int64).reshape(-1, 2)
    if options.solver.refine_iterations > 0:
        terms = solver.refine(joint, [targets[i] for i in ids], pairs_t,
                              fit_shape=options.solver.refine_shape)
        for k, fid in enumerate(ids):
            fits[fid].pose = joint.pose[k].detach().cpu().numpy().astype(np.float64)
            fits[fid].transl = joint.transl[k].detach().cpu().numpy().astype(np.float64)
            fits[fid].outside_mm = 1000 * float(terms["outside"][k])
            fits[fid].median_mm = 1000 * float(terms["median"][k])
    t_refine = time.perf_counter() - t2

    t3 = time.perf_counter()
    scores = {fid: solver.score({k: v[n] for k, v in terms.items()}) if
              options.solver.refine_iterations > 0 else np.inf for n, fid in enumerate(ids)}
    accepted, loose = check_fits(solver, body, [fits[i] for i in ids], frames, targets, linked,
                                 joint.betas[:1].detach(), options, scores, rejected)
    detected = {**detected, "loose_cloth": sorted(loose)}
    if not accepted:
        raise InputError("every scan was rejected: no body fits them", folder)
    t_check = time.perf_counter() - t3
    seconds = {"read": t_read, "track": t_track, "refine": t_refine, "check": t_check,
               "total": time.perf_counter() - t0,
               "per_frame": (t_track + t_refine + t_check) / max(len(order), 1)}
    betas_out = joint.betas[0].detach().cpu().numpy().astype(np.float64)
    return FitResult(betas_out, accepted, frames, rejected, world, detected, seconds, warnings)


def _posed(body: BodyModel, fits: list[FrameFit], betas: Tensor) -> tuple[np.ndarray, np.ndarray]:
    """(N, V, 3) posed vertices and (N, 24, 3) joints (metres) of the fits."""
    with torch.no_grad():
        out = body.forward(torch.as_tensor(np.stack([f.pose for f in fits]), dtype=torch.float32),
                           betas[0].detach().cpu().float(),
                           torch.as_tensor(np.stack([f.transl for f in fits]),
                                           dtype=torch.float32))
    return out.vertices.numpy(), out.joints.numpy()


def refit_frame(solver: Solver, target: Target, frame: Frame, betas: Tensor, feet: float
                ) -> tuple[FitState, dict]:
    """Fit a frame that failed a check again: from the starting hypotheses, then from each
    limb's canonical starts (:meth:`Solver.recover`: a kick or a raised arm that no
    hypothesis resembles), the better kept. When the feet were off (``feet``, m, beyond the
    check's threshold) and the scan has no floor, its lowest points serve as one (the floor
    term pulls the body's lowest point to them)."""
    cfg = solver.cfg
    if abs(feet) > cfg.check_feet and target.floor is None:
        target = Target(target.scan, scan_lowest(frame.points, None), target.landmarks)
    state, terms = solver.initialise(target, betas, fit_shape=False)
    again, terms2 = solver.recover(state, target)
    if solver.score(terms2) < solver.score(terms):
        state, terms = again, terms2
    return state, terms


def check_fits(solver: Solver, body: BodyModel, fits: list[FrameFit], frames: dict[str, Frame],
               targets: dict[str, Target], linked: np.ndarray, betas: Tensor,
               options: FitOptions, scores: dict[str, float], rejected: list[dict],
               ) -> tuple[list[FrameFit], frozenset[str]]:
    """Check every fit (:mod:`scanimate.fit.checks`, and the residual outside the scan against
    ``options.reject_mm``), re-fit those that fail from the hypotheses (the re-fit is kept when
    it fails fewer checks, or as many with a better data score), and return the fits that pass
    and the regions found to hold loose cloth (:func:`~scanimate.fit.checks.loose_regions`);
    the others are appended to ``rejected`` with their reasons.

    Args:
        fits: in tracking order; linked: (N - 1,) whether fits k and k + 1 are neighbours.
        scores: each frame's data score after the refinement (:meth:`Solver.score`).
    """
    cfg = options.solver
    idx, w, regions = surface_samples(body.faces, vertex_regions(np.asarray(body.weights)))
    verts, joints = _posed(body, fits, betas)
    jumps = pose_jumps(joints, linked)
    for k, fit in enumerate(fits):
        fr = frames[fit.file.id]
        fit.check = measure_fit(sample_points(verts[k], idx, w), regions, fr.points, fr.floor,
                                cfg.check_far)
        fit.check.jump = float(jumps[k])
    usual_far = float(np.median([f.check.far_share for f in fits]))
    usual_region = {r: float(np.median([f.check.region_far[r] for f in fits]))
                    for r in REGION_NAMES}
    loose = loose_regions(usual_region, cfg.check_loose_share)

    def reasons_of(fit: FrameFit) -> list[str]:
        out = judge(fit.check, usual_far, usual_region, cfg, loose)
        if fit.outside_mm > options.reject_mm:
            out.insert(0, f"the body lies {fit.outside_mm:.1f} mm outside the scan on average "
                          f"(threshold {options.reject_mm:g} mm)")
        return out

    accepted = []
    for k, fit in enumerate(fits):
        reasons = reasons_of(fit)
        if reasons and cfg.check_refit:
            ts = time.perf_counter()
            fid = fit.file.id
            state, terms = refit_frame(solver, targets[fid], frames[fid], betas,
                                       feet=fit.check.feet_gap)
            again = FrameFit(fit.file, state.pose[0].detach().cpu().numpy().astype(np.float64),
                             state.transl[0].detach().cpu().numpy().astype(np.float64),
                             1000 * terms["outside"], 1000 * terms["median"], fit.seconds,
                             fit.reinitialised, fit.floor, fit.step, True)
            lo, hi = max(k - 1, 0), min(k + 2, len(fits))
            window = [again if j == k else fits[j] for j in range(lo, hi)]
            v, j3 = _posed(body, window, betas)
            fr = frames[fid]
            again.check = measure_fit(sample_points(v[k - lo], idx, w), regions, fr.points,
                                      fr.floor, cfg.check_far)
            again.check.jump = float(pose_jumps(j3, linked[lo: hi - 1])[k - lo]) if (
                hi - lo == 3) else 0.0
            fresh_reasons = reasons_of(again)
            score = solver.score(terms)
            keep = (len(fresh_reasons), score) < (len(reasons), scores[fid])
            again.refit_reasons = list(reasons)
            again.seconds += time.perf_counter() - ts
            if keep:
                fits[k], reasons = again, fresh_reasons
                fit = again
            else:
                fit.refit_reasons = list(reasons)
                fit.seconds = again.seconds
        if reasons:
            rejected.append({"id": fit.file.id, "file": fit.file.path.name,
                             "reason": "; ".join(reasons), "checks": fit.check.to_json()})
        else:
            accepted.append(fit)
    return accepted, loose
