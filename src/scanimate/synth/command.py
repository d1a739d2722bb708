"""``scanimate synth``: write a synthetic scanned subject with exact ground truth.

Example::

    scanimate synth --out data/subject0 --preset default --seed 0 --preview
    scanimate synth --out data/skirt --garments tshirt,skirt --motions walk,squat:30,cmu_01_01
"""

from __future__ import annotations

import argparse
import time

from scanimate.synth.cloth.templates import CLOTH_GARMENTS
from scanimate.synth.garments import GARMENTS
from scanimate.synth.motions import PROCEDURAL


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``scanimate synth``."""
    from scanimate.synth.subject import PRESETS

    parser.add_argument("--out", required=True, metavar="DIR", help="subject directory to write")
    parser.add_argument("--preset", default="default", choices=sorted(PRESETS),
                        help="recipe: 'default' (anny24, ~100 frames), 'tiny' (small body, "
                             "12 frames, for tests), or 'loose' (a Blender-simulated long "
                             "dress; 'loose-skirt', 'loose-trousers': knee-length skirt, wide "
                             "trousers; needs the optional bpy)")
    parser.add_argument("--seed", type=int, default=0, help="seed of shape, colours, noise")
    parser.add_argument("--garments", metavar="LIST",
                        help=f"comma-separated, one top and one bottom from {', '.join(GARMENTS)}"
                             f"; or a simulated bottom from {', '.join(CLOTH_GARMENTS)}")
    parser.add_argument("--motions", metavar="LIST",
                        help="training motions NAME[:FRAMES],...: procedural "
                             f"({', '.join(PROCEDURAL)}), built-in clips (cmu_01_01, "
                             "cmu_01_03) or .bvh/.npz files")
    parser.add_argument("--extrap-motions", metavar="LIST",
                        help="extrapolation (held-out) motions, same syntax")
    parser.add_argument("--units", choices=("m", "mm"), default="m",
                        help="units of the written meshes and translations")
    parser.add_argument("--noise", type=float, metavar="MM",
                        help="scanner position noise, standard deviation in mm (default 1)")
    parser.add_argument("--pose-noise", type=float, default=0.0, metavar="RAD",
                        help="noise added to the written body-fit poses (std, radians)")
    parser.add_argument("--cell", type=float, metavar="MM",
                        help="re-meshing resolution of the scans in mm (preset: 5, tiny 10)")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="worker processes for the frames (preset: 2, tiny 1)")
    parser.add_argument("--cloth-cache", metavar="DIR",
                        help="cache of simulated garments (default ~/.cache/scanimate/cloth, "
                             "or $SCANIMATE_CACHE/cloth)")
    parser.add_argument("--cloth-lead-in", type=float, metavar="PERIODS",
                        help="periods of each procedural motion the simulated garment goes "
                             "through before its first frame, so its cloth swings as in a "
                             "motion that has been going on (preset: 0)")
    parser.add_argument("--preview", action="store_true", help="also write DIR/preview.png")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing non-empty DIR (as a whole)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    """Run ``scanimate synth``; returns the exit code."""
    from scanimate.synth.subject import make_config, synthesize_subject

    cfg = make_config(
        preset=args.preset, seed=args.seed, garments=args.garments, motions=args.motions,
        extrap_motions=args.extrap_motions, units=args.units, noise_mm=args.noise,
        pose_noise=args.pose_noise, cell_mm=args.cell, workers=args.workers,
        cloth_lead_in=args.cloth_lead_in,
    )
    start = time.perf_counter()
    out = synthesize_subject(args.out, preview=args.preview, force=args.force,
                             progress=not args.quiet,
                             config=cfg, cloth_cache=args.cloth_cache)
    n_frames = sum(n for _, n in cfg.train + cfg.extrap)
    print(f"wrote {out} ({n_frames} frames, {', '.join(cfg.garments)}) "
          f"in {time.perf_counter() - start:.1f} s")
    if args.preview:
        print(f"preview: {out / 'preview.png'}")
    return 0
