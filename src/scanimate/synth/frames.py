"""Rendering frames: the per-frame work (posed GT, scan, files), inline or in worker processes.

Workers are spawned (not forked: the parent has used torch's thread pool and possibly embree),
and each receives the :class:`FrameContext` once. The work in a frame is plain numpy / embree,
seeded per frame, so results do not depend on which process renders it.
"""

from __future__ import annotations

import multiprocessing as mp
import pickle
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanimate.data.meshio import Mesh
from scanimate.data.subject_dir import SubjectDir
from scanimate.mesh.boundary import boundary_loop_count
from scanimate.mesh.topology import sort_faces
from scanimate.synth import layout as L
from scanimate.synth.deform import DeformModel, posed_surface
from scanimate.synth.scanner import ScannerConfig, scan


def frame_rng(seed: int, seq: str, index: int, stream: int) -> np.random.Generator:
    """The generator of one frame's random stream (0 scanner, 1 pose noise)."""
    return np.random.default_rng([seed, zlib.crc32(seq.encode()), index, stream])


@dataclass
class FrameContext:
    """What every frame needs (sent once to each worker)."""

    model: DeformModel
    canonical: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    dense_faces: np.ndarray
    dense_matrix: object
    root_joint: np.ndarray
    betas: np.ndarray
    scanner: ScannerConfig
    out_dir: Path
    scale: float


@dataclass
class FrameJob:
    """One frame: its id, true pose and translation (metres), the written fit pose, and for a
    subject in a simulated garment that garment's (Vd, 3) world positions (metres), appended to
    the posed body as the last vertices of the GT mesh."""

    id: str
    seq: str
    index: int
    pose: np.ndarray
    transl: np.ndarray
    fit_pose: np.ndarray
    transforms: np.ndarray
    seed: int
    cloth: np.ndarray | None = None


def render_frame(ctx: FrameContext, job: FrameJob) -> dict:
    """Compute and write one frame (scan, fit, GT mesh); returns its scan statistics."""
    gt = posed_surface(ctx.model, ctx.canonical, job.transforms, job.pose[:3], ctx.root_joint,
                       job.transl)
    if job.cloth is not None:
        gt = np.concatenate([gt, job.cloth])
    rng = frame_rng(job.seed, job.seq, job.index, 0)
    verts, faces, cols = scan(gt, ctx.faces, ctx.colors, ctx.dense_faces, ctx.dense_matrix,
                              ctx.scanner, rng)
    # every frame's scan and clean mesh are most of a subject's bytes: both as compact arrays
    # (meshio.ARRAYS_SUFFIX), the clean mesh's faces and colours shared, the scan's faces in
    # sorted order (which packs them to a fraction)
    subject = SubjectDir(ctx.out_dir)
    L.write_mesh_scaled(subject.gt_frame_path(job.id), gt, ctx.faces, ctx.colors, ctx.scale,
                        topology=subject.gt_topology_path.name)
    subject.write_scan(job.id, Mesh(np.asarray(verts, dtype=np.float64) * ctx.scale,
                                    sort_faces(faces), cols))
    L.write_fit(subject, job.id, job.fit_pose, job.transl, ctx.betas, ctx.scale)
    return {"id": job.id, "vertices": len(verts), "faces": len(faces),
            "holes": boundary_loop_count(faces)}


_WORKER: dict[str, FrameContext] = {}  # per worker process, filled by _init_worker


def _init_worker(ctx_path: str) -> None:
    with open(ctx_path, "rb") as handle:
        _WORKER["ctx"] = pickle.load(handle)  # our own temporary file, written just before


def _worker_frame(job: FrameJob) -> dict:
    return render_frame(_WORKER["ctx"], job)


def run_frames(ctx: FrameContext, jobs: list[FrameJob], workers: int, progress: bool) -> list:
    """Render ``jobs`` in order, in ``workers`` spawned processes (or inline for 1), through
    :func:`scanimate.utils.workers.map_in_workers` (which falls back to this process, with a
    warning, when the workers cannot start).

    The context goes to the workers through a temporary pickle file, not as a spawn argument:
    CPython's spawn writes process arguments into a pipe it keeps open itself, so a large
    argument and a worker dying at start-up would block the parent forever.
    """
    from scanimate.utils.progress import progress_bar
    from scanimate.utils.workers import map_in_workers

    bar = progress_bar(total=len(jobs), unit="frame", desc="synth", disable=not progress)
    results: list[dict] = []
    try:
        if workers <= 1:
            for job in jobs:
                results.append(render_frame(ctx, job))
                bar.update()
            return results
        with tempfile.TemporaryDirectory(prefix="scanimate-synth-") as tmp:
            ctx_path = str(Path(tmp) / "context.pkl")
            with open(ctx_path, "wb") as handle:
                pickle.dump(ctx, handle, protocol=pickle.HIGHEST_PROTOCOL)
            for result in map_in_workers(_worker_frame, jobs, workers, _init_worker,
                                         (ctx_path,)):
                results.append(result)
                bar.update()
    finally:
        bar.close()
    return results


def bootstrapping() -> bool:
    """True while a spawned worker process is importing the parent's main module."""
    return bool(getattr(mp.current_process(), "_inheriting", False))
