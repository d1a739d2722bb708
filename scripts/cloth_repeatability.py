"""How much of a subject's cloth between the legs the body's pose and recent motion decide.

    python scripts/cloth_repeatability.py SUBJECT [--pose-tol 0.02] [--motion-tol 0.05] \
        [--lags 0.2,0.4] [--json out.json]

Twins are two frames of the subject (any split) whose body is in the same pose and moved the
same way just before: the 92 rotation features of the 23 non-root joints
(:func:`scanimate.nets.pose_encoding.joint_rotation_features`) differ by at most ``--pose-tol``
(Euclidean norm), and so do their changes over each of ``--lags`` seconds (the joints' part of
:func:`scanimate.nets.motion_encoding.motion_features`, by at most ``--motion-tol``). The
root's orientation and travel may differ: a walk that turns or moves on still has twins (the
distance of their root motion features, the turn and travel over the lags, is printed).

For each ordered pair (A, B) of twins where A has cloth between the legs, A's reference samples
in the region (those of :mod:`scanimate.eval.between_legs`, placed by A's body) are measured to
B's reference mesh (the GT posed mesh, or the scan without one), moved rigidly so that B's
pelvis and root orientation meet A's. Printed per pair and pooled: the share within 10 mm and
the median distance, and the share within 20 mm: a surface halfway between two twins' cloth
meets both within 10 mm only where they are within 20 mm of each other.

A surface that sees the pose and the recent motion alone (the geometry net f with
``geometry.motion_lags``) gives twins one and the same shape. A surface that met B exactly would
meet A only this far, so a share below 0.9 here says that, for this subject, the cloth between
the legs is not decided by what such a surface sees: the rest of the history (or the cloth's
own state) shapes it. Needs a subject whose frames carry fits in sequences
(:func:`scanimate.data.motion_history.subject_history`). Metres in, millimetres out.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def twin_pairs(pose_features: np.ndarray, motion_features: np.ndarray, pose_tol: float,
               motion_tol: float) -> list[tuple[int, int, float, float]]:
    """Ordered pairs of twin frames.

    Args:
        pose_features: (T, P) each frame's joint rotation features, flattened.
        motion_features: (T, M) each frame's joint motion features over all lags, flattened.
        pose_tol, motion_tol: the largest Euclidean distances of twins.

    Returns:
        (a, b, pose distance, motion distance) for every a != b within both tolerances.
    """
    pose = np.linalg.norm(pose_features[:, None] - pose_features[None], axis=-1)
    motion = np.linalg.norm(motion_features[:, None] - motion_features[None], axis=-1)
    near = (pose <= pose_tol) & (motion <= motion_tol)
    np.fill_diagonal(near, False)
    return [(int(a), int(b), float(pose[a, b]), float(motion[a, b]))
            for a, b in zip(*np.nonzero(near), strict=True)]


def move_root(points: np.ndarray, rot_from: np.ndarray, pelvis_from: np.ndarray,
              rot_to: np.ndarray, pelvis_to: np.ndarray) -> np.ndarray:
    """(N, 3) world points of one body moved rigidly so that its (3, 3) root rotation
    ``rot_from`` and (3,) pelvis position ``pelvis_from`` become ``rot_to`` and ``pelvis_to``."""
    return (points - pelvis_from) @ rot_from @ rot_to.T + pelvis_to


def share_and_median(dist_mm: np.ndarray) -> dict:
    """(M,) distances, mm -> {"points", "within_10mm", "within_20mm", "median_mm"}
    ({"points": 0} for none)."""
    if not len(dist_mm):
        return {"points": 0}
    return {"points": int(len(dist_mm)), "within_10mm": float((dist_mm <= 10.0).mean()),
            "within_20mm": float((dist_mm <= 20.0).mean()),
            "median_mm": float(np.median(dist_mm))}


def summarize(rows: list[dict], dists: list[np.ndarray], which) -> dict:
    """The pooled share and median of the pairs ``which`` (indices into ``rows`` and their
    (M,) distance arrays ``dists``, mm), the mean of their shares and their count."""
    which = list(which)
    if not which:
        return {"pairs": 0}
    return {"pairs": len(which), **share_and_median(np.concatenate([dists[k] for k in which])),
            "mean_share": float(np.mean([rows[k]["within_10mm"] for k in which]))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("subject", type=Path)
    parser.add_argument("--pose-tol", type=float, default=0.02)
    parser.add_argument("--motion-tol", type=float, default=0.05)
    parser.add_argument("--lags", default="0.2,0.4", help="seconds, comma-separated")
    parser.add_argument("--points", type=int, default=20000)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()

    import torch

    from scanimate.body.lbs import axis_angle_to_matrix
    from scanimate.config import GeometryConfig
    from scanimate.data.dataset import SubjectDataset
    from scanimate.data.motion_history import subject_history
    from scanimate.data.subject import Subject
    from scanimate.eval.between_legs import region_points, sample_reference
    from scanimate.eval.surface import PosedBodies, reference_mesh
    from scanimate.mesh.distance import closest_points
    from scanimate.models.geometry import frame_unit
    from scanimate.nets.motion_encoding import ROOT_DIM, motion_features
    from scanimate.nets.pose_encoding import joint_rotation_features

    lags = tuple(float(v) for v in args.lags.split(",") if v)
    ds = SubjectDataset(args.subject)
    if not len(ds.ids):
        raise SystemExit(f"error: {args.subject} has no frames")
    history = subject_history(args.subject, lags, frame_unit(ds[ds.ids[0]]),
                              GeometryConfig().motion_break_speed)
    ids = [i for i in ds.ids if i in history]
    if len(ids) < 2:
        raise SystemExit(f"error: {args.subject} has fewer than two frames in sequences")
    stack = [torch.as_tensor(np.stack([history[i][k] for i in ids]), dtype=torch.float32)
             for k in range(4)]
    pose_f = joint_rotation_features(stack[0]).flatten(1).numpy()
    motion_all = motion_features(*stack)
    motion_f = motion_all[..., :-ROOT_DIM].flatten(1).numpy()
    root_f = motion_all[..., -ROOT_DIM:].flatten(1).numpy()
    pairs = twin_pairs(pose_f, motion_f, args.pose_tol, args.motion_tol)
    print(f"{len(ids)} frames, {len(pairs)} ordered twin pairs "
          f"(pose within {args.pose_tol}, motion within {args.motion_tol} over lags {lags} s)")

    body = Subject.load(args.subject, all_frames=False).body
    bodies = PosedBodies(body)
    cache: dict[str, tuple] = {}

    def frame_data(fid: str) -> tuple:
        if fid not in cache:
            frame = ds[fid]
            reference, kind = reference_mesh(frame, ds.units)
            joints, posed = bodies(frame, frame.pose, frame.transl)
            samples = sample_reference(reference.vertices, reference.faces, args.points, 0)
            inside = region_points(*samples, joints, posed.vertices, posed.faces)[0]
            rot = axis_angle_to_matrix(torch.as_tensor(np.asarray(frame.pose[:3]),
                                                       dtype=torch.float64)[None])[0].numpy()
            cache[fid] = (reference, kind, inside, rot, joints[0])
        return cache[fid]

    rows = []
    pooled = []
    for a, b, dp, dm in pairs:
        _, kind, inside, rot_a, pelvis_a = frame_data(ids[a])
        if inside is None:
            continue
        ref_b, _, _, rot_b, pelvis_b = frame_data(ids[b])
        moved = move_root(np.asarray(ref_b.vertices, dtype=np.float64), rot_b, pelvis_b,
                          rot_a, pelvis_a)
        dist = 1000.0 * closest_points(inside, moved, np.asarray(ref_b.faces))[0]
        pooled.append(dist)
        root = float(np.linalg.norm(root_f[a] - root_f[b]))
        rows.append({"frame": ids[a], "twin": ids[b], "pose_distance": dp,
                     "motion_distance": dm, "root_motion_distance": root, "reference": kind,
                     **share_and_median(dist)})
        print(f"{ids[a]} <- {ids[b]}: pose {dp:.3f}, motion {dm:.3f}, root motion {root:.3f}, "
              f"within 10 mm {rows[-1]['within_10mm']:.3f}, median {rows[-1]['median_mm']:.1f} mm")
    strict = [k for k, row in enumerate(rows) if row["root_motion_distance"] <= args.motion_tol]
    summary = {"all": summarize(rows, pooled, range(len(rows))),
               "root_motion_too": summarize(rows, pooled, strict)}
    for name, text in (("all", "all pairs"), ("root_motion_too", "pairs whose root moved the "
                                                                "same way too")):
        got = summary[name]
        print(f"{text} ({got['pairs']} with cloth between the legs): "
              + (f"within 10 mm {got['within_10mm']:.3f} pooled, {got['mean_share']:.3f} the "
                 f"mean of the pairs; within 20 mm {got['within_20mm']:.3f}; median "
                 f"{got['median_mm']:.1f} mm" if got["pairs"] else "none"))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"pairs": rows, **summary}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
