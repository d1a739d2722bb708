"""Side-by-side picture of trained runs posed in the same held-out frames, against the reference.

One row per frame: the reference (the GT posed mesh where the subject has one, else the scan),
then each run's avatar in the frame's fit, coloured by each vertex's distance to the reference
(blue 0 mm .. red at ``--max-error`` mm), seen from the front. A run whose surface sees the
recent motion is posed with the frame's (docs/method.md#recent-motion). Used for the
before/after pictures of docs/.

    python scripts/picture_runs.py SUBJECT --run "pose only=RUN_A" --run "with motion=RUN_B" \
        --frame dance_0006 --frame lunge_0004 --out docs/images/skirt_motion.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("subject", type=Path)
    parser.add_argument("--run", action="append", required=True, metavar="LABEL=RUN")
    parser.add_argument("--frame", action="append", required=True, metavar="ID")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--res", type=int, default=128)
    parser.add_argument("--max-error", type=float, default=30.0, help="mm, red")
    parser.add_argument("--size", type=int, nargs=2, default=(220, 300), metavar=("W", "H"))
    args = parser.parse_args(argv)

    from scanimate.animate.avatar import Avatar
    from scanimate.data.dataset import SubjectDataset
    from scanimate.eval.between_legs import sample_reference
    from scanimate.eval.metrics import MM_PER_M
    from scanimate.eval.surface import avatar_mesh, reference_mesh
    from scanimate.mesh.distance import closest_points
    from scanimate.render.colormap import HEAT, colormap
    from scanimate.render.raster import contact_sheet, render, write_png

    runs = []
    for item in args.run:
        label, _, path = item.partition("=")
        runs.append((label, Avatar(Path(path), subject_dir=args.subject)))
    ds = SubjectDataset(args.subject)
    tiles, labels = [], []
    grey = np.array([0.75, 0.75, 0.78])
    for fid in args.frame:
        frame = ds[fid]
        ref, kind = reference_mesh(frame, ds.units)
        preds = [avatar_mesh(avatar, frame, args.res, subject_dir=args.subject)
                 for _, avatar in runs]
        both = np.concatenate([ref.vertices, *(p.vertices for p in preds)])
        bounds = np.stack([both.min(0), both.max(0)])
        tiles.append(render(ref.vertices, ref.faces, np.tile(grey, (len(ref.vertices), 1)),
                            tuple(args.size), 0.0, bounds))
        labels.append(f"{fid}: {kind}")
        points, _ = sample_reference(ref.vertices, ref.faces, 20000, 0)
        for (label, _), pred in zip(runs, preds, strict=True):
            dist_mm = closest_points(pred.vertices, ref.vertices, ref.faces)[0] * MM_PER_M
            back_mm = closest_points(points, pred.vertices, pred.faces)[0] * MM_PER_M
            tiles.append(render(pred.vertices, pred.faces,
                                colormap(dist_mm, args.max_error, stops=HEAT),
                                tuple(args.size), 0.0, bounds))
            labels.append(f"{label}: {back_mm.mean():.1f} mm")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_png(args.out, contact_sheet(tiles, labels, columns=1 + len(runs)))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
