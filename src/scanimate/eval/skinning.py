"""Skinning against ground truth (synthetic subjects know their true weights and shapes).

Figures, for the learned fields and for the no-learning baseline (every point takes the weights
of its nearest body vertex):
  * weight error: mean over points of the L1 distance between weight vectors (sum over the
    24 joints), for g^c on the GT canonical clothed surface and for g^s on the GT posed surfaces;
  * canonicalisation error: distance (mm) from canonicalised scan vertices (of kept triangles) to
    the GT canonical clothed surface, mean and 95th percentile, and the fraction of scan area kept;
    also for the floor, scans canonicalised with the GT weights of the nearest GT posed vertex
    (what scan noise, holes and the pose-dependent displacement leave).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from pykdtree.kdtree import KDTree

from scanimate.body import lbs
from scanimate.eval.metrics import s2m_distance
from scanimate.models.canonicalize import (
    CanonicalScan,
    canonicalize_scan,
    learned_weights_fn,
    nearest_body_weights_fn,
)
from scanimate.models.posed_scan import PosedScan


def weight_l1(predicted: np.ndarray, target: np.ndarray) -> float:
    """Mean over points of sum_j |w_j - w*_j| for (N, 24) arrays (0 = equal, 2 = disjoint)."""
    return float(np.abs(np.asarray(predicted) - np.asarray(target)).sum(-1).mean())


def kept_vertices(c: CanonicalScan) -> np.ndarray:
    """Canonical vertices used by at least one kept triangle, (M, 3)."""
    used = np.unique(c.faces[c.keep].numpy().reshape(-1))
    return c.vertices.numpy()[used]


@dataclass
class CanonStats:
    mean_mm: float
    p95_mm: float
    kept_area: float

    def as_dict(self) -> dict[str, float]:
        return dict(self.__dict__)


def canonicalisation_stats(canon: list[CanonicalScan], gt_vertices: np.ndarray,
                           gt_faces: np.ndarray) -> CanonStats:
    dists = np.concatenate([s2m_distance(kept_vertices(c), gt_vertices, gt_faces)
                            for c in canon])
    area = float(np.mean([c.kept_area_fraction for c in canon]))
    return CanonStats(float(dists.mean() * 1e3), float(np.percentile(dists, 95) * 1e3), area)


def gt_posed_space(mesh_vertices: np.ndarray, scan: PosedScan, root_joint: torch.Tensor
                   ) -> torch.Tensor:
    """World-space GT vertices of a frame -> posed space (1, V, 3)."""
    world = torch.as_tensor(mesh_vertices, dtype=torch.float32)[None]
    return lbs.remove_global(world, scan.pose[None, :3], root_joint[None], scan.transl[None])


def gt_weights_fn(gt_posed_vertices: torch.Tensor, gt_weights: np.ndarray):
    """The floor of the figures: each scan point takes the GT weights of its nearest GT posed
    vertex ((V, 3) posed space, (V, 24)); scan noise and holes are what remains."""
    tree = KDTree(gt_posed_vertices.double().numpy())
    table = torch.as_tensor(gt_weights, dtype=torch.float32)

    def fn(x: torch.Tensor) -> torch.Tensor:
        _, idx = tree.query(x[0].double().numpy(), k=1)
        return table[torch.as_tensor(idx.astype(np.int64))][None]
    return fn


@torch.no_grad()
def evaluate_skinning(model, scans: list[PosedScan], gt_canonical, gt_weights: np.ndarray,
                      gt_posed: dict[str, np.ndarray], body_weights: torch.Tensor,
                      canonical_body: np.ndarray, root_joint: torch.Tensor,
                      refine_iterations: int = 0, *, stretch: float, shrink: float) -> dict:
    """All figures for one trained model.

    Args:
        model: a trained :class:`~scanimate.models.skinning.SkinningModel` (CPU, eval mode).
        scans: the training scans in posed space (rows of the latent table).
        gt_canonical: GT canonical clothed mesh (``vertices``, ``faces``).
        gt_weights: (V, 24) GT weights of that topology.
        gt_posed: frame id -> (V, 3) GT posed clothed vertices, world space.
        body_weights: (Vb, 24); canonical_body: (Vb, 3) body in the canonical pose.
        root_joint: (3,) rest root joint (to remove the global motion).
        refine_iterations: the run's ``skinning.refine_iterations``: the "learned"
            canonicalisation refines g^s with g^c as the run did (and, when > 0, the figures of
            g^s alone are added as "learned_without_refinement"). The weight errors are the
            nets' own.
        stretch, shrink: the run's distortion limits (``skinning.distortion_stretch`` /
            ``distortion_shrink``), applied to every canonicalisation scored here.
    """
    def canon(scan, weights_fn):
        return canonicalize_scan(scan, weights_fn, stretch=stretch, shrink=shrink)

    model.eval()
    gt_v, gt_f = np.asarray(gt_canonical.vertices), np.asarray(gt_canonical.faces)
    w_fwd = model.forward_weights(torch.as_tensor(gt_v, dtype=torch.float32)[None])[0].numpy()
    _, nn_idx = KDTree(canonical_body.astype(np.float64)).query(gt_v, k=1)
    bw = body_weights.numpy()
    out = {"forward_weight_l1": {"learned": weight_l1(w_fwd, gt_weights),
                                 "baseline": weight_l1(bw[nn_idx.astype(np.int64)], gt_weights)}}
    inv_l, inv_b = [], []
    oracle = []
    for s in scans:
        if s.id not in gt_posed:
            continue
        x = gt_posed_space(gt_posed[s.id], s, root_joint)
        inv_l.append(weight_l1(learned_weights_fn(model, s)(x)[0].numpy(), gt_weights))
        inv_b.append(weight_l1(nearest_body_weights_fn(body_weights, s)(x)[0].numpy(),
                               gt_weights))
        oracle.append(canon(s, gt_weights_fn(x[0], gt_weights)))
    if inv_l:
        out["inverse_weight_l1"] = {"learned": float(np.mean(inv_l)),
                                    "baseline": float(np.mean(inv_b))}
    learned = [canon(s, learned_weights_fn(model, s, refine_iterations)) for s in scans]
    baseline = [canon(s, nearest_body_weights_fn(body_weights, s)) for s in scans]
    out["canonicalisation"] = {
        "learned": canonicalisation_stats(learned, gt_v, gt_f).as_dict(),
        "baseline": canonicalisation_stats(baseline, gt_v, gt_f).as_dict(),
    }
    if refine_iterations > 0:
        alone = [canon(s, learned_weights_fn(model, s)) for s in scans]
        out["canonicalisation"]["learned_without_refinement"] = canonicalisation_stats(
            alone, gt_v, gt_f).as_dict()
    if oracle:
        out["canonicalisation"]["gt_weights"] = canonicalisation_stats(oracle, gt_v,
                                                                       gt_f).as_dict()
    out["canonicalisation_energy"] = {
        "learned": cycle_energy(model, scans),
    }
    return out


@torch.no_grad()
def cycle_energy(model, scans: list[PosedScan]) -> float:
    """Mean position-cycle residual |LBS(invLBS(x; g^s); g^c) - x| (metres) at scan vertices:
    how consistently the two fields canonicalise (our stand-in for the paper's energy)."""
    vals = []
    for s in scans:
        x = s.vertices[None]
        code = model.codes(torch.tensor([s.index]), s.pose[None])
        w_s = model.inverse_weights(x, s.box[None], code, model.scan_prior(s, x))
        x_c = lbs.inverse_lbs(x, w_s, s.transforms[None])
        back = lbs.lbs(x_c, model.forward_weights(x_c), s.transforms[None])
        vals.append(float((back - x).norm(dim=-1).mean()))
    return float(np.mean(vals))


BASELINE_LABEL = "nearest body vertex"
"""The table's name for the no-learning baseline (the JSON's ``"baseline"``): each point takes
the skinning weights of its nearest body vertex."""


def format_table(results: dict[str, dict]) -> str:
    """Markdown table: one row per figure; a column per run (its name, the key of
    ``results``) with its learned figures, and after the first run's the no-learning baseline's
    (:data:`BASELINE_LABEL`), which does not depend on the run."""
    names = list(results)
    rows = [("forward weight L1 (GT canonical surface)", "forward_weight_l1", None),
            ("inverse weight L1 (GT posed surfaces)", "inverse_weight_l1", None),
            ("canonicalisation error mean (mm)", "canonicalisation", "mean_mm"),
            ("canonicalisation error p95 (mm)", "canonicalisation", "p95_mm"),
            ("scan area kept", "canonicalisation", "kept_area")]
    cols = []
    for n in names:
        cols += [n, BASELINE_LABEL] if n == names[0] else [n]
    lines = ["| figure | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for label, key, sub in rows:
        cells = []
        for i, n in enumerate(names):
            entry = results[n].get(key)
            if entry is None:
                cells += ["-", "-"] if i == 0 else ["-"]
                continue
            for which in ("learned", "baseline") if i == 0 else ("learned",):
                value = entry[which] if sub is None else entry[which][sub]
                cells.append(f"{100 * value:.1f} %" if sub == "kept_area" else f"{value:.3f}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def skinning_truth_absent(subject_dir: Path) -> str | None:
    """Why a subject has no skinning-weight ground truth, when its ``subject.json`` says so
    (``gt.skinning_weights`` false, as a simulated-garment subject writes), else None."""
    from scanimate.data.dataset import SubjectDataset

    gt = SubjectDataset(subject_dir).info.gt
    if isinstance(gt, dict) and gt.get("skinning_weights") is False:
        return str(gt.get("note") or "the subject has no ground-truth skinning weights")
    return None


def load_gt(subject_dir: Path, ids: list[str], pose: np.ndarray, rest_joints: np.ndarray,
            parents):
    """GT canonical mesh (in the (72,) canonical ``pose``; ``rest_joints`` (24, 3) and
    ``parents`` of the subject's skeleton), weights and posed vertices of a synthetic subject
    (or None)."""
    from scanimate.data.dataset import SubjectDataset
    from scanimate.data.meshio import read_mesh
    from scanimate.eval.gt_canonical import gt_canonical_in

    ds = SubjectDataset(subject_dir)
    gt = gt_canonical_in(ds, pose, rest_joints, parents)
    if gt is None or gt[1] is None:
        return None
    posed = {}
    for fid in ids:
        p = ds.gt_path(fid)
        if p is not None:
            posed[fid] = read_mesh(p).vertices
    return gt[0], gt[1], posed
