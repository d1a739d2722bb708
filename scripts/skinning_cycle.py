"""How far the skinning cycle carries each training scan's cloth between the legs.

    python scripts/skinning_cycle.py RUN [--data SUBJECT] [--json out.json]

For every training frame of a run, the scan vertices of the triangles its canonicalisation
kept that lie in the between-the-legs region (:func:`scanimate.eval.between_legs.in_region`,
placed by the body in the frame's fit) are taken to canonical space as the skinning stage
wrote them (``RUN/canonical/<id>.mesh.npz``) and carried back by the run's forward skinning
g^c in the frame's pose. Each vertex's distance from where it was is the cycle's error for
it: what f inherits there before it is trained, since a surface that met every canonical scan
exactly would still put that cloth where g^c carries it. Unlike the bound script's "kept,
reposed" (the GT's cloth to the nearest reposed surface), this follows each vertex, so cloth
carried onto other cloth counts as the error it is.

Prints per frame (those with at least 10 such vertices) the vertex count, the median error and
the share within 10 mm, then the share pooled over all those vertices and how many frames
keep less than half of it within 10 mm; writes the figures as JSON. Metres in, mm out.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

MIN_VERTICES = 10


def cycle_errors(scan_vertices: np.ndarray, reposed: np.ndarray, kept_faces: np.ndarray,
                 inside: np.ndarray) -> np.ndarray:
    """Errors (mm) of the vertices of ``kept_faces`` (K, 3) that are ``inside`` ((N,) bool)
    the region: the distance between each vertex's posed position (``scan_vertices`` (N, 3),
    metres) and where the cycle puts it (``reposed`` (N, 3), metres)."""
    used = np.unique(np.asarray(kept_faces).reshape(-1))
    used = used[np.asarray(inside, dtype=bool)[used]]
    return 1000.0 * np.linalg.norm(np.asarray(reposed)[used] - np.asarray(scan_vertices)[used],
                                   axis=1)


def frame_summary(errors: np.ndarray) -> dict:
    """Vertex count, median error (mm) and the share within 10 mm of one frame's errors."""
    if len(errors) == 0:
        return {"vertices": 0}
    return {"vertices": int(len(errors)), "median_mm": float(np.median(errors)),
            "within_10mm": float((errors <= 10.0).mean())}


def pooled(frames: dict[str, dict]) -> dict:
    """The share within 10 mm over all frames' vertices (each frame weighted by its count),
    and how many frames keep less than half within 10 mm."""
    counted = [f for f in frames.values() if f.get("vertices", 0) >= MIN_VERTICES]
    n = sum(f["vertices"] for f in counted)
    share = sum(f["within_10mm"] * f["vertices"] for f in counted) / max(n, 1)
    return {"frames": len(counted), "vertices": n, "within_10mm": share,
            "frames_below_half": sum(1 for f in counted if f["within_10mm"] < 0.5)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run")
    parser.add_argument("--data", default=None, help="the subject (default: the run's)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()

    from scanimate.animate.avatar import Avatar
    from scanimate.data.dataset import SubjectDataset
    from scanimate.data.meshio import read_mesh
    from scanimate.eval.between_legs import in_region
    from scanimate.eval.surface import PosedBodies

    avatar = Avatar(args.run)
    ds = SubjectDataset(args.data or avatar.subject.root, split="train")
    bodies = PosedBodies(avatar.subject.body)
    frames: dict[str, dict] = {}
    for fid in ds.ids:
        frame = ds[fid]
        mesh_path, keep_path = avatar.run.canonical_scan_paths(fid)
        if not mesh_path.is_file() or not keep_path.is_file():
            raise SystemExit(f"error: {fid} has no canonical scan in the run")
        joints, body = bodies(frame, frame.pose, frame.transl)
        vertices = np.asarray(frame.scan.vertices, dtype=np.float64)
        keep = np.load(keep_path)["keep"].astype(bool)
        kept = np.asarray(frame.scan.faces)[keep]
        inside = in_region(vertices, joints, body.vertices, body.faces)
        canonical = np.asarray(read_mesh(mesh_path).vertices, dtype=np.float64)
        reposed = avatar.skin(canonical, frame.pose, frame.transl)
        frames[fid] = frame_summary(cycle_errors(vertices, reposed, kept, inside))
    for fid, f in frames.items():
        if f.get("vertices", 0) >= MIN_VERTICES:
            print(f"{fid:<20} {f['vertices']:6d} vertices  median {f['median_mm']:7.1f} mm  "
                  f"within 10 mm {f['within_10mm']:.2f}")
    total = pooled(frames)
    print(f"{total['frames']} frames with cloth between the legs: {total['within_10mm']:.3f} "
          f"of it within 10 mm; {total['frames_below_half']} frames below half")
    if args.json:
        Path(args.json).write_text(json.dumps({"frames": frames, "pooled": total}, indent=1))


if __name__ == "__main__":
    main()
