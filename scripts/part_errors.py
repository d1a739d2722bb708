"""Where on the body an avatar's error lies: the distance from each reference vertex to the
posed avatar, averaged per body part, for one or more runs in the same frames.

    python scripts/part_errors.py --run "true fits=RUN_A@SYNTH_SUBJECT" --run "fitted=RUN_B" \
        --data FITTED_SUBJECT --frames walk_0010,squat_0015 [--res 128] [--json parts.json]

Each run's avatar is posed in the frame's pose as that run knows it: the refined pose of a
frame it trained on (``RUN/poses.npz``), else the fit of the subject after ``@`` (default
``--data``; a subject that ``scanimate synth`` wrote holds the true poses). The reference is
``--data``'s ground-truth mesh of the frame, 50k points drawn on it by area (as D_s2m draws
them); each point is given to the body part of its nearest body vertex (``--data``'s body in
its fit; the part: that vertex's joint of largest skinning weight, grouped as below), and its
distance to the avatar's surface is measured as D_s2m measures it (to the closest point on
the posed mesh). The distance is one-sided (reference to avatar), so a part the avatar lacks
counts and an extra piece does not; means in mm. Prints a
table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

GROUPS = {"head and neck": (12, 15), "torso": (0, 3, 6, 9, 13, 14),
          "upper arms": (16, 17, 18, 19), "forearms and hands": (20, 21, 22, 23),
          "thighs": (1, 2, 4, 5), "shins and feet": (7, 8, 10, 11)}
"""Body parts by SMPL joint index (every joint in one part)."""


def part_errors(avatar, frames, poses, groups: dict[str, tuple[int, ...]], res: int,
                units: str = "m") -> dict[str, float]:
    """Mean reference-to-avatar distance (mm) per part over ``frames`` (the data's loaded
    frames with ground truth, scans in ``units``), the avatar posed as ``poses(frame)`` gives
    ((72,), (3,))."""
    from pykdtree.kdtree import KDTree

    from scanimate.eval.metrics import closest_points
    from scanimate.eval.surface import reference_mesh
    from scanimate.mesh.sampling import sample_surface

    body = avatar.subject.body
    label = np.asarray(body.weights).argmax(axis=1)
    found: dict[str, list[np.ndarray]] = {g: [] for g in groups}
    for frame in frames:
        pose, transl = poses(frame)
        mesh = avatar.pose_mesh(pose, transl, resolution=res)
        gt = reference_mesh(frame, units)[0]
        ref, _ = sample_surface(np.asarray(gt.vertices), np.asarray(gt.faces), 50000, 1)
        ref = ref.astype(np.float64)
        dist, _, _ = closest_points(ref, np.asarray(mesh.vertices), np.asarray(mesh.faces))
        betas = torch.as_tensor(np.asarray(frame.betas), dtype=torch.float32) if len(
            frame.betas) else None
        with torch.no_grad():
            fitted = body.forward(torch.as_tensor(np.asarray(frame.pose)[None],
                                                  dtype=torch.float32), betas,
                                  torch.as_tensor(np.asarray(frame.transl)[None],
                                                  dtype=torch.float32)).vertices[0]
        _, nearest = KDTree(fitted.double().numpy()).query(ref, k=1)
        part = label[nearest]
        for name, joints in groups.items():
            found[name].append(1000.0 * dist[np.isin(part, joints)])
    out = {name: float(np.concatenate(d).mean()) if sum(len(x) for x in d) else float("nan")
           for name, d in found.items()}
    out["all"] = float(np.concatenate([np.concatenate(d) for d in found.values()]).mean())
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", action="append", required=True, metavar="NAME=RUN[@SUBJECT]")
    parser.add_argument("--data", type=Path, required=True,
                        help="subject with ground-truth meshes")
    parser.add_argument("--frames", required=True, help="frame ids, comma-separated")
    parser.add_argument("--res", type=int, default=128)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()

    from scanimate.animate.avatar import Avatar
    from scanimate.data.dataset import SubjectDataset

    ids = [f for f in args.frames.split(",") if f]
    data = SubjectDataset(args.data, split=None)
    frames = [data[fid] for fid in ids]
    if any(f.gt_path is None for f in frames):
        raise SystemExit("error: --data has no ground-truth mesh for some of the frames")
    result = {}
    for spec in args.run:
        name, _, run = spec.rpartition("=")
        run, _, fits_dir = run.partition("@")
        avatar = Avatar(run)
        refined = avatar.run.refined_poses()
        fits = SubjectDataset(fits_dir, split=None) if fits_dir else data

        def poses(frame, refined=refined, fits=fits):
            own = None if refined is None else refined.get(frame.id)
            if own is not None:
                return own
            fit = fits[frame.id]
            return np.asarray(fit.pose), np.asarray(fit.transl)

        result[name or run] = part_errors(avatar, frames, poses, GROUPS, args.res,
                                          data.units)
    names = [*GROUPS, "all"]
    print("| run | " + " | ".join(names) + " |")
    print("|---|" + "---:|" * len(names))
    for name, row in result.items():
        print(f"| {name} | " + " | ".join(f"{row[n]:.2f}" for n in names) + " |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"frames": ids, "runs": result}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
