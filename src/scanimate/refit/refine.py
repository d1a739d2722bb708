"""One frame's pose and translation refined so that the trained avatar meets its scan.

The energy is that of the body fit (:mod:`scanimate.fit.energy`) with the avatar's skinned
canonical surface in place of the naked body, and the clothes no longer a reason to weigh the
two sides of the scan differently:

* the avatar's points to the scan (point to plane of the nearest scan point) and the scan's
  points to the avatar's (both Geman-McClure with scale ``sigma``, both sides weighed alike);
* the fit's pose prior and joint limits (:mod:`scanimate.fit.prior`);
* a pull towards the starting pose (``w_stay``, per squared radian, root rotation excluded):
  the joints a scan barely shows (wrists, hands, toes) keep the fit's rotation.

The avatar's surface is extracted once, at the starting pose, and its points are held fixed
in canonical space while the pose moves. The refined pose is kept only when it lowers the
energy, measured on one fixed draw of scan points, against the start.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from scanimate.data.meshio import Mesh
from scanimate.fit import energy as E
from scanimate.fit.prior import PosePrior, joint_limits, limit_penalty
from scanimate.mesh.normals import vertex_normals
from scanimate.refit.surface import SkinnedSamples, pose_samples, sample_avatar_surface


@dataclass
class RefitConfig:
    """Settings of :func:`refit_frame` (distances in metres)."""

    avatar_points: int = 3000
    """Points drawn on the avatar's canonical surface (held for the whole optimisation)."""
    scan_points: int = 3000
    """Scan points drawn afresh each iteration for the scan-to-avatar term."""
    scan_pool: int = 30000
    """Scan vertices kept (spread at random) as the scan's target points."""
    iterations: int = 300
    lr: float = 0.015
    """Adam's step for the pose (radians)."""
    lr_transl: float = 0.01
    """Adam's step for the translation (metres)."""
    lr_final: float = 0.05
    """Share of both steps left at the last iteration (cosine decay; 1: constant)."""
    sigma: float = 0.005
    w_prior: float = 0.02
    w_limits: float = 1.0
    w_stay: float = 0.01
    resolution: int = 96
    """Cells per axis (about) of the canonical surface's extraction."""
    seed: int = 0

    def to_json(self) -> dict:
        return asdict(self)


@dataclass
class RefitResult:
    """One frame's refit: pose (72,) radians and transl (3,) metres (the start's when the
    refit did not lower the energy, ``kept`` False); the scan's median distance to the avatar
    (mm) at the start and at the end; seconds."""

    pose: np.ndarray
    transl: np.ndarray
    before_mm: float
    after_mm: float
    kept: bool
    seconds: float


class Refitter:
    """Refits frames with one avatar (see the module docstring).

    Args:
        avatar: a :class:`scanimate.animate.avatar.Avatar`.
        config: the settings.
        prior: the pose prior (default: the shipped one).
    """

    def __init__(self, avatar, config: RefitConfig | None = None,
                 prior: PosePrior | None = None) -> None:
        self.avatar = avatar
        self.cfg = config or RefitConfig()
        self.prior = prior or PosePrior.load()
        dev = avatar.device
        lo, hi = joint_limits()
        self.lo = torch.as_tensor(lo, dtype=torch.float32, device=dev)
        self.hi = torch.as_tensor(hi, dtype=torch.float32, device=dev)
        self.rest = avatar.rest_joints.to(dev, torch.float32)
        self.parents = avatar.subject.body.parents
        self.canonical_pose = avatar.canonical_pose.to(dev)

    def _target(self, scan: Mesh) -> E.ScanTarget:
        v = np.asarray(scan.vertices, dtype=np.float64)
        n = vertex_normals(v, np.asarray(scan.faces))
        rng = np.random.default_rng(self.cfg.seed)
        keep = np.sort(rng.choice(len(v), min(len(v), self.cfg.scan_pool), replace=False))
        return E.ScanTarget.build(v[keep], n[keep])

    def _energy(self, samples: SkinnedSamples, target: E.ScanTarget, scan_pts: torch.Tensor,
                pose: torch.Tensor, transl: torch.Tensor, start: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """(1,) energy and (1,) median scan-to-avatar distance (m, no gradient)."""
        cfg = self.cfg
        world, normals = pose_samples(samples, pose, transl, self.rest, self.parents,
                                      self.canonical_pose)
        to_scan, _, _ = E.body_to_scan(world, target, cfg.sigma, 1.0)
        to_avatar, median, _ = E.scan_to_body(world, normals, scan_pts, cfg.sigma)
        stay = ((pose - start)[:, 3:] ** 2).sum(dim=1)
        total = (to_scan + to_avatar + cfg.w_prior * self.prior.penalty(pose)
                 + cfg.w_limits * limit_penalty(pose, self.lo, self.hi) + cfg.w_stay * stay)
        return total, median

    def refit_frame(self, scan: Mesh, pose: np.ndarray, transl: np.ndarray) -> RefitResult:
        """Refine one frame: ``scan`` in world space (metres), the starting (72,) ``pose``
        (radians) and (3,) ``transl`` (metres)."""
        t0 = time.perf_counter()
        cfg, dev = self.cfg, self.avatar.device
        samples = sample_avatar_surface(self.avatar, pose, cfg.avatar_points, cfg.resolution,
                                        cfg.seed)
        target = self._target(scan)
        points = torch.as_tensor(target.points, device=dev)
        rng = np.random.default_rng(cfg.seed + 1)
        fixed = points[torch.as_tensor(rng.choice(len(points), min(len(points),
                                                                   cfg.scan_points),
                                                  replace=False), device=dev)]
        start = torch.as_tensor(np.asarray(pose, dtype=np.float32), device=dev)[None]
        start_t = torch.as_tensor(np.asarray(transl, dtype=np.float32), device=dev)[None]
        p = start.clone().requires_grad_(True)
        t = start_t.clone().requires_grad_(True)
        opt = torch.optim.Adam([{"params": [p], "lr": cfg.lr},
                                {"params": [t], "lr": cfg.lr_transl}])
        base = [cfg.lr, cfg.lr_transl]
        for it in range(cfg.iterations):
            share = cfg.lr_final + (1.0 - cfg.lr_final) * 0.5 * (
                1.0 + math.cos(math.pi * it / max(1, cfg.iterations - 1)))
            for group, lr in zip(opt.param_groups, base, strict=True):
                group["lr"] = lr * share
            pick = torch.as_tensor(rng.choice(len(points), min(len(points), cfg.scan_points),
                                              replace=False), device=dev)
            loss, _ = self._energy(samples, target, points[pick], p, t, start)
            opt.zero_grad(set_to_none=True)
            loss.sum().backward()
            opt.step()
        with torch.no_grad():
            e0, m0 = self._energy(samples, target, fixed, start, start_t, start)
            e1, m1 = self._energy(samples, target, fixed, p, t, start)
        kept = bool(e1.item() < e0.item())
        if kept:
            out_p = p.detach()[0].cpu().numpy().astype(np.float64)
            out_t = t.detach()[0].cpu().numpy().astype(np.float64)
        else:  # the start exactly as given
            out_p = np.array(pose, dtype=np.float64).reshape(-1)
            out_t = np.array(transl, dtype=np.float64).reshape(-1)
        return RefitResult(out_p, out_t, 1000.0 * float(m0.item()),
                           1000.0 * float((m1 if kept else m0).item()), kept,
                           time.perf_counter() - t0)
