"""What the fitter checks beyond the body's distance outside the scan.

* :func:`scan_step`: how far a scan is from the previous one (a symmetric mean nearest-point
  distance of a few of their points). Only a small step is tracked from the previous fit; a
  larger one (sparse or unordered scans) is fitted from the starting hypotheses.
* :func:`measure_fit`: the feet (the body's lowest point against the scan's lowest points,
  along up) and the scan points the body leaves unexplained (their share farther than a
  distance from the body surface, in all and per body region: a limb whose scan region the
  body does not enter shows there, while the body still lies inside the scan).
* :func:`pose_jumps`: a frame whose pose jumps against both neighbours while they agree with
  each other (only between scans that are small steps apart).
* :func:`judge`: the reasons (none for a good fit) a frame's figures fail the thresholds of
  :class:`scanimate.fit.solver.SolverConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pykdtree.kdtree import KDTree

from scanimate.body.skeleton import JOINT_INDEX, NUM_JOINTS

REGIONS: dict[str, tuple[str, ...]] = {
    "left arm": ("left_shoulder", "left_elbow", "left_wrist", "left_hand"),
    "right arm": ("right_shoulder", "right_elbow", "right_wrist", "right_hand"),
    "left leg": ("left_hip", "left_knee", "left_ankle", "left_foot"),
    "right leg": ("right_hip", "right_knee", "right_ankle", "right_foot"),
}
"""Body regions whose unexplained scan points are counted apart; every other joint's
vertices (pelvis, spine, collars, neck, head) are the torso."""
TORSO = "torso"
REGION_NAMES: tuple[str, ...] = (*REGIONS, TORSO)


def vertex_regions(weights: np.ndarray) -> np.ndarray:
    """(V,) index into :data:`REGION_NAMES` of each vertex, by its largest skinning weight.

    Args:
        weights: (V, 24) skinning weights.
    """
    table = np.full(NUM_JOINTS, len(REGIONS), dtype=np.int64)
    for k, joints in enumerate(REGIONS.values()):
        table[[JOINT_INDEX[j] for j in joints]] = k
    return table[np.argmax(np.asarray(weights), axis=1)]


def surface_samples(faces: np.ndarray, regions: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fixed points on a body mesh's surface, denser than its vertices: each vertex, each face
    centroid and each edge midpoint (a coarse body's vertices alone lie centimetres apart).

    Args:
        faces: (F, 3) vertex indices; regions: (V,) :func:`vertex_regions`.

    Returns:
        (M, 3) vertex indices, (M, 3) barycentric weights and (M,) regions of the samples
        (:func:`sample_points` poses them).
    """
    faces = np.asarray(faces, dtype=np.int64)
    n = int(regions.shape[0])
    verts = np.repeat(np.arange(n)[:, None], 3, axis=1)
    edges = np.concatenate([faces[:, [0, 1, 1]], faces[:, [1, 2, 2]], faces[:, [2, 0, 0]]])
    idx = np.concatenate([verts, faces, edges])
    w = np.concatenate([np.tile([1.0, 0.0, 0.0], (n, 1)), np.full((len(faces), 3), 1.0 / 3),
                        np.tile([0.5, 0.5, 0.0], (len(edges), 1))])
    return idx, w, regions[idx[:, 0]]


def sample_points(verts: np.ndarray, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(M, 3) points of :func:`surface_samples` on (V, 3) posed vertices."""
    return np.einsum("mk,mkc->mc", w, verts[idx])


def scan_step(a: np.ndarray, b: np.ndarray, count: int = 2000) -> float:
    """Symmetric mean nearest-point distance (m) between two scans' point pools: ``count``
    points of each against all the other's (a scan's pool is a random draw, so its first
    points are a random subset; the whole other pool keeps the sampling's own spacing small).

    Args:
        a, b: (P, 3) and (Q, 3) points, metres.
    """
    pa = np.ascontiguousarray(a, dtype=np.float32)
    pb = np.ascontiguousarray(b, dtype=np.float32)
    da, _ = KDTree(pb).query(pa[:count], k=1)
    db, _ = KDTree(pa).query(pb[:count], k=1)
    return 0.5 * (float(np.mean(da)) + float(np.mean(db)))


def scan_lowest(points: np.ndarray, floor: float | None, quantile: float = 0.002) -> float:
    """The height (y, m) of a scan's lowest points: its floor when it has one (floor points
    are removed from the pool), else a low quantile of (P, 3) ``points`` (robust to a few
    stray samples)."""
    if floor is not None:
        return float(floor)
    return float(np.quantile(points[:, 1], quantile))


@dataclass
class FitCheck:
    """The figures :func:`judge` looks at, of one frame's fit.

    Attributes:
        feet_gap: the body's lowest point minus the scan's lowest points, along up (m; > 0:
            the body floats above the scan's feet, < 0: it sinks below them).
        far_share: share of the scan's points farther than ``far`` from the body.
        region_far: per region of :data:`REGION_NAMES`, the share of the scan points nearest
            to that region's vertices that are farther than ``far`` from the body.
        jump: mean root-relative joint distance (m) to the neighbours when the pose jumps
            against both (:func:`pose_jumps`), else 0.
    """

    feet_gap: float
    far_share: float
    region_far: dict[str, float] = field(default_factory=dict)
    jump: float = 0.0

    def to_json(self) -> dict:
        return {"feet_gap_mm": round(1000 * self.feet_gap, 1),
                "far_share": round(self.far_share, 4),
                "region_far_share": {k: round(v, 4) for k, v in self.region_far.items()},
                "jump_mm": round(1000 * self.jump, 1)}


def measure_fit(body_verts: np.ndarray, regions: np.ndarray, scan_pts: np.ndarray,
                floor: float | None, far: float) -> FitCheck:
    """Feet and unexplained scan points of one fit.

    Args:
        body_verts: (V, 3) points on the posed body's surface (its vertices, or
            :func:`sample_points`), metres, y up; regions: (V,) their regions
            (:func:`vertex_regions`).
        scan_pts: (P, 3) the scan's points (floor removed); floor: its floor height or None.
        far: a scan point farther than this (m) from every body vertex is unexplained.
    """
    verts = np.ascontiguousarray(body_verts, dtype=np.float32)
    dist, idx = KDTree(verts).query(np.ascontiguousarray(scan_pts, dtype=np.float32), k=1)
    is_far = dist > far
    owner = regions[idx.astype(np.int64)]
    region_far = {}
    for k, name in enumerate(REGION_NAMES):
        mine = owner == k
        region_far[name] = float(is_far[mine].mean()) if mine.any() else 0.0
    gap = float(verts[:, 1].min()) - scan_lowest(scan_pts, floor)
    return FitCheck(gap, float(is_far.mean()), region_far)


def loose_regions(usual_region: dict[str, float], share: float) -> frozenset[str]:
    """The regions where, in most frames of a folder, over ``share`` of the scan points lie
    far from the body (``usual_region``: the folder's median per region): loose cloth hangs
    there (a skirt or a dress around the legs), and how far it swings out in one frame says
    nothing about the fit: the share in all then varies with the swing, and :func:`judge`
    leaves it to the regions."""
    return frozenset(r for r, v in usual_region.items() if v > share)


def pose_jumps(joints: np.ndarray, linked: np.ndarray, agree: float = 0.5) -> np.ndarray:
    """(N,) how far (m) each frame's pose jumps against both its neighbours, 0 where not.

    A frame jumps when the mean distance of its root-relative joints to each neighbour's is
    larger than ``1 / agree`` times the neighbours' own distance to each other (they agree
    with each other, the frame with neither); the figure is the smaller of the two distances.

    Args:
        joints: (N, 24, 3) posed joints of consecutive frames, metres.
        linked: (N - 1,) whether frames k and k + 1 are neighbours (scans a small step apart of
            one sequence); a frame is judged only when linked on both sides.
    """
    rel = joints - joints[:, :1]
    n = len(rel)
    out = np.zeros(n)
    for k in range(1, n - 1):
        if not (linked[k - 1] and linked[k]):
            continue
        back = float(np.linalg.norm(rel[k] - rel[k - 1], axis=-1).mean())
        ahead = float(np.linalg.norm(rel[k] - rel[k + 1], axis=-1).mean())
        across = float(np.linalg.norm(rel[k + 1] - rel[k - 1], axis=-1).mean())
        if across < agree * min(back, ahead):
            out[k] = min(back, ahead)
    return out


def judge(check: FitCheck, usual_far: float, usual_region: dict[str, float], cfg,
          loose: frozenset[str] = frozenset()) -> list[str]:
    """The reasons (empty: none) why a fit fails the checks.

    Args:
        check: the frame's figures.
        usual_far, usual_region: the folder's median ``far_share`` and ``region_far``
            (clothing far from the body, tight or wide trousers, raises every frame's share
            alike).
        cfg: a :class:`~scanimate.fit.solver.SolverConfig` (``check_*`` thresholds).
        loose: the folder's regions that hold loose cloth (:func:`loose_regions`); where there
            are any, the share in all is not judged (a skirt swinging out in a turn raises it
            in those frames only, and the cloth hanging from the hips in a lunge shows near the
            torso), only each region's.
    """
    reasons = []
    if check.feet_gap > cfg.check_feet:
        reasons.append(f"the body's feet float {1000 * check.feet_gap:.0f} mm above the scan's "
                       f"lowest points (threshold {1000 * cfg.check_feet:g} mm)")
    elif check.feet_gap < -cfg.check_feet:
        reasons.append(f"the body's feet sink {-1000 * check.feet_gap:.0f} mm below the scan's "
                       f"lowest points (threshold {1000 * cfg.check_feet:g} mm)")
    if not loose and check.far_share > usual_far + cfg.check_far_share:
        reasons.append(f"{100 * check.far_share:.1f}% of the scan lies farther than "
                       f"{1000 * cfg.check_far:g} mm from the body (the folder's median "
                       f"{100 * usual_far:.1f}%, threshold +{100 * cfg.check_far_share:g}%)")
    else:
        worst = max(REGION_NAMES,
                    key=lambda r: check.region_far.get(r, 0.0) - usual_region.get(r, 0.0))
        excess = check.region_far.get(worst, 0.0) - usual_region.get(worst, 0.0)
        if excess > cfg.check_region_share:
            reasons.append(f"{100 * check.region_far[worst]:.0f}% of the scan near the body's "
                           f"{worst} lies farther than {1000 * cfg.check_far:g} mm from it (the "
                           f"folder's median {100 * usual_region.get(worst, 0.0):.0f}%, "
                           f"threshold +{100 * cfg.check_region_share:g}%)")
    if check.jump > cfg.check_jump:
        reasons.append(f"the pose jumps {1000 * check.jump:.0f} mm (mean joint distance) from "
                       f"both neighbouring frames, which agree with each other (threshold "
                       f"{1000 * cfg.check_jump:g} mm)")
    return reasons
