"""One frame's pose and translation refined so that a skinned surface meets its scan.

A *skinned point set* is points on a canonical surface with their normals and skinning weights
(:class:`SkinnedSamples`); :func:`pose_samples` poses them by the body's LBS, differentiably in
the pose and translation. :class:`SurfaceRefiner` optimises a frame's pose and translation so
that such a set meets the frame's scan. Whose surface it is does not matter here: the trained
avatar's (``scanimate refit``, and the evaluation's poses for "ours"), a rigged scan's (the
evaluation's poses for that baseline), any surface with weights.

The energy is that of the body fit (:mod:`scanimate.fit.energy`) with the skinned surface in
place of the naked body, and the clothes no longer a reason to weigh the two sides of the scan
differently:

* the surface's points to the scan (point to plane of the nearest scan point) and the scan's
  points to the surface's (both Geman-McClure with scale ``sigma``, both sides weighed alike);
* the fit's pose prior and joint limits (:mod:`scanimate.fit.prior`);
* a pull towards the starting pose (``w_stay``, per squared radian, root rotation excluded):
  the joints a scan barely shows (wrists, hands, toes) keep the start's rotation.

The surface is drawn once, at the starting pose (``samples_for(pose)``), and its points are
held fixed in canonical space while the pose moves. The refined pose is kept only when it
lowers the energy, measured on one fixed draw of scan points, against the start.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from scanimate.body import lbs
from scanimate.config import RefitConfig
from scanimate.fit import energy as E
from scanimate.fit.prior import PosePrior, joint_limits, limit_penalty
from scanimate.mesh.normals import face_areas, face_normals, vertex_normals
from scanimate.mesh.sampling import sample_surface


@dataclass
class SkinnedSamples:
    """Points on a canonical surface.

    Attributes:
        points: (S, 3) canonical positions, metres.
        normals: (S, 3) unit outward normals in canonical space.
        weights: (S, J) forward skinning weights (rows sum to 1).
    """

    points: Tensor
    normals: Tensor
    weights: Tensor


def pose_samples(samples: SkinnedSamples, pose: Tensor, transl: Tensor, rest_joints: Tensor,
                 parents: Sequence[int] | np.ndarray, canonical_pose: Tensor
                 ) -> tuple[Tensor, Tensor]:
    """Skin canonical samples to poses and place them in the world
    (:func:`scanimate.body.lbs.canonical_to_world`, as
    :meth:`scanimate.animate.avatar.Avatar.skin` does), differentiably in the pose and
    translation.

    Args:
        pose: (B, 72) axis-angle, radians; transl: (B, 3) metres.
        rest_joints: (J, 3) rest joints of the subject's shape, metres.
        canonical_pose: (72,) the canonical space's pose.

    Returns:
        world points (B, S, 3) metres and their unit normals (B, S, 3).
    """
    return lbs.canonical_to_world(samples.points[None], samples.weights, pose, transl,
                                  rest_joints, parents, canonical_pose, samples.normals[None])


def sample_mesh_surface(vertices: np.ndarray, faces: np.ndarray, count: int, seed: int,
                        weights_of: Callable[[Tensor], Tensor], device: torch.device
                        ) -> SkinnedSamples:
    """``count`` points drawn by area inside the triangles of a canonical mesh ((V, 3) metres,
    (F, 3) faces, F >= 1), with their faces' unit normals and the weights ``weights_of`` gives
    them ((S, 3) points -> (S, J)), on ``device``: for a surface whose skinning is a field
    (an avatar's g^c) rather than per-vertex weights (:func:`sample_skinned_mesh`)."""
    points, face = sample_surface(vertices, faces, count, seed)
    normals = face_normals(vertices, faces, unit=True)[face]
    x = torch.as_tensor(points, dtype=torch.float32, device=device)
    return SkinnedSamples(x, torch.as_tensor(normals, dtype=torch.float32, device=device),
                          weights_of(x))


def sample_skinned_mesh(vertices: Tensor, faces: Tensor, weights: Tensor, count: int,
                        seed: int = 0) -> SkinnedSamples:
    """``count`` vertices of a canonical mesh whose vertices carry skinning weights, drawn
    without replacement with a chance in proportion to each vertex's area (a third of its
    faces'), so spread over the surface about evenly, with their own weights and area-weighted
    normals (every vertex when the mesh has no more than ``count``).

    Vertices rather than points inside the triangles: LBS of a point with its corners' weights
    blended is not the blend of the posed corners, so only the vertices lie exactly on the
    mesh that LBS of its vertices poses (a stretched triangle's inside can be centimetres off).

    Args:
        vertices: (V, 3) canonical positions, metres; faces: (F, 3) int64, F >= 1.
        weights: (V, J) per-vertex skinning weights (rows sum to 1).
        count: vertices to draw; seed: the draw's seed.

    Returns:
        the samples, float32 on the vertices' device.
    """
    v = torch.as_tensor(vertices, dtype=torch.float32)
    f = torch.as_tensor(faces, dtype=torch.int64).reshape(-1, 3).to(v.device)
    w = torch.as_tensor(weights, dtype=torch.float32).to(v.device)
    v_np, f_np = v.detach().cpu().double().numpy(), f.cpu().numpy()
    area = np.bincount(f_np.reshape(-1), weights=np.repeat(face_areas(v_np, f_np), 3),
                       minlength=len(v_np))
    used = np.flatnonzero(area > 0)
    if len(used) == 0:
        raise ValueError("the mesh has zero area")
    if len(used) > count:
        rng = np.random.default_rng(seed)
        used = np.sort(rng.choice(used, count, replace=False, p=area[used] / area[used].sum()))
    pick = torch.as_tensor(used, device=v.device)
    normals = torch.as_tensor(vertex_normals(v_np, f_np)[used], dtype=torch.float32,
                              device=v.device)
    return SkinnedSamples(v[pick], normals, w[pick])


@contextmanager
def _one_thread_on_cpu(device: torch.device) -> Iterator[None]:
    """torch on one thread inside the block when ``device`` is the CPU (restored after): the
    refinement's tensors are a few thousand points, so a second thread adds more
    synchronisation than work, and on a shared machine each step waits for the slowest
    thread."""
    if device.type != "cpu":
        yield
        return
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def _draw(points: Tensor, count: int, rng: np.random.Generator) -> Tensor:
    """``count`` of the (P, 3) ``points`` (all when there are fewer) drawn without
    replacement by ``rng``."""
    pick = rng.choice(len(points), min(len(points), count), replace=False)
    return points[torch.as_tensor(pick, device=points.device)]


def _decay(opt: torch.optim.Optimizer, rates: Sequence[float], it: int, iterations: int,
           final: float) -> None:
    """Set the step of each of ``opt``'s groups to its rate in ``rates`` times the cosine
    decay at iteration ``it`` of ``iterations``, from 1 down to ``final``."""
    share = final + (1.0 - final) * 0.5 * (1.0 + math.cos(math.pi * it / max(1, iterations - 1)))
    for group, rate in zip(opt.param_groups, rates, strict=True):
        group["lr"] = rate * share


@dataclass
class RefineResult:
    """One frame's refinement: pose (72,) radians and transl (3,) metres (the start's when the
    refinement did not lower the energy, ``kept`` False); the scan's median distance to the
    skinned surface (mm) at the start and at the end; seconds; the energy at the end (on the
    last pass's fixed draw of scan points, comparable between refinements of one scan);
    ``start``: which of :meth:`SurfaceRefiner.refine_best`'s starts it came from."""

    pose: np.ndarray
    transl: np.ndarray
    before_mm: float
    after_mm: float
    kept: bool
    seconds: float
    energy: float = float("nan")
    start: int = 0

    def to_json(self) -> dict:
        """The figures and the pose, JSON-ready (pose and transl as lists)."""
        return {"pose": [round(float(x), 6) for x in self.pose],
                "transl": [round(float(x), 6) for x in self.transl],
                "before_mm": round(self.before_mm, 4), "after_mm": round(self.after_mm, 4),
                "kept": self.kept, "seconds": round(self.seconds, 3),
                "energy": round(float(self.energy), 6) if math.isfinite(self.energy) else None,
                "start": self.start}


class SurfaceRefiner:
    """Refines frames' poses for one skinned surface (see the module docstring).

    Args:
        samples_for: (72,) starting pose (radians) -> the surface's samples for that frame, on
            ``rest_joints``' device (a pose-independent surface may return the same ones).
        rest_joints: (J, 3) rest joints of the subject's shape, metres.
        parents: (J,) the skeleton's parent indices.
        canonical_pose: (72,) axis-angle of the canonical space the samples are in, radians.
        config: the settings (default :class:`~scanimate.config.RefitConfig`).
        prior: the pose prior (default: the shipped one).
    """

    def __init__(self, samples_for: Callable[[np.ndarray], SkinnedSamples], rest_joints: Tensor,
                 parents: Sequence[int] | np.ndarray, canonical_pose: Tensor,
                 config: RefitConfig | None = None, prior: PosePrior | None = None) -> None:
        self.samples_for = samples_for
        self.cfg = config or RefitConfig()
        self.prior = prior or PosePrior.load()
        self.rest = torch.as_tensor(rest_joints).to(torch.float32)
        self.device = self.rest.device
        lo, hi = joint_limits()
        self.lo = torch.as_tensor(lo, dtype=torch.float32, device=self.device)
        self.hi = torch.as_tensor(hi, dtype=torch.float32, device=self.device)
        self.parents = parents
        self.canonical_pose = torch.as_tensor(canonical_pose, dtype=torch.float32).to(self.device)

    def _target(self, scan) -> E.ScanTarget:
        v = np.asarray(scan.vertices, dtype=np.float64)
        n = vertex_normals(v, np.asarray(scan.faces))
        rng = np.random.default_rng(self.cfg.seed)
        keep = np.sort(rng.choice(len(v), min(len(v), self.cfg.scan_pool), replace=False))
        return E.ScanTarget.build(v[keep], n[keep])

    def energy(self, samples: SkinnedSamples, target: E.ScanTarget, scan_pts: Tensor,
               pose: Tensor, transl: Tensor, start: Tensor, rest: Tensor | None = None
               ) -> tuple[Tensor, Tensor]:
        """(1,) energy of the (1, 72) ``pose`` and (1, 3) ``transl`` against ``target`` and the
        (P, 3) ``scan_pts``, and (1,) median scan-to-surface distance (m, no gradient);
        ``start``: the (1, 72) pose the stay term pulls towards; ``rest``: (J, 3) rest joints
        in place of the refiner's (a skeleton being fitted)."""
        cfg = self.cfg
        world, normals = pose_samples(samples, pose, transl,
                                      self.rest if rest is None else rest, self.parents,
                                      self.canonical_pose)
        to_scan, _, _ = E.body_to_scan(world, target, cfg.sigma, 1.0)
        to_surface, median, _ = E.scan_to_body(world, normals, scan_pts, cfg.sigma)
        stay = ((pose - start)[:, 3:] ** 2).sum(dim=1)
        total = (to_scan + to_surface + cfg.w_prior * self.prior.penalty(pose)
                 + cfg.w_limits * limit_penalty(pose, self.lo, self.hi) + cfg.w_stay * stay)
        return total, median

    def refine(self, scan, pose: np.ndarray, transl: np.ndarray,
               samples: SkinnedSamples | None = None,
               samples_for: Callable[[np.ndarray], SkinnedSamples] | None = None
               ) -> RefineResult:
        """Refine one frame: ``scan`` (a mesh with ``vertices`` (V, 3) and ``faces``) in world
        space (metres), the starting (72,) ``pose`` (radians) and (3,) ``transl`` (metres);
        ``samples``: the surface's samples for the frame at that pose, drawn beforehand
        (default: ``samples_for(pose)``). ``passes`` times: the surface drawn at the pose so
        far (the first pass: ``samples``), then ``iterations`` Adam steps from that pose, kept
        when they lower the energy. Refinements of different frames may run in threads of
        their own at the same time (each on one CPU thread). ``samples_for``: this frame's
        own drawer of the surface, instead of the refiner's (a surface that sees the frame's
        recent motion)."""
        t0 = time.perf_counter()
        out = self._refine(self._target(scan), pose, transl, samples, samples_for)
        out.seconds = time.perf_counter() - t0  # the scan's target points included
        return out

    def _refine(self, target: E.ScanTarget, pose: np.ndarray, transl: np.ndarray,
                samples: SkinnedSamples | None,
                samples_for: Callable[[np.ndarray], SkinnedSamples] | None = None
                ) -> RefineResult:
        """:meth:`refine` against a scan's target points, built once by the caller."""
        t0 = time.perf_counter()
        before, kept = None, False
        draw = samples_for or self.samples_for
        for k in range(max(1, self.cfg.passes)):
            if k > 0 or samples is None:
                samples = draw(np.asarray(pose, dtype=np.float32))
            out = self._one_pass(target, pose, transl, samples)
            before = out.before_mm if before is None else before
            kept = kept or out.kept
            pose, transl = out.pose, out.transl
        return RefineResult(out.pose, out.transl, before, out.after_mm, kept,
                            time.perf_counter() - t0, out.energy)

    def refine_best(self, scan, starts: Sequence[tuple[np.ndarray, np.ndarray]],
                    samples_for: Callable[[np.ndarray], SkinnedSamples] | None = None
                    ) -> RefineResult:
        """:meth:`refine` from each (72,) pose and (3,) translation of ``starts`` in turn; the
        result of least energy (its ``start``: the index of its start; ``before_mm``: the
        first start's; ``seconds``: all of them; ``samples_for`` as :meth:`refine` takes)."""
        if not starts:
            raise ValueError("no starting pose")
        t0 = time.perf_counter()
        target = self._target(scan)  # once for every start
        results = [self._refine(target, p, t, None, samples_for) for p, t in starts]
        k = min(range(len(results)), key=lambda i: results[i].energy)
        best = results[k]
        return RefineResult(best.pose, best.transl, results[0].before_mm, best.after_mm,
                            best.kept, time.perf_counter() - t0, best.energy, k)

    def _one_pass(self, target: E.ScanTarget, pose: np.ndarray, transl: np.ndarray,
                  samples: SkinnedSamples) -> RefineResult:
        """One pass of :meth:`refine` from ``pose`` and ``transl`` with ``samples``."""
        t0 = time.perf_counter()
        cfg, dev = self.cfg, self.device
        points = torch.as_tensor(target.points, device=dev)
        rng = np.random.default_rng(cfg.seed + 1)
        fixed = _draw(points, cfg.scan_points, rng)
        start = torch.as_tensor(np.asarray(pose, dtype=np.float32), device=dev)[None]
        start_t = torch.as_tensor(np.asarray(transl, dtype=np.float32), device=dev)[None]
        p = start.clone().requires_grad_(True)
        t = start_t.clone().requires_grad_(True)
        opt = torch.optim.Adam([{"params": [p], "lr": cfg.lr},
                                {"params": [t], "lr": cfg.lr_transl}])
        base = [cfg.lr, cfg.lr_transl]
        with _one_thread_on_cpu(dev):
            for it in range(cfg.iterations):
                _decay(opt, base, it, cfg.iterations, cfg.lr_final)
                loss, _ = self.energy(samples, target, _draw(points, cfg.scan_points, rng), p,
                                      t, start)
                opt.zero_grad(set_to_none=True)
                loss.sum().backward()
                opt.step()
            with torch.no_grad():
                e0, m0 = self.energy(samples, target, fixed, start, start_t, start)
                e1, m1 = self.energy(samples, target, fixed, p, t, start)
        kept = bool(e1.item() < e0.item())
        if kept:
            out_p = p.detach()[0].cpu().numpy().astype(np.float64)
            out_t = t.detach()[0].cpu().numpy().astype(np.float64)
        else:  # the start exactly as given
            out_p = np.array(pose, dtype=np.float64).reshape(-1)
            out_t = np.array(transl, dtype=np.float64).reshape(-1)
        return RefineResult(out_p, out_t, 1000.0 * float(m0.item()),
                            1000.0 * float((m1 if kept else m0).item()), kept,
                            time.perf_counter() - t0, float((e1 if kept else e0).item()))


@dataclass
class SkeletonFrame:
    """One frame of a skeleton fit (:func:`refine_skeleton`): its scan (vertices (V, 3)
    metres, faces), the surface's samples for it, and its (72,) pose (radians) and (3,)
    translation (metres) to start from."""

    scan: object
    samples: SkinnedSamples
    pose: np.ndarray
    transl: np.ndarray


@dataclass
class SkeletonResult:
    """A skeleton fit: the (K,) shape correction (betas; the start's when the fit did not lower
    the energy, ``kept`` False), the frames' mean energy before and after (on fixed draws of
    scan points), how far the rest joints moved (mm, mean over joints) and seconds."""

    shape: np.ndarray
    kept: bool
    energy_before: float
    energy_after: float
    joints_moved_mm: float
    seconds: float

    def to_json(self) -> dict:
        return {"kept": self.kept, "energy_before": round(self.energy_before, 6),
                "energy_after": round(self.energy_after, 6),
                "joints_moved_mm": round(self.joints_moved_mm, 3),
                "seconds": round(self.seconds, 3)}


def refine_skeleton(refiner: SurfaceRefiner, frames: Sequence[SkeletonFrame],
                    base_joints: Tensor, shape_joints: Tensor, shape: np.ndarray,
                    betas_std: np.ndarray | None, iterations: int, points: int, lr: float,
                    stay: float) -> SkeletonResult:
    """Fit the rest joints that skin a surface to several frames at once: a shape correction s
    (K,) shared by the frames moves the joints to ``base_joints + sum_k s_k shape_joints[k]``
    (J(betas) is linear in the betas), optimised together with each frame's pose and
    translation under ``refiner``'s energy (the frames' mean) plus ``stay`` times
    sum_k (s_k / std_k)^2. The frames' surfaces are held fixed in canonical space, so only
    where the joints sit inside them moves. Kept only when it lowers that total on fixed draws
    of scan points; the poses found on the way are not returned (each frame is refined again
    with the new joints).

    Args:
        base_joints: (J, 3) rest joints at zero correction, metres.
        shape_joints: (K, J, 3) the rest joints' change per unit of each beta, metres.
        shape: (K,) correction to start from; betas_std: (K,) spread of each beta (None: 1).
        iterations: Adam steps; points: scan points per frame and step.
    """
    t0 = time.perf_counter()
    cfg, dev = refiner.cfg, refiner.device
    base = torch.as_tensor(base_joints, dtype=torch.float32, device=dev)
    basis = torch.as_tensor(shape_joints, dtype=torch.float32, device=dev)
    std = torch.ones(len(basis), device=dev) if betas_std is None else torch.as_tensor(
        np.asarray(betas_std), dtype=torch.float32, device=dev)
    targets = [refiner._target(f.scan) for f in frames]
    pools = [torch.as_tensor(t.points, dtype=torch.float32, device=dev) for t in targets]
    rng = np.random.default_rng(cfg.seed + 2)
    fixed = [_draw(p, points, rng) for p in pools]
    starts = torch.as_tensor(np.stack([f.pose for f in frames]), dtype=torch.float32,
                             device=dev)
    starts_t = torch.as_tensor(np.stack([f.transl for f in frames]), dtype=torch.float32,
                               device=dev)
    s0 = torch.as_tensor(np.asarray(shape), dtype=torch.float32, device=dev)

    def joints(s: Tensor) -> Tensor:
        return base + torch.einsum("k,kjc->jc", s, basis)

    def total(s: Tensor, poses: Tensor, transl: Tensor, scan_pts: Sequence[Tensor]) -> Tensor:
        rest = joints(s)
        terms = [refiner.energy(f.samples, t, pts, poses[i:i + 1], transl[i:i + 1],
                                starts[i:i + 1], rest)[0]
                 for i, (f, t, pts) in enumerate(zip(frames, targets, scan_pts, strict=True))]
        return torch.cat(terms).mean() + stay * ((s / std) ** 2).sum()

    s = s0.clone().requires_grad_(True)
    p = starts.clone().requires_grad_(True)
    t = starts_t.clone().requires_grad_(True)
    opt = torch.optim.Adam([{"params": [s], "lr": lr}, {"params": [p], "lr": cfg.lr},
                            {"params": [t], "lr": cfg.lr_transl}])
    base_lr = [lr, cfg.lr, cfg.lr_transl]
    for it in range(iterations):
        _decay(opt, base_lr, it, iterations, cfg.lr_final)
        loss = total(s, p, t, [_draw(pool, points, rng) for pool in pools])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        e0 = float(total(s0, starts, starts_t, fixed).item())
        e1 = float(total(s.detach(), p.detach(), t.detach(), fixed).item())
        kept = e1 < e0
        found = s.detach() if kept else s0
        moved = (joints(found) - joints(s0)).norm(dim=-1).mean().item()
    return SkeletonResult(found.cpu().numpy().astype(np.float64), kept, e0, e1 if kept else e0,
                          1000.0 * moved, time.perf_counter() - t0)
