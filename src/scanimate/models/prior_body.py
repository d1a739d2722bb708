"""The body that the implicit surface's prior starts from, with its end segments turned to meet
the canonical scans (docs/method.md#the-body-prior-meets-the-scans).

With ``geometry.prior = "body"`` f is the canonical minimal body's signed distance plus a
learned correction, so that the head, hands and feet, which a small net resolves badly, start
exact. They start exact only when the canonical scans' head, hands and feet lie on the body's.
With fitted bodies they do not: a fit that turns the head, a hand or a foot by the same angle
in every frame makes canonical scans that agree with each other, but whose extremity is turned
against the canonical body by that angle, and the correction net must learn the difference.

:func:`fit_end_rotations` turns the body's end segments (local rotations at the given joints,
composed after the canonical pose's) so that their vertices meet the canonical scans' points,
under a robust point-to-point distance; :func:`prior_pose` gives the canonical pose with those
turns, the pose the prior's body is built in. The canonical space itself, the skinning and
every frame's pose stay as they are.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from scanimate.body.skeleton import JOINT_INDEX, JOINT_NAMES, ancestors


def joint_indices(names: Sequence[str]) -> list[int]:
    """Indices of the named joints (ValueError naming an unknown one)."""
    unknown = [n for n in names if n not in JOINT_INDEX]
    if unknown:
        raise ValueError(f"unknown joint(s) {unknown}; known: {sorted(JOINT_INDEX)}")
    return [JOINT_INDEX[n] for n in names]


def segment_vertices(weights: np.ndarray, parents: Sequence[int], joints: Sequence[int]
                     ) -> np.ndarray:
    """(V,) bool: the vertices whose largest skinning weight ((V, J) ``weights``) belongs to
    one of ``joints`` or to a joint below one of them in the ``parents`` tree."""
    parents = np.asarray(parents)
    chosen = set(joints)
    below = np.array([j in chosen or bool(chosen.intersection(ancestors(j, parents)))
                      for j in range(len(parents))])
    return below[np.asarray(weights).argmax(axis=1)]


def prior_pose(canonical_pose: np.ndarray | Tensor, joints: Sequence[int], turns: Tensor
               ) -> Tensor:
    """(72,) axis-angle: the (72,) canonical pose with each of ``joints``' local rotation
    followed by its (E, 3) axis-angle turn in ``turns`` (radians), differentiably in them."""
    import roma

    base = torch.as_tensor(canonical_pose, dtype=torch.float32).reshape(-1, 3)
    full = torch.zeros_like(base).index_copy(
        0, torch.as_tensor(list(joints), dtype=torch.int64), turns.to(base.dtype))
    rot = roma.rotvec_to_rotmat(base) @ roma.rotvec_to_rotmat(full)
    return roma.rotmat_to_rotvec(rot).reshape(-1)


def fit_end_rotations(body, betas: Tensor, canonical_pose: np.ndarray, points: np.ndarray,
                      joints: Sequence[int], iterations: int = 300, lr: float = 0.01,
                      sigma: float = 0.005) -> tuple[np.ndarray, dict]:
    """Turn the canonical body's segments at ``joints`` to meet canonical scan points.

    Minimises the mean Geman-McClure distance (scale ``sigma``, metres) from the body's
    vertices on those segments (:func:`segment_vertices`) to their nearest of ``points``, over
    one (3,) axis-angle turn per joint (:func:`prior_pose`), by ``iterations`` Adam steps of
    ``lr`` (radians). The turns are kept only when they lower that energy.

    Args:
        body: the :class:`~scanimate.body.model.BodyModel`; betas: (K,) its shape.
        canonical_pose: (72,) the canonical space's pose, radians.
        points: (P, 3) points on the canonical scans, metres (every frame's together).
        joints: the joint indices to turn.

    Returns:
        the (72,) prior pose (the canonical pose where nothing was kept) and a summary: the
        turns in degrees per joint, the segments' median distance to the points before and
        after (mm), and seconds.
    """
    from pykdtree.kdtree import KDTree

    t0 = time.perf_counter()
    joints = list(joints)
    pose0 = np.asarray(canonical_pose, dtype=np.float32).reshape(-1)
    betas = torch.as_tensor(betas, dtype=torch.float32).reshape(1, -1)
    sel = torch.as_tensor(segment_vertices(body.weights, body.parents, joints))
    pts = np.ascontiguousarray(points, dtype=np.float64)
    tree = KDTree(pts)
    target = torch.as_tensor(pts, dtype=torch.float32)

    def segment(turns: Tensor) -> Tensor:
        pose = prior_pose(pose0, joints, turns)[None]
        return body.forward(pose, betas).vertices[0][sel]

    def energy(turns: Tensor) -> tuple[Tensor, float]:
        v = segment(turns)
        dist, idx = tree.query(v.detach().double().numpy(), k=1)
        d2 = ((v - target[torch.as_tensor(idx.astype(np.int64))]) ** 2).sum(-1)
        return (d2 / (d2 + sigma ** 2)).mean(), 1000.0 * float(np.median(dist))

    zero = torch.zeros(len(joints), 3)
    turns = zero.clone().requires_grad_(True)
    opt = torch.optim.Adam([turns], lr=lr)
    for _ in range(iterations):
        loss, _ = energy(turns)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        e0, m0 = energy(zero)
        e1, m1 = energy(turns.detach())
    kept = bool(e1.item() < e0.item())
    found = turns.detach() if kept else zero
    summary = {"kept": kept, "median_before_mm": round(m0, 3),
               "median_after_mm": round(m1 if kept else m0, 3),
               "turn_deg": {JOINT_NAMES[j]: round(float(np.degrees(t)), 2)
                            for j, t in zip(joints, found.norm(dim=-1).tolist(), strict=True)}}
    with torch.no_grad():
        pose = prior_pose(pose0, joints, found).numpy().astype(np.float64)
    summary["seconds"] = round(time.perf_counter() - t0, 2)
    return pose, summary
