"""The terms of the fitting energy, as small tensor functions.

The body is evaluated on a fixed subset of its vertices (:class:`FitBody`): joints come from the
shape through the regressor folded into the shape space (J(beta) = J_0 + (R S) beta), so posing
S points costs O(S), not O(V). Pose correctives are left out while fitting.

Data terms (clothing lies outside the body):

* :func:`body_to_scan`: each body point to its nearest scan point, split by the side of the
  scan it is on (along the scan normal): outside the scan costs ``outside`` times more than
  inside, under the clothes;
* :func:`scan_to_body`: each scan point to its nearest body point.

Both use the Geman-McClure function rho(r) = r^2 / (r^2 + sigma^2), so far-away cloth (a skirt)
pulls no harder than ``sigma`` allows. Correspondences are found without gradient (k-d trees)
and distances are differentiated through the body points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from pykdtree.kdtree import KDTree
from torch import Tensor

from scanimate.body import lbs
from scanimate.body.model import BodyModel


def geman_mcclure(sq: Tensor, sigma: float) -> Tensor:
    """rho = sq / (sq + sigma^2) of squared distances ``sq`` (any shape, m^2)."""
    return sq / (sq + sigma**2)


def spread_subset(points: np.ndarray, count: int, seed: int = 0) -> np.ndarray:
    """Indices of ``count`` points spread evenly over (N, 3) ``points`` (greedy farthest
    points from a seeded start)."""
    n = len(points)
    if count >= n:
        return np.arange(n)
    rng = np.random.default_rng(seed)
    chosen = np.empty(count, dtype=np.int64)
    chosen[0] = rng.integers(n)
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    for i in range(1, count):
        chosen[i] = int(np.argmax(dist))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[i]], axis=1))
    return np.sort(chosen)


@dataclass
class FitBody:
    """A body model reduced to ``S`` vertices for fitting.

    Attributes:
        index: (S,) indices into the full model's vertices.
        template: (S, 3) rest vertices; shapedirs: (S, 3, K); weights: (S, 24).
        normals: (S, 3) unit normals of the template at those vertices.
        joint_template: (24, 3) rest joints of the template; joint_shapedirs: (24, 3, K).
        parents: (24,) kinematic tree.
        betas_std: (K,) shape standard deviations.
    """

    index: np.ndarray
    template: Tensor
    shapedirs: Tensor
    weights: Tensor
    normals: Tensor
    joint_template: Tensor
    joint_shapedirs: Tensor
    parents: np.ndarray
    betas_std: np.ndarray

    @classmethod
    def from_model(cls, body: BodyModel, count: int = 2000, seed: int = 0) -> FitBody:
        """Pick ``count`` evenly spread vertices of ``body`` (the hand and face detail of a
        dense body is not needed to fit a scan)."""
        from scanimate.mesh.normals import vertex_normals

        index = spread_subset(np.asarray(body.v_template, dtype=np.float64), count, seed)
        normals = vertex_normals(np.asarray(body.v_template, dtype=np.float64), body.faces)
        reg = np.asarray(body.J_regressor, dtype=np.float64)
        joint_template = reg @ body.v_template
        joint_shapedirs = body.joint_shapedirs()
        f = torch.float32
        return cls(index, torch.as_tensor(body.v_template[index], dtype=f),
                   torch.as_tensor(body.shapedirs[index], dtype=f),
                   torch.as_tensor(body.weights[index], dtype=f),
                   torch.as_tensor(normals[index], dtype=f),
                   torch.as_tensor(joint_template, dtype=f),
                   torch.as_tensor(joint_shapedirs, dtype=f), np.asarray(body.parents),
                   np.asarray(body.betas_std, dtype=np.float64))

    @property
    def num_betas(self) -> int:
        return int(self.shapedirs.shape[2])

    def to(self, device: torch.device) -> FitBody:
        """A copy with the tensors on ``device``."""
        return FitBody(self.index, *(t.to(device) for t in (
            self.template, self.shapedirs, self.weights, self.normals, self.joint_template,
            self.joint_shapedirs)), self.parents, self.betas_std)

    def rest(self, betas: Tensor) -> tuple[Tensor, Tensor]:
        """(B, S, 3) rest points and (B, 24, 3) rest joints of (B, K) betas (metres)."""
        pts = self.template + torch.einsum("bk,sck->bsc", betas, self.shapedirs)
        joints = self.joint_template + torch.einsum("bk,jck->bjc", betas, self.joint_shapedirs)
        return pts, joints

    def pose(self, pose: Tensor, betas: Tensor, transl: Tensor
             ) -> tuple[Tensor, Tensor, Tensor]:
        """Posed points (B, S, 3), their unit normals (B, S, 3) and joints (B, 24, 3), world
        space, metres.

        Args:
            pose: (B, 72) axis-angle, radians; betas: (B, K); transl: (B, 3) metres.
        """
        rest_pts, rest_joints = self.rest(betas)
        transforms, joints = lbs.pose_transforms(pose, rest_joints, self.parents)
        pts = lbs.lbs(rest_pts, self.weights, transforms)
        normals = lbs.lbs_normals(self.normals.expand(pose.shape[0], -1, -1), self.weights,
                                  transforms)
        normals = normals / normals.norm(dim=-1, keepdim=True).clamp(min=1e-8)
        return pts + transl[:, None], normals, joints + transl[:, None]


@dataclass
class ScanTarget:
    """A scan's fitting points with a k-d tree over them.

    Attributes:
        points: (P, 3) float32 metres; normals: (P, 3) unit.
        tree: k-d tree over ``points``.
    """

    points: np.ndarray
    normals: np.ndarray
    tree: KDTree

    @classmethod
    def build(cls, points: np.ndarray, normals: np.ndarray) -> ScanTarget:
        pts = np.ascontiguousarray(points, dtype=np.float32)
        return cls(pts, np.ascontiguousarray(normals, dtype=np.float32), KDTree(pts))


UNCOVERED = 0.05
"""A scan point farther than this (m) from the body is not explained by it."""
TANGENT_WEIGHT = 0.1
"""Share of the squared tangential offset added to the squared point-to-plane distance: the
point-to-plane part removes the spacing of the samples, the tangential part keeps points from
sliding along a plane into a hole."""


def body_to_scan(body_pts: Tensor, scan: ScanTarget, sigma: float, outside: float
                 ) -> tuple[Tensor, Tensor]:
    """Body points against the scan surface (point to plane of the nearest scan point).

    Args:
        body_pts: (B, S, 3) posed body points, metres.
        scan: the scan's points and normals.
        sigma: Geman-McClure scale (m); outside: weight of a point outside the scan (inside
            weighs 1).

    Returns:
        cost (B,) mean weighted rho; (B,) mean distance outside the scan (m) and (B,) mean
        unweighted rho, both without gradient (a residual for reports, and a score that
        judges starting points without the outside weight, which punishes a limb started
        near but not yet on its place more than one hidden inside the clothes).
    """
    b, s, _ = body_pts.shape
    flat = body_pts.detach().reshape(-1, 3).cpu().numpy()
    _, idx = scan.tree.query(flat, k=1)
    idx = torch.as_tensor(idx.astype(np.int64)).to(body_pts.device)
    target = torch.as_tensor(scan.points).to(body_pts)[idx].reshape(b, s, 3)
    normal = torch.as_tensor(scan.normals).to(body_pts)[idx].reshape(b, s, 3)
    diff = body_pts - target
    along = (diff * normal).sum(-1)
    full = (diff**2).sum(-1)
    sq = along**2 + TANGENT_WEIGHT * (full - along**2)
    out = (along > 0).to(body_pts)
    weight = 1.0 + (outside - 1.0) * out
    rho = geman_mcclure(sq, sigma)
    cost = (weight * rho).mean(dim=1)
    residual = (out * along.clamp(min=0)).mean(dim=1).detach()
    return cost, residual, rho.detach().mean(dim=1)


def scan_to_body(body_pts: Tensor, body_normals: Tensor, scan_pts: Tensor, sigma: float
                 ) -> tuple[Tensor, Tensor]:
    """Scan points against the body (point to plane of the nearest body point).

    Args:
        body_pts, body_normals: (B, S, 3) posed body points and unit normals;
        scan_pts: (P, 3) scan points, metres.

    Returns:
        cost (B,) mean rho, (B,) median point-to-plane distance (m) and (B,) share of scan
        points farther than :data:`UNCOVERED` from every body point (both without gradient:
        residuals for reports and for noticing a lost limb).
    """
    b = body_pts.shape[0]
    query = scan_pts.detach().cpu().numpy().astype(np.float32)
    idx = []
    for k in range(b):
        tree = KDTree(np.ascontiguousarray(body_pts[k].detach().cpu().numpy(), np.float32))
        idx.append(tree.query(query, k=1)[1].astype(np.int64))
    idx_t = torch.as_tensor(np.stack(idx)).to(body_pts.device)  # (B, P)
    gather = idx_t[..., None].expand(-1, -1, 3)
    diff = scan_pts[None] - torch.gather(body_pts, 1, gather)
    along = (diff * torch.gather(body_normals, 1, gather)).sum(-1)
    full = (diff**2).sum(-1)
    sq = along**2 + TANGENT_WEIGHT * (full - along**2)
    uncovered = (full.detach() > UNCOVERED**2).to(full).mean(dim=1)
    return (geman_mcclure(sq, sigma).mean(dim=1), along.detach().abs().median(dim=1).values,
            uncovered)


def floor_penalty(body_pts: Tensor, floor: float | None) -> Tensor:
    """(B,) mean squared depth (m^2) of body points below the floor, plus the squared gap
    between the lowest body point and the floor (the feet stand on it); zeros without one."""
    if floor is None:
        return body_pts.new_zeros(body_pts.shape[0])
    y = body_pts[..., 1]
    below = torch.relu(floor - y)
    lowest = y.min(dim=1).values
    return (below**2).mean(dim=1) * 100.0 + (lowest - floor) ** 2


def landmark_penalty(joints: Tensor, targets: Tensor, mask: Tensor) -> Tensor:
    """(B,) mean squared distance (m^2) of the landmarked joints to their targets.

    Args:
        joints: (B, 24, 3); targets: (B, 24, 3); mask: (B, 24) 1 where a landmark is given.
    """
    sq = ((joints - targets) ** 2).sum(-1) * mask
    return sq.sum(dim=1) / mask.sum(dim=1).clamp(min=1.0)
