"""Stage 3: the pose-conditioned implicit surface f(x, p(x)) in canonical space
(METHOD.md section 4). The skinning nets are frozen; only kept triangles of the canonical scans
are sampled.

Units: the SDF works in normalised coordinates x_n = (x - centre) / scale with one isotropic
``scale`` (so distances stay distances): f in metres = scale * f_n. Negative inside.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import torch
from torch import Tensor, nn

from scanimate.body.skeleton import HAND_FOOT_JOINTS
from scanimate.mesh.distance import MeshDistance
from scanimate.nets.pose_encoding import (
    GlobalPoseEncoding,
    LocalPoseEncoding,
    joint_rotation_features,
)
from scanimate.nets.sdf import SDFNet, SDFNetConfig, spatial_gradient
from scanimate.train.loop import (
    adam_with_decays,
    iteration_rows,
    optimizer_step,
    seeded_generator,
)
from scanimate.train.scan_data import face_areas


@dataclass
class GeometryConfig:
    """Geometry stage settings (paper defaults unless marked)."""

    net: SDFNetConfig = field(default_factory=SDFNetConfig)
    pose_encoding: str = "local"
    """"local" (masked by M^T g^c(x)) or "global" (the full 92-vector; ablation)."""
    iterations: int = 10000
    """Not stated in the paper; our default for the paper preset."""
    batch_frames: int = 4
    surface_points: int = 5000
    box_points: int = 2000
    perturbed_points: int = 10000
    perturb_sigma: float = 0.1
    """Std of the perturbation around the surface, metres."""
    normal_weight: float = 1.0
    """Weight of the normal term inside E_LS."""
    igr: float = 1.0
    offsurface: float = 0.1
    offsurface_alpha: float = 100.0
    """E_O = exp(-alpha |f_n|) on the box points."""
    lr: float = 0.001
    lr_milestones: tuple[float, ...] = (0.5, 0.75)
    lr_gamma: float = 0.1
    box_margin: float = 0.15
    """The canonical box is the canonical body's box grown by this fraction per side."""
    prior: str = "none"
    """"none" (paper): f learns the whole surface from its initial sphere. "body" (impl): f is
    the minimal canonical body's signed distance plus a learned correction that starts at 0
    (:mod:`scanimate.mesh.distance`), so the hands, feet and face start exact."""
    replace_hands_feet: bool = False
    """METHOD.md section 3, optional (impl): the canonical scans' hands and feet, which
    scanners capture badly, are swapped for the minimal body's before sampling."""


@dataclass
class CanonicalSamples:
    """Kept triangles of one canonical scan, ready for area-weighted sampling.

    Attributes:
        corners: (F, 3, 3) triangle corners, canonical space.
        normals: (F, 3) unit face normals.
        areas: (F,) areas (m^2).
        features: (23, 4) pose features of the scan's pose.
        corner_colors: (F, 3, 3) RGB in [0, 1] at the corners, or None.
    """

    corners: Tensor
    normals: Tensor
    areas: Tensor
    features: Tensor
    corner_colors: Tensor | None = None


def canonical_samples(vertices: Tensor, faces: Tensor, keep: Tensor, pose: Tensor,
                      colors: Tensor | None = None) -> CanonicalSamples:
    """Prepare one canonical scan (vertices (N,3), faces (F,3), keep (F,), pose (72,),
    optional per-vertex colours (N,3))."""
    f = faces[keep]
    corners = vertices[f]
    n = torch.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0], dim=-1)
    return CanonicalSamples(corners, torch.nn.functional.normalize(n, dim=-1),
                            face_areas(vertices, f),
                            joint_rotation_features(pose[None].float())[0],
                            None if colors is None else colors[f])


def _barycentric_samples(s: CanonicalSamples, n: int, g: torch.Generator
                         ) -> tuple[Tensor, Tensor]:
    """Area-weighted triangle indices (n,) and barycentric weights (n, 3)."""
    tri = torch.multinomial(s.areas, n, replacement=True, generator=g)
    u = torch.rand(n, 2, generator=g)
    flip = u.sum(1) > 1
    u[flip] = 1 - u[flip]
    return tri, torch.stack([1 - u[:, 0] - u[:, 1], u[:, 0], u[:, 1]], dim=1)


def sample_triangles(s: CanonicalSamples, n: int, g: torch.Generator) -> tuple[Tensor, Tensor]:
    """(n, 3) points uniformly on the kept surface and their (n, 3) face normals."""
    tri, bary = _barycentric_samples(s, n, g)
    return (s.corners[tri] * bary[..., None]).sum(1), s.normals[tri]


def sample_colored(s: CanonicalSamples, n: int, g: torch.Generator) -> tuple[Tensor, Tensor]:
    """(n, 3) points on the kept surface and their (n, 3) interpolated scan colours."""
    if s.corner_colors is None:
        raise ValueError("this scan has no colours")
    tri, bary = _barycentric_samples(s, n, g)
    return (s.corners[tri] * bary[..., None]).sum(1), (s.corner_colors[tri] *
                                                        bary[..., None]).sum(1)


def hand_foot_vertices(weights: Tensor, threshold: float = 0.5) -> Tensor:
    """(V, 24) skinning weights -> (V,) True where the hand and foot joints carry more than
    ``threshold`` of the weight."""
    return weights[:, list(HAND_FOOT_JOINTS)].sum(-1) > threshold


def replace_hands_feet(scans: list[CanonicalSamples], body_vertices: Tensor, body_faces: Tensor,
                       body_region: Tensor) -> list[CanonicalSamples]:
    """Swap the canonical scans' hands and feet for the minimal body's.

    Args:
        scans: kept triangles of each canonical scan.
        body_vertices: (Vb, 3) canonical minimal body; body_faces: (Fb, 3);
        body_region: (Vb,) bool, the hand and foot vertices (:func:`hand_foot_vertices`).

    Returns:
        Per scan: its triangles whose centroid's nearest body vertex lies outside the region,
        plus the body triangles with all three corners inside it. Geometry only: no colours.
    """
    from scipy.spatial import cKDTree

    tree = cKDTree(body_vertices.double().numpy())
    part = canonical_samples(body_vertices, body_faces, body_region[body_faces].all(1),
                             torch.zeros(72))
    out = []
    for scan in scans:
        _, nearest = tree.query(scan.corners.mean(1).double().numpy(), k=1)
        keep = ~body_region[torch.as_tensor(nearest, dtype=torch.int64)]
        out.append(CanonicalSamples(
            corners=torch.cat([scan.corners[keep], part.corners.to(scan.corners.dtype)]),
            normals=torch.cat([scan.normals[keep], part.normals.to(scan.normals.dtype)]),
            areas=torch.cat([scan.areas[keep], part.areas.to(scan.areas.dtype)]),
            features=scan.features,
        ))
    return out


class GeometryModel(nn.Module):
    """f(x, p(x)) with its normalisation box and pose encoding; g^c is passed in, frozen.

    Args:
        canonical_body: (V, 3) canonical body (defines the box).
        cfg: settings.
        body_faces: (F, 3) the body's triangles; needed when ``cfg.prior == "body"``.
    """

    def __init__(self, canonical_body: Tensor, cfg: GeometryConfig | None = None,
                 body_faces: Tensor | np.ndarray | None = None):
        super().__init__()
        cfg = cfg or GeometryConfig()
        self.cfg = cfg
        if cfg.prior not in ("none", "body"):
            raise ValueError(f"geometry.prior must be 'none' or 'body', got {cfg.prior!r}")
        self.body_distance = None
        net_cfg = cfg.net
        if cfg.prior == "body":
            if body_faces is None:
                raise ValueError("geometry.prior 'body' needs the body's faces")
            # rebuilt from the body at construction, not saved in the state dict
            self.body_distance = MeshDistance(canonical_body, body_faces)
            net_cfg = replace(cfg.net, zero_output=True)
        lo, hi = canonical_body.amin(0), canonical_body.amax(0)
        size = hi - lo
        lo, hi = lo - cfg.box_margin * size, hi + cfg.box_margin * size
        self.register_buffer("box", torch.stack([lo, hi]).float())
        self.register_buffer("centre", (0.5 * (lo + hi)).float())
        self.register_buffer("scale", (0.5 * (hi - lo)).max().float())
        if cfg.pose_encoding == "local":
            self.pose_encoding = LocalPoseEncoding()
        elif cfg.pose_encoding == "global":
            self.pose_encoding = GlobalPoseEncoding()
        else:
            raise ValueError(f"pose_encoding must be 'local' or 'global', "
                             f"got {cfg.pose_encoding!r}")
        self.sdf_net = SDFNet(net_cfg)

    def normalize(self, x: Tensor) -> Tensor:
        return (x - self.centre) / self.scale

    def normalized_sdf(self, x_n: Tensor, cond: Tensor) -> tuple[Tensor, Tensor]:
        """f in normalised units at (B, N, 3) normalised points: (B, N, 1), and the (B, N, H)
        feature; the body's distance is added when the model has the body prior."""
        f, h = self.sdf_net(x_n, cond)
        if self.body_distance is not None:
            f = f + self.body_distance(self.centre + self.scale * x_n)[..., None] / self.scale
        return f, h

    def normalized_gradient(self, x_n: Tensor, cond: Tensor, create_graph: bool = True
                            ) -> tuple[Tensor, Tensor]:
        """f (B, N, 1) and df/dx_n (B, N, 3) in normalised units, ``cond`` held fixed."""
        return spatial_gradient(lambda p: self.normalized_sdf(p, cond)[0], x_n.detach(),
                                create_graph)

    def condition(self, x: Tensor, features: Tensor, forward_net: nn.Module) -> Tensor:
        """(B, N, 92) pose encoding of canonical points (B, N, 3) for (B, 23, 4) features."""
        with torch.no_grad():
            w = forward_net(x)
        return self.pose_encoding(w, features)

    def sdf(self, x: Tensor, features: Tensor, forward_net: nn.Module) -> Tensor:
        """Signed distance in metres at (B, N, 3) canonical points -> (B, N)."""
        cond = self.condition(x, features, forward_net)
        return self.normalized_sdf(self.normalize(x), cond)[0][..., 0] * self.scale

    def sdf_with_feature(self, x: Tensor, features: Tensor, forward_net: nn.Module
                         ) -> tuple[Tensor, Tensor]:
        """(B, N) metres and the (B, N, H) second-to-last activation (for the colour net)."""
        cond = self.condition(x, features, forward_net)
        f, h = self.normalized_sdf(self.normalize(x), cond)
        return f[..., 0] * self.scale, h


def geometry_losses(model: GeometryModel, forward_net: nn.Module, surface: Tensor,
                    normals: Tensor, box_pts: Tensor, perturbed: Tensor, features: Tensor
                    ) -> dict[str, Tensor]:
    """E_LS (value + normal), E_IGR (eikonal) and E_O for one batch, normalised units.

    Args:
        surface, normals: (B, Ns, 3) canonical scan points and their unit normals.
        box_pts: (B, Nb, 3) uniform in the box; perturbed: (B, Np, 3) near the surface.
        features: (B, 23, 4) pose features of each frame.
    """
    cfg = model.cfg
    pts = torch.cat([surface, box_pts, perturbed], dim=1)
    cond = model.condition(pts, features, forward_net)  # held fixed: partial derivative in x
    f, grad = model.normalized_gradient(model.normalize(pts), cond, create_graph=True)
    f = f[..., 0]
    ns, nb = surface.shape[1], box_pts.shape[1]
    f_s, g_s = f[:, :ns], grad[:, :ns]
    terms = {
        "surface": f_s.abs().mean(),
        "normal": (g_s - normals).norm(dim=-1).mean(),
        "eikonal": (grad[:, ns:].norm(dim=-1) - 1.0).pow(2).mean(),
        "offsurface": torch.exp(-cfg.offsurface_alpha * f[:, ns:ns + nb].abs()).mean(),
    }
    return terms


def total_geometry_loss(terms: dict[str, Tensor], cfg: GeometryConfig) -> Tensor:
    return (terms["surface"] + cfg.normal_weight * terms["normal"] + cfg.igr * terms["eikonal"]
            + cfg.offsurface * terms["offsurface"])


def make_geometry_batch(scans: list[CanonicalSamples], body_corners: CanonicalSamples,
                        box: Tensor, cfg: GeometryConfig, seed: int, iteration: int,
                        rows: np.ndarray) -> tuple[Tensor, ...]:
    """Samples of one iteration; each frame's depend only on (seed, iteration, frame)."""
    surf, nrm, boxp, pert, feats = [], [], [], [], []
    half = cfg.perturbed_points // 2
    for r in rows:
        g = seeded_generator(seed, iteration, int(r))
        s = scans[int(r)]
        p, n = sample_triangles(s, cfg.surface_points, g)
        surf.append(p)
        nrm.append(n)
        boxp.append(box[0] + torch.rand(cfg.box_points, 3, generator=g) * (box[1] - box[0]))
        near_scan, _ = sample_triangles(s, half, g)
        near_body, _ = sample_triangles(body_corners, cfg.perturbed_points - half, g)
        near = torch.cat([near_scan, near_body])
        pert.append(near + cfg.perturb_sigma * torch.randn(near.shape, generator=g))
        feats.append(s.features)
    return tuple(torch.stack(x) for x in (surf, nrm, boxp, pert, feats))


def train_geometry(model: GeometryModel, forward_net: nn.Module, scans: list[CanonicalSamples],
                   body: CanonicalSamples, cfg: GeometryConfig, seed: int = 0,
                   start_iteration: int = 0, optimizer_state: dict | None = None,
                   on_step: Callable[[int, int, dict[str, float]], None] | None = None,
                   checkpoint: Callable[[int, dict], None] | None = None,
                   checkpoint_every: int = 0) -> dict[str, float]:
    """Train f with g^c frozen; returns the last iteration's loss terms."""
    device = model.box.device
    forward_net.requires_grad_(False)
    total = max(1, cfg.iterations)
    opt, sched = adam_with_decays(model.sdf_net.parameters(), cfg.lr, total, cfg.lr_milestones,
                                  cfg.lr_gamma, optimizer_state)
    box = model.box.cpu()
    last: dict[str, float] = {}
    for it in range(start_iteration, total):
        rows = iteration_rows(seed, it, len(scans), cfg.batch_frames)
        batch = [t.to(device) for t in
                 make_geometry_batch(scans, body, box, cfg, seed, it, rows)]
        terms = geometry_losses(model, forward_net, *batch)
        loss = total_geometry_loss(terms, cfg)
        last = optimizer_step(loss, {**terms, "total": loss}, model.sdf_net, opt, sched, it, total,
                              on_step, checkpoint, checkpoint_every)
    return last
