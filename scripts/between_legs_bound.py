"""How far the cloth between the legs is from each prediction, and what the scanner saw of it.

    python scripts/between_legs_bound.py SUBJECT [--run NAME=RUN ...] [--split interp,extrap] \
        [--frames 6] [--res 96] [--training-scans] [--neighbours] [--json out.json]

For the frames ``scanimate eval --frames N`` scores (the same choice and the same seeded
reference samples), the reference points in the between-the-legs region
(:mod:`scanimate.eval.between_legs`, placed by the body in the frame's fit) are measured to:

- **the frame's own raw scan** ("scan"): what the scanner captured of that very frame. No
  avatar learned from scans can be expected to meet cloth that the scans themselves miss, so
  its share is what the figure can reach at most, in practice, for this scanner;
- each ``--run``'s avatar posed in the frame's fit (the evaluation's shared poses);
- on the frames a run trained on (``--split train``), the frame's raw scan restricted to the
  triangles the run's canonicalisation kept (``RUN/canonical/<id>.keep.npz``, "NAME: kept"):
  what of the cloth reached the surface's training data. An avatar far below its kept share
  in its own training frames loses the cloth in the surface and its posing, not in the
  scans or their canonicalisation;
- on those frames also that canonical scan (its kept triangles) carried back by the run's
  forward skinning g^c in the frame's pose ("NAME: kept, reposed"): what a surface f that met
  every canonical scan exactly would give, so the rest of the avatar's loss is f's fit;
- and f's own fit in canonical space ("NAME: f's fit, canonical"): the canonical position of
  each region point's nearest kept scan vertex, measured to f's zero set in the frame's pose
  (``RUN``'s canonical mesh at ``--res``; with the frame's recent motion, for a surface that
  sees it).
- with ``--training-scans``, every training frame's kept canonical scan carried by the run's
  g^c into the frame's pose: the one whose body pose is nearest the frame's (the 23 non-root
  joints' rotation features, :func:`scanimate.nets.pose_encoding.joint_rotation_features`;
  "NAME: nearest-pose training scan", a look-up that needs no surface), the one that meets the
  most of the region ("NAME: best training scan", chosen with the reference, so a bound, not a
  method) and, point by point, the nearest of them all ("NAME: any training scan"). A surface
  that gave, for a frame, the cloth of one of its training scans could reach the second; the
  third is what the training scans hold, posed, of the frame's cloth at all.
- with ``--neighbours``, the vertex-wise mean of the GT meshes of the frames just before and
  just after the frame in its sequence ("GT of the two neighbour frames, averaged"), where both
  exist with the frame's topology (a simulated subject's GT meshes share one). For an interp
  frame these are training frames, so this is what interpolating the cloth in time between
  the two training frames around it would give: an oracle that knows the frames' order and
  their exact cloth, no method. Where even it misses the cloth, the cloth moves more between
  two scans than the 10 mm the figure allows.

Per split and prediction it prints the share within 10, 20 and 30 mm and the median and 90th
percentile distance (mm) over the region's points of all frames with cloth there, and writes
the figures per frame as JSON. Metres in, millimetres out.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

THRESHOLDS_MM = (10.0, 20.0, 30.0)


def region_distances(inside: np.ndarray | None,
                     meshes: dict[str, tuple[np.ndarray, np.ndarray]]) -> dict[str, np.ndarray]:
    """Distances (mm) from the reference samples in the region (``inside``, (M, 3) metres, or
    None where the frame has no cloth there: :func:`scanimate.eval.between_legs.region_points`)
    to each of ``meshes`` ({name: ((V, 3), (F, 3))}); empty arrays where there is no cloth."""
    from scanimate.mesh.distance import closest_points

    if inside is None:
        return {name: np.zeros(0) for name in meshes}
    return {name: 1000.0 * closest_points(inside, v, f)[0] for name, (v, f) in meshes.items()}


def training_scans(avatar, subject: Path) -> dict[str, tuple]:
    """{training frame id: its kept canonical scan}, (V, 3) canonical vertices (metres), (F, 3)
    the kept triangles over them, (V, J) their g^c weights and the frame's (72,) pose
    (radians), for the frames whose canonical scan the run holds."""
    import torch

    from scanimate.data.dataset import SubjectDataset
    from scanimate.data.meshio import read_mesh
    from scanimate.mesh.topology import compact

    out = {}
    train = SubjectDataset(subject, split="train")
    for tid in train.ids:
        mesh_path, keep_path = avatar.run.canonical_scan_paths(tid)
        if not (mesh_path.exists() and keep_path.exists()):
            continue
        mesh = read_mesh(mesh_path)
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces, used = compact(np.asarray(mesh.faces)[np.load(keep_path)["keep"].astype(bool)],
                              len(vertices))
        vertices = vertices[used]
        weights = avatar.skinning_weights(torch.as_tensor(vertices, dtype=torch.float32))
        pose = train.dir.read_fit(tid)[0]  # the fit alone: the frame's scan is not needed
        out[tid] = (vertices, faces, weights, pose)
    return out


def nearest_pose(pose: np.ndarray, poses: dict[str, np.ndarray]) -> str:
    """The key of ``poses`` ({id: (72,) radians}) whose 23 non-root joints' rotation features
    are nearest (Euclidean) to those of ``pose`` (72,); the global orientation is left out."""
    import torch

    from scanimate.nets.pose_encoding import joint_rotation_features

    ids = list(poses)
    feats = joint_rotation_features(torch.as_tensor(
        np.stack([pose, *(poses[i] for i in ids)]), dtype=torch.float64)).flatten(1)
    return ids[int(torch.argmin((feats[1:] - feats[0]).norm(dim=1)))]


def best_and_nearest(dist: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per-point distances (mm) to several meshes -> (those of the mesh with the most points
    within 10 mm, the point-wise minimum over all meshes); empty arrays for no mesh or no
    points."""
    if not dist or not len(next(iter(dist.values()))):
        return np.zeros(0), np.zeros(0)
    stack = np.stack(list(dist.values()))  # (S, M)
    best = stack[int(np.argmax((stack <= THRESHOLDS_MM[0]).mean(1)))]
    return best, stack.min(0)


def canonical_fit(inside: np.ndarray | None, scan_vertices: np.ndarray, canonical: np.ndarray,
                  faces: np.ndarray, f_mesh) -> np.ndarray:
    """Distances (mm) in canonical space from the canonical positions of the region points'
    (``inside``, as :func:`region_distances` takes them) nearest kept scan vertices (posed
    ``scan_vertices`` (N, 3), their ``canonical`` (N, 3), the kept ``faces``) to ``f_mesh``
    (f's zero set in that pose: (V, 3), (F, 3), ...); empty where the frame has no cloth
    between the legs."""
    from pykdtree.kdtree import KDTree

    from scanimate.mesh.distance import closest_points

    if inside is None:
        return np.zeros(0)
    used = np.unique(faces)
    _, nearest = KDTree(scan_vertices[used]).query(inside, k=1)
    at = canonical[used[nearest.astype(np.int64)]]
    return 1000.0 * closest_points(at, np.asarray(f_mesh[0], dtype=np.float64),
                                   np.asarray(f_mesh[1]))[0]


def neighbour_mean(ds, fid: str, reference: tuple[np.ndarray, np.ndarray]
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """The vertex-wise mean of the GT meshes (metres) of the frames before and after ``fid`` in
    its sequence, ((V, 3), (F, 3)), or None where either is missing, has no GT mesh, or has
    another topology than ``reference``, ``fid``'s own GT mesh ((V, 3), (F, 3)) as the caller
    read it. ``ds``: a :class:`~scanimate.data.dataset.SubjectDataset` of every split (the
    neighbours of a held-out frame may be training frames)."""
    from scanimate.data.meshio import read_mesh
    from scanimate.data.subject_dir import frame_id, parse_frame_id
    from scanimate.data.units import to_metres

    seq, index = parse_frame_id(fid)
    paths = [ds.gt_path(frame_id(seq, index + step)) for step in (-1, 1)]
    if any(p is None for p in paths):
        return None
    meshes = [to_metres(read_mesh(p), ds.units)[0] for p in paths]
    vertices, faces = np.asarray(reference[0]), np.asarray(reference[1])
    if any(m.vertices.shape != vertices.shape or not np.array_equal(m.faces, faces)
           for m in meshes):
        return None
    mean = 0.5 * (np.asarray(meshes[0].vertices, dtype=np.float64)
                  + np.asarray(meshes[1].vertices, dtype=np.float64))
    return mean, faces


def summary(dist: np.ndarray) -> dict:
    """Shares within :data:`THRESHOLDS_MM` and the median and 90th percentile (mm)."""
    if len(dist) == 0:
        return {"points": 0}
    return {"points": int(len(dist)),
            **{f"within_{t:g}mm": float((dist <= t).mean()) for t in THRESHOLDS_MM},
            "median_mm": float(np.median(dist)), "p90_mm": float(np.percentile(dist, 90))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("subject", type=Path, help="a subject with ground-truth meshes")
    parser.add_argument("--run", action="append", default=[], metavar="NAME=RUN")
    parser.add_argument("--split", default="interp,extrap")
    parser.add_argument("--frames", type=int, default=6)
    parser.add_argument("--res", type=int, default=96)
    parser.add_argument("--points", type=int, default=20000)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--training-scans", action="store_true",
                        help="also each run's training scans, reposed into the frame's pose")
    parser.add_argument("--neighbours", action="store_true",
                        help="also the mean of the GT meshes of the frames before and after")
    args = parser.parse_args()

    from scanimate.animate.avatar import Avatar
    from scanimate.data.dataset import SubjectDataset, select_frames
    from scanimate.data.meshio import read_mesh
    from scanimate.eval.between_legs import region_points, sample_reference
    from scanimate.eval.surface import PosedBodies, avatar_mesh, reference_mesh

    runs = {}
    for spec in args.run:
        name, _, run = spec.rpartition("=")
        runs[name or run] = Avatar(run)
    training = ({name: training_scans(avatar, args.subject) for name, avatar in runs.items()}
                if args.training_scans else {})
    everything = SubjectDataset(args.subject) if args.neighbours else None
    result: dict = {}
    for split in [s for s in args.split.split(",") if s]:
        ds = SubjectDataset(args.subject, split=split)
        ids = select_frames(ds.ids, args.frames)
        bodies = None
        per_frame: dict[str, dict] = {}
        pooled: dict[str, list[np.ndarray]] = {}
        for fid in ids:
            frame = ds[fid]
            if frame.gt_path is None:
                raise SystemExit(f"error: {fid} has no ground-truth mesh")
            reference, _ = reference_mesh(frame, ds.units)
            samples = sample_reference(reference.vertices, reference.faces, args.points, 0)
            if bodies is None:
                first = next(iter(runs.values()), None)
                body = first.subject.body if first is not None else _subject_body(args.subject)
                bodies = PosedBodies(body)
            joints, posed_body = bodies(frame, frame.pose, frame.transl)
            fits = {}
            meshes = {"scan": (np.asarray(frame.scan.vertices, dtype=np.float64),
                               np.asarray(frame.scan.faces))}
            for name, avatar in runs.items():
                m = avatar_mesh(avatar, frame, args.res, subject_dir=args.subject)
                meshes[name] = (np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces))
                mesh_path, keep_path = avatar.run.canonical_scan_paths(fid)
                if keep_path.exists():
                    keep = np.load(keep_path)["keep"].astype(bool)
                    faces = meshes["scan"][1][keep]
                    meshes[f"{name}: kept"] = (meshes["scan"][0], faces)
                    canonical = np.asarray(read_mesh(mesh_path).vertices, dtype=np.float64)
                    reposed = avatar.skin(canonical, frame.pose, frame.transl)
                    meshes[f"{name}: kept, reposed"] = (reposed, faces)
                    motion = avatar.frame_motion(frame, args.subject)  # None: pose alone
                    fits[name] = (canonical, faces,
                                  avatar.canonical_mesh(frame.pose, args.res, motion=motion))
            if everything is not None:
                around = neighbour_mean(everything, fid, (reference.vertices, reference.faces))
                if around is not None:
                    meshes["GT of the two neighbour frames, averaged"] = around
            inside = region_points(*samples, joints, posed_body.vertices, posed_body.faces)[0]
            dist = region_distances(inside, meshes)
            for name, (canonical, faces, f_mesh) in fits.items():
                dist[f"{name}: f's fit, canonical"] = canonical_fit(
                    inside, meshes["scan"][0], canonical, faces, f_mesh)
            for name, scans in training.items():
                if not scans:
                    continue
                near = nearest_pose(np.asarray(frame.pose, dtype=np.float64),
                                    {tid: scan[3] for tid, scan in scans.items()})
                per_scan = {tid: np.zeros(0) for tid in scans}  # no cloth there: no figure
                if inside is not None:  # repose only where there is something to measure
                    per_scan = region_distances(inside, {
                        tid: (runs[name].skin(v, frame.pose, frame.transl, w), f)
                        for tid, (v, f, w, _) in scans.items()})
                best, nearest = best_and_nearest(per_scan)
                dist[f"{name}: nearest-pose training scan"] = per_scan[near]
                dist[f"{name}: best training scan"] = best
                dist[f"{name}: any training scan"] = nearest
            per_frame[fid] = {name: summary(d) for name, d in dist.items()}
            for name, d in dist.items():
                pooled.setdefault(name, []).append(d)
        result[split] = {"frames": ids, "per_frame": per_frame,
                         "pooled": {n: summary(np.concatenate(d)) for n, d in pooled.items()}}
        print(f"\n{split} ({sum(1 for f in per_frame.values() if f['scan']['points'])} of "
              f"{len(ids)} frames with cloth between the legs)")
        print("| prediction | within 10 mm | within 20 mm | within 30 mm | median mm | p90 mm |")
        print("|---|---:|---:|---:|---:|---:|")
        for name, s in result[split]["pooled"].items():
            if s["points"]:
                print(f"| {name} | {s['within_10mm']:.3f} | {s['within_20mm']:.3f} | "
                      f"{s['within_30mm']:.3f} | {s['median_mm']:.1f} | {s['p90_mm']:.1f} |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    return 0


def _subject_body(subject: Path):
    """The subject's body model, as the evaluation loads it."""
    from scanimate.data.subject import Subject

    return Subject.load(subject, all_frames=False).body


if __name__ == "__main__":
    raise SystemExit(main())
