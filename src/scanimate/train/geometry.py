"""Stage 3: training the pose-conditioned implicit surface f(x, p(x)) in canonical space
(docs/method.md#geometry-losses; the model is :class:`scanimate.models.geometry.GeometryModel`). The
skinning nets are frozen; only kept triangles of the canonical scans are sampled. The losses
work in f's normalised units.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor, nn

from scanimate.body.skeleton import HAND_FOOT_JOINTS
from scanimate.body.weight_field import LEFT_LEG_JOINTS, RIGHT_LEG_JOINTS
from scanimate.config import GeometryConfig
from scanimate.mesh.normals import face_areas_torch, face_normals_torch
from scanimate.mesh.sampling import sample_faces_torch
from scanimate.models.geometry import GeometryModel
from scanimate.nets.mlp import POINT_CHUNK, matmul_precision
from scanimate.nets.pose_encoding import joint_rotation_features
from scanimate.train.loop import (
    adam_with_decays,
    iteration_rows,
    iteration_share,
    optimizer_step,
    seeded_generator,
    staged,
)

if TYPE_CHECKING:
    from scanimate.train.pose_refine import PoseRefiner

@dataclass
class CanonicalSamples:
    """Kept triangles of one canonical scan, ready for area-weighted sampling.

    Attributes:
        corners: (F, 3, 3) triangle corners, canonical space.
        normals: (F, 3) unit face normals.
        areas: (F,) areas (m^2).
        features: (23, 4) pose features of the scan's pose.
        corner_colors: (F, 3, 3) RGB in [0, 1] at the corners, or None.
        motion: (L, 99) the frame's recent motion when the surface sees it
            (``geometry.motion_lags``), else None.
        near_points: (K, 3) canonical points beside the kept surface and near_values: (K,)
            their signed distance to it (metres, negative inside) when the near-surface term
            is on (:func:`near_surface_bank`), else None.
        gap: (F,) bool, the triangles between the legs (:func:`gap_triangles`) when a share
            of the surface points is drawn there (``geometry.gap_share``) and the scan has
            some, else None.
    """

    corners: Tensor
    normals: Tensor
    areas: Tensor
    features: Tensor
    corner_colors: Tensor | None = None
    motion: Tensor | None = None
    near_points: Tensor | None = None
    near_values: Tensor | None = None
    gap: Tensor | None = None


def canonical_samples(vertices: Tensor, faces: Tensor, keep: Tensor, pose: Tensor,
                      colors: Tensor | None = None, motion: Tensor | None = None
                      ) -> CanonicalSamples:
    """Prepare one canonical scan (vertices (N,3), faces (F,3), keep (F,), pose (72,),
    optional per-vertex colours (N,3) and (L, 99) recent motion)."""
    f = faces[keep]
    corners = vertices[f]
    return CanonicalSamples(corners, face_normals_torch(vertices, f, unit=True),
                            face_areas_torch(vertices, f),
                            joint_rotation_features(pose[None].float())[0],
                            None if colors is None else colors[f], motion)


def sample_triangles(s: CanonicalSamples, n: int, g: torch.Generator,
                     only: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """(n, 3) points uniformly on the kept surface (on its triangles where the (F,) bool
    ``only`` is set, when given) and their (n, 3) face normals."""
    weights = s.areas if only is None else s.areas * only.to(s.areas.dtype)
    tri, bary = sample_faces_torch(weights, n, g)
    return (s.corners[tri] * bary[..., None]).sum(1), s.normals[tri]


def gap_triangles(weights: Tensor, threshold: float) -> Tensor:
    """Which triangles lie between the legs (docs/method.md#cloth-between-the-legs-sampled-more).

    Args:
        weights: (F, 24) forward skinning weights at the triangles' centres (SMPL order).
        threshold: the least summed weight of each leg's joints (hip, knee, ankle, foot).

    Returns:
        (F,) bool: both legs' weights are at least ``threshold``, so the cloth there moves
        with both legs, as cloth that bridges them does.
    """
    left = weights[:, list(LEFT_LEG_JOINTS)].sum(1)
    right = weights[:, list(RIGHT_LEG_JOINTS)].sum(1)
    return torch.minimum(left, right) >= threshold


def with_gap(scans: Sequence[CanonicalSamples], cfg: GeometryConfig,
             forward_weights: Callable[[Tensor], Tensor]) -> list[CanonicalSamples]:
    """``scans`` each with its :func:`gap_triangles` (``forward_weights``: (N, 3) canonical
    points to their (N, 24) weights, g^c's) when ``cfg.gap_share`` > 0, or None where a scan
    has none; else as they are."""
    if cfg.gap_share <= 0:
        return list(scans)
    out = []
    for s in scans:
        with torch.no_grad():
            w = forward_weights(s.corners.detach().mean(dim=1)).float().cpu()
        gap = gap_triangles(w, cfg.gap_threshold)
        out.append(replace(s, gap=gap if bool(gap.any()) else None))
    return out


def sample_colored(s: CanonicalSamples, n: int, g: torch.Generator) -> tuple[Tensor, Tensor]:
    """(n, 3) points on the kept surface and their (n, 3) interpolated scan colours."""
    if s.corner_colors is None:
        raise ValueError("this scan has no colours")
    tri, bary = sample_faces_torch(s.areas, n, g)
    return (s.corners[tri] * bary[..., None]).sum(1), (s.corner_colors[tri] *
                                                        bary[..., None]).sum(1)


def near_surface_bank(s: CanonicalSamples, n: int, band: float, g: torch.Generator,
                      closest: float = 0.7) -> tuple[Tensor, Tensor]:
    """Points beside one canonical scan with their signed distance to it
    (docs/method.md#near-surface-distances).

    ``n`` points x = p + t n_p are drawn with p uniform on the kept surface, n_p its face's
    unit normal and t uniform in [-band, band] (metres). The scan is the closest surface to x
    when its exact unsigned distance d is at least ``closest`` |t| (else the offset crossed
    another part of the scan, a fold, a thin sheet, the other side of an arm, and x's side is
    unknown: such points are dropped). The sign is the side of the offset: that of t.

    Returns:
        (K, 3) points (K <= n) and their (K,) signed distances (metres, negative inside).
    """
    from scanimate.mesh.distance import closest_points

    p, normal = sample_triangles(s, n, g)
    t = (2.0 * torch.rand(n, generator=g) - 1.0) * band
    x = (p + t[:, None] * normal).detach()
    corners = s.corners.detach().reshape(-1, 3).double().cpu().numpy()
    faces = np.arange(len(corners)).reshape(-1, 3)
    d = torch.as_tensor(closest_points(x.double().cpu().numpy(), corners, faces)[0],
                        dtype=x.dtype)
    ok = d >= closest * t.abs()
    return x[ok], (torch.sign(t) * d)[ok]


def with_near_surface(scans: Sequence[CanonicalSamples], cfg: GeometryConfig, seed: int
                      ) -> list[CanonicalSamples]:
    """``scans`` each with its bank of :func:`near_surface_bank` (``cfg.near_surface_points``
    times 10 drawn, seeded by ``seed`` and the row, not the iteration), when the term is on;
    else as they are."""
    if cfg.near_surface <= 0:
        return list(scans)
    out = []
    for r, s in enumerate(scans):
        x, v = near_surface_bank(s, 10 * cfg.near_surface_points, cfg.near_surface_band,
                                 seeded_generator(seed, r, 0, 0))
        out.append(replace(s, near_points=x, near_values=v))
    return out


def near_surface_batch(scans: Sequence[CanonicalSamples] | Mapping[int, CanonicalSamples],
                       cfg: GeometryConfig, seed: int, iteration: int, rows: np.ndarray
                       ) -> tuple[Tensor, Tensor] | None:
    """The iteration's near-surface points (B, cfg.near_surface_points, 3) and signed
    distances (B, cfg.near_surface_points) (metres), drawn from the rows' banks; None when the
    term is off or a row has no bank (a frame whose pose moves with f)."""
    if cfg.near_surface <= 0 or any(scans[int(r)].near_points is None for r in rows):
        return None
    pts, vals = [], []
    for r in rows:
        s = scans[int(r)]
        g = seeded_generator(seed, iteration, int(r), 1)
        pick = torch.randint(len(s.near_points), (cfg.near_surface_points,), generator=g)
        pts.append(s.near_points[pick])
        vals.append(s.near_values[pick])
    return torch.stack(pts), torch.stack(vals)


def hand_foot_vertices(weights: Tensor, threshold: float = 0.5) -> Tensor:
    """(V, 24) skinning weights -> (V,) True where the hand and foot joints carry more than
    ``threshold`` of the weight."""
    return weights[:, list(HAND_FOOT_JOINTS)].sum(-1) > threshold


def outside_hands_feet(corners: Tensor, body_vertices: Tensor, body_region: Tensor
                       ) -> Tensor:
    """(F,) bool: the canonical triangles (F, 3, 3) whose centroid's nearest vertex of the
    canonical minimal body (Vb, 3) lies outside ``body_region`` (Vb,) (the hands and feet)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(body_vertices.double().numpy())
    _, nearest = tree.query(corners.detach().mean(1).double().cpu().numpy(), k=1)
    return ~body_region[torch.as_tensor(nearest, dtype=torch.int64)]


def hands_feet_part(body_vertices: Tensor, body_faces: Tensor, body_region: Tensor
                    ) -> CanonicalSamples:
    """The minimal body's triangles with all three corners in ``body_region``."""
    return canonical_samples(body_vertices, body_faces, body_region[body_faces].all(1),
                             torch.zeros(72))


def replace_hands_feet(scans: list[CanonicalSamples], body_vertices: Tensor, body_faces: Tensor,
                       body_region: Tensor) -> list[CanonicalSamples]:
    """Swap the canonical scans' hands and feet for the minimal body's.

    Args:
        scans: kept triangles of each canonical scan.
        body_vertices: (Vb, 3) canonical minimal body; body_faces: (Fb, 3);
        body_region: (Vb,) bool, the hand and foot vertices (:func:`hand_foot_vertices`).

    Returns:
        Per scan: its triangles whose centroid's nearest body vertex lies outside the region
        (:func:`outside_hands_feet`), plus the body triangles with all three corners inside
        it (:func:`hands_feet_part`). Geometry only: no colours.
    """
    part = hands_feet_part(body_vertices, body_faces, body_region)
    out = []
    for scan in scans:
        keep = outside_hands_feet(scan.corners, body_vertices, body_region)
        out.append(CanonicalSamples(
            corners=torch.cat([scan.corners[keep], part.corners.to(scan.corners.dtype)]),
            normals=torch.cat([scan.normals[keep], part.normals.to(scan.normals.dtype)]),
            areas=torch.cat([scan.areas[keep], part.areas.to(scan.areas.dtype)]),
            features=scan.features, motion=scan.motion,
        ))
    return out


def geometry_losses(model: GeometryModel, forward_net: nn.Module, surface: Tensor,
                    normals: Tensor, box_pts: Tensor, perturbed: Tensor, features: Tensor,
                    motion: Tensor | None = None,
                    near: tuple[Tensor, Tensor] | None = None) -> dict[str, Tensor]:
    """E_LS (value + normal), E_IGR (eikonal) and E_O for one batch, normalised units.

    Args:
        surface, normals: (B, Ns, 3) canonical scan points and their unit normals.
        box_pts: (B, Nb, 3) uniform in the box; perturbed: (B, Np, 3) near the surface.
        features: (B, 23, 4) pose features of each frame.
        motion: (B, L, 99) each frame's recent motion when the model sees it, else None.
        near: (B, Nn, 3) points beside each frame's scan and (B, Nn) their signed distances
            (metres; :func:`near_surface_batch`), or None; they add the term "near_surface",
            the mean |f - d| (normalised units), and take part in no other term.

    When ``surface`` carries a gradient (training poses being refined,
    :mod:`scanimate.train.pose_refine`) a term "pose_surface" is added: |f| at the surface
    points linearised with f's gradient, f + grad f . (x - x0), whose value is E_LS's value
    term and whose gradient reaches only the points (so the poses), not the net a second time.
    """
    cfg = model.cfg
    parts = [surface, box_pts, perturbed] + ([] if near is None else [near[0]])
    pts = torch.cat(parts, dim=1)
    # held fixed: partial derivative in x
    cond = model.condition(pts, features, forward_net, motion)
    f, grad = model.normalized_gradient(model.normalize(pts), cond, create_graph=True)
    f = f[..., 0]
    ns, nb, npert = surface.shape[1], box_pts.shape[1], perturbed.shape[1]
    f_s, g_s = f[:, :ns], grad[:, :ns]
    terms = {
        "surface": f_s.abs().mean(),
        "normal": (g_s - normals).norm(dim=-1).mean(),
        "eikonal": (grad[:, ns:ns + nb + npert].norm(dim=-1) - 1.0).pow(2).mean(),
        "offsurface": torch.exp(-cfg.offsurface_alpha * f[:, ns:ns + nb].abs()).mean(),
    }
    if near is not None:
        target = near[1].to(f.dtype) / model.scale
        terms["near_surface"] = (f[:, ns + nb + npert:] - target).abs().mean()
    if surface.requires_grad:
        x_n = model.normalize(surface)
        moved = ((x_n - x_n.detach()) * g_s.detach()).sum(-1)
        terms["pose_surface"] = (f_s.detach() + moved).abs().mean()
    return terms


def total_geometry_loss(terms: dict[str, Tensor], cfg: GeometryConfig) -> Tensor:
    """The weighted sum of the terms ("near_surface", when present, weighted
    ``cfg.near_surface``; while poses are refined, "pose_surface" and the corrections' pulls
    "pose_prior", each weighted 1)."""
    total = (terms["surface"] + cfg.normal_weight * terms["normal"] + cfg.igr * terms["eikonal"]
             + cfg.offsurface * terms["offsurface"])
    if "near_surface" in terms:
        total = total + cfg.near_surface * terms["near_surface"]
    for name in ("pose_surface", "pose_prior"):
        if name in terms:
            total = total + terms[name]
    return total


def make_geometry_batch(scans: Sequence[CanonicalSamples] | Mapping[int, CanonicalSamples],
                        body_corners: CanonicalSamples, box: Tensor, cfg: GeometryConfig,
                        seed: int, iteration: int, rows: np.ndarray) -> tuple[Tensor, ...]:
    """Samples of one iteration; each frame's depend only on (seed, iteration, frame) (and,
    while its pose is refined, on its correction). ``scans[r]`` is row r's samples.

    Returns surface points, normals, box points, perturbed points and pose features, stacked
    over the rows, and the rows' stacked (B, L, 99) motions when the scans carry them."""
    surf, nrm, boxp, pert, feats, motions = [], [], [], [], [], []
    half = cfg.perturbed_points // 2
    for r in rows:
        g = seeded_generator(seed, iteration, int(r))
        s = scans[int(r)]
        n_gap = 0
        if cfg.gap_share > 0 and s.gap is not None:
            n_gap = int(round(cfg.gap_share * cfg.surface_points))
        p, n = sample_triangles(s, cfg.surface_points - n_gap, g)
        if n_gap:  # a share of the points from the cloth between the legs
            p_gap, n_gap_normals = sample_triangles(s, n_gap, g, only=s.gap)
            p, n = torch.cat([p, p_gap]), torch.cat([n, n_gap_normals])
        surf.append(p)
        nrm.append(n)
        boxp.append(box[0] + torch.rand(cfg.box_points, 3, generator=g) * (box[1] - box[0]))
        near_scan, _ = sample_triangles(s, half, g)
        near_scan = near_scan.detach()  # the eikonal term does not move the poses
        near_body, _ = sample_triangles(body_corners, cfg.perturbed_points - half, g)
        near = torch.cat([near_scan, near_body])
        pert.append(near + cfg.perturb_sigma * torch.randn(near.shape, generator=g))
        feats.append(s.features)
        motions.append(s.motion)
    out = tuple(torch.stack(x) for x in (surf, nrm, boxp, pert, feats))
    if any(m is not None for m in motions):
        if any(m is None for m in motions):
            raise ValueError("some scans carry their recent motion and some do not")
        out = out + (torch.stack(motions),)
    return out


def train_geometry(model: GeometryModel, forward_net: nn.Module, scans: list[CanonicalSamples],
                   body: CanonicalSamples, cfg: GeometryConfig, seed: int = 0,
                   start_iteration: int = 0, optimizer_state: dict | None = None,
                   on_step: Callable[[int, int, dict[str, float]], None] | None = None,
                   checkpoint: Callable[[int, dict], None] | None = None,
                   checkpoint_every: int = 0, precision: torch.dtype | None = None,
                   read_every: int = 1, poses: PoseRefiner | None = None) -> dict[str, float]:
    """Train f with g^c frozen; returns the last iteration's loss terms. ``precision``: the
    nets' matrix products (:func:`scanimate.nets.mlp.matmul_precision`); the losses are read
    back every ``read_every`` steps (:func:`scanimate.train.loop.optimizer_step`).

    ``poses``: refine the training frames' poses with the surface
    (:mod:`scanimate.train.pose_refine`); from its start iteration on, a frame of the batch is
    sampled from its scan carried with its corrected pose, and the corrections step with f
    (method "gradient"), or at its "refit" rounds every frame's pose is refined for the
    avatar as it stands and the frames are sampled with those poses from then on (each
    round's figures appended to ``poses.rounds``)."""
    device = model.box.device
    forward_net.requires_grad_(False)
    total = max(1, cfg.iterations)
    opt, sched = adam_with_decays(model.sdf_net.parameters(), cfg.lr, total, cfg.lr_milestones,
                                  cfg.lr_gamma, None)
    module: nn.Module = model.sdf_net
    pose_start = total + 1
    if poses is not None:
        from scanimate.train.pose_refine import JointOptimizer

        opt = JointOptimizer(opt, poses.optimizer(), {"skeleton": poses.shape})
        module = nn.ModuleDict({"sdf": model.sdf_net, "poses": poses.corrections})
        pose_start = poses.start_iteration(total)
    refit_at = [] if poses is None else poses.refit_iterations(total)
    if refit_at:  # the "refit" method: the corrections move in rounds, not with f's steps
        pose_start = total + 1
    if optimizer_state is not None:
        opt.load_state_dict(optimizer_state["optimizer"])
        sched.load_state_dict(optimizer_state["scheduler"])
    if refit_at and start_iteration > refit_at[0]:  # resumed after a round: its poses
        scans = poses.all_samples()
    box = model.box.cpu()

    def forward_weights(x: Tensor) -> Tensor:  # (N, 3) canonical points -> (N, 24)
        return torch.cat([forward_net(c.to(device)[None])[0] for c in x.split(POINT_CHUNK)])

    scans = with_gap(with_near_surface(scans, cfg, seed), cfg, forward_weights)
    last: dict[str, float] = {}
    for it in range(start_iteration, total):
        if it in refit_at:
            poses.rounds.append({"iteration": it, **poses.refit_round(model, forward_net)})
            scans = with_gap(with_near_surface(poses.all_samples(), cfg, seed), cfg,
                             forward_weights)
        share = iteration_share(seed, it, len(scans), cfg.batch_frames)
        moving = it >= pose_start
        if poses is not None:
            opt.active = moving
            opt.rows = torch.as_tensor(iteration_rows(seed, it, len(scans), cfg.batch_frames))
        loss = logged = None  # an empty share computes nothing but joins the step
        if not share.empty:
            batch_scans: Sequence[CanonicalSamples] | Mapping[int, CanonicalSamples] = scans
            if moving:
                batch_scans = {int(r): poses.samples(int(r)) for r in share.rows}
            with torch.profiler.record_function("make_batch"):
                batch = [t.to(device) if t.requires_grad else staged(t, device) for t in
                         make_geometry_batch(batch_scans, body, box, cfg, seed, it,
                                             share.rows)]
                near = near_surface_batch(batch_scans, cfg, seed, it, share.rows)
                near = None if near is None else tuple(staged(t, device) for t in near)
            with torch.profiler.record_function("loss_terms"), matmul_precision(precision):
                terms = geometry_losses(model, forward_net, *batch, near=near)
            if moving:
                terms["pose_prior"] = poses.penalty(torch.as_tensor(share.rows))
            loss = total_geometry_loss(terms, cfg)
            logged = {**terms, "total": loss}
        values = optimizer_step(loss, logged, module, opt, sched, it, total, on_step,
                                checkpoint, checkpoint_every, share=share,
                                read_every=read_every)
        last = values or last
    return last
