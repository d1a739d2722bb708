"""``scanimate fit``: fit the body to a folder of raw clothed scans and write a subject.

Example::

    scanimate fit my_scans/ --out subjects/me --extrap jump --every 5
    scanimate train subjects/me --out runs/me
    scanimate fit my_scans/ --out subjects/me2 track_iterations=50 refine_shape=true

``key=value`` settings are those of :class:`scanimate.config.FitConfig`; the subject's
``fit_config.yaml`` holds the ones it was fitted with. See ``docs/your_own_scans.md``.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from scanimate.config import BODY_MODELS
from scanimate.fit.scans import UNIT_CHOICES, UP_CHOICES

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``scanimate fit``."""
    parser.add_argument("scans", type=Path, metavar="SCANS_DIR",
                        help="folder of scans (PLY, OBJ with or without MTL/texture, GLB/glTF, "
                             "STL); names ending in _NNNN form sequences")
    parser.add_argument("--out", type=Path, required=True, metavar="SUBJECT",
                        help="subject folder to write (the layout `scanimate train` reads)")
    parser.add_argument("--body", default="anny24", choices=BODY_MODELS,
                        help="body model (smpl needs --body-path)")
    parser.add_argument("--body-path", default="", help="SMPL model file for --body smpl")
    parser.add_argument("--units", default="auto", choices=UNIT_CHOICES,
                        help="length unit of the scan files (auto: from a person's height)")
    parser.add_argument("--up", default="auto", choices=UP_CHOICES,
                        help="up axis of the scan files (auto: from the extent and the floor)")
    parser.add_argument("--landmarks", type=Path, metavar="FILE",
                        help="JSON of joint positions ({joint: [x, y, z]} for every frame, or "
                             "{\"frames\": {id: {joint: xyz}}}) in the scans' own coordinates")
    parser.add_argument("--extrap", default="", metavar="LIST",
                        help="comma-separated sequence names held out for extrapolation")
    parser.add_argument("--every", type=int, default=0, metavar="N",
                        help="hold out every N-th frame of the other sequences for "
                             "interpolation (0: none)")
    parser.add_argument("--max-faces", type=int, default=300_000,
                        help="simplify the written training scans to at most this many faces")
    parser.add_argument("--fit-faces", type=int, default=20_000,
                        help="the fitter samples its points from a copy of each scan simplified "
                             "to at most this many faces")
    parser.add_argument("--reject-mm", type=float, default=30.0,
                        help="reject a frame whose body lies this far outside the scan (mm)")
    parser.add_argument("--fps", type=float, default=30.0, help="frame rate of the sequences")
    parser.add_argument("--device", default="auto", help="auto, cpu or cuda[:N]")
    parser.add_argument("--workers", type=int, default=0, metavar="N",
                        help="processes that read and simplify the scans (0: one per core, "
                             "at most 4)")
    parser.add_argument("--force", action="store_true", help="replace an existing SUBJECT")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("overrides", nargs="*", metavar="key=value",
                        help="solver settings, e.g. track_iterations=50 outside_weight=5 "
                             "(see scanimate.config.FitConfig)")


def run(args: argparse.Namespace) -> int:
    """Run ``scanimate fit``; returns the exit code."""
    from scanimate.body import load_body_model
    from scanimate.config import FitConfig, parse_overrides
    from scanimate.errors import InputError
    from scanimate.fit.fitter import FitOptions, fit_scans
    from scanimate.fit.output import make_split, write_subject
    from scanimate.fit.prior import PosePrior
    from scanimate.fit.report import fit_pictures, report_dict, report_html
    from scanimate.fit.scans import find_scans
    from scanimate.utils.device import resolve_device
    from scanimate.utils.io import check_output_dir

    if (args.every < 0 or min(args.max_faces, args.fit_faces) < 1000 or not args.fps > 0
            or args.workers < 0):
        raise InputError("--every and --workers must be >= 0, --max-faces and --fit-faces "
                         ">= 1000 and --fps > 0")
    solver = parse_overrides(FitConfig, list(args.overrides or []), "fit")
    check_output_dir(args.out, args.force)  # refuse before any work
    if args.landmarks is not None and not args.landmarks.is_file():
        raise InputError("landmarks file not found", args.landmarks)
    extrap = [s.strip() for s in args.extrap.split(",") if s.strip()]
    files = find_scans(args.scans)
    make_split([f.id for f in files], [f.seq for f in files], extrap, args.every)  # refuse early
    body = load_body_model(args.body, path=args.body_path or None)
    options = FitOptions(units=args.units, up=args.up, max_faces=args.max_faces,
                         fit_faces=args.fit_faces, reject_mm=args.reject_mm,
                         workers=args.workers, solver=solver)
    bar = None
    if not args.quiet:
        from scanimate.utils.progress import progress_bar

        bar = progress_bar(total=0, unit="scan", dynamic_ncols=True)

    def progress(stage: str, done: int, total: int) -> None:
        if bar is not None:
            bar.set_description(stage)
            bar.total = total
            bar.n = done
            bar.refresh()

    try:
        result = fit_scans(args.scans, body, options, resolve_device(args.device),
                           args.landmarks, PosePrior.load(), progress)
    finally:
        if bar is not None:
            bar.close()
    for r in result.rejected:
        log.warning("scanimate: warning: rejected %s: %s", r["file"], r["reason"])
    ids = [f.file.id for f in result.fits]
    split = make_split(ids, [f.file.seq for f in result.fits], extrap, args.every)
    report = report_dict(result, options, split)
    write_subject(args.out, result, body, split, report, report_html(report),
                  fit_pictures(result, body), args.fps, args.scans.resolve().name, args.force,
                  config=solver)
    s = report["summary"]
    loose = result.detected.get("loose_cloth") or []
    if loose:
        print(f"loose cloth around the {' and '.join(loose)} in most scans: fits judged region "
              "by region, not on the share of the whole scan (check_loose_share)")
    print(f"fitted {s['frames']} scans ({s['rejected']} rejected) in "
          f"{result.seconds['total']:.1f} s ({result.seconds['per_frame']:.2f} s per frame); "
          f"scans in {result.world.units} ({result.detected['units']}), up "
          f"{result.world.up} ({result.detected['up']}); body outside the scans: mean "
          f"{s['outside_mm_mean']:.1f} mm -> {args.out} (fit_report.html)")
    return 0
