"""``scanimate refit RUN --out SUBJECT``: refine body poses with the trained avatar.

Example (an avatar trained on ``scanimate fit``'s bodies, its held-out frames refitted and
scored)::

    scanimate refit runs/me --out subjects/me-refit
    scanimate eval runs/me --data subjects/me-refit

With ``--split all`` every frame is refitted, and training again on the new subject gives an
avatar canonicalised with the better poses. A frame whose pose the run refined while training
(``RUN/poses.npz``) starts from that pose, any other frame from its fit. ``key=value``
settings are those of :class:`scanimate.config.RefitConfig`; the new subject's
``refit_config.yaml`` holds the ones it was refitted with. See ``docs/your_own_scans.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

SPLIT_CHOICES = ("both", "interp", "extrap", "train", "all")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``scanimate refit``."""
    parser.add_argument("run", type=Path, help="a run directory, as the train command writes it")
    parser.add_argument("--out", type=Path, required=True, metavar="SUBJECT",
                        help="subject folder to write: the input subject with the refined fits")
    parser.add_argument("--data", type=Path, default=None, metavar="SUBJECT",
                        help="subject to refit (default: the one the run was trained on)")
    parser.add_argument("--split", default="both", choices=SPLIT_CHOICES,
                        help="frames to refit: both (interp and extrap, default), one split, "
                             "or all")
    parser.add_argument("--frames", type=int, default=None, metavar="N",
                        help="at most N frames per split, spread evenly as `scanimate eval "
                             "--frames N` picks them (default: all)")
    parser.add_argument("--device", default="auto", help="auto, cpu or cuda[:N]")
    parser.add_argument("--force", action="store_true", help="replace an existing SUBJECT")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("overrides", nargs="*", metavar="key=value",
                        help="refit settings, e.g. iterations=600 w_prior=0.002 "
                             "(see scanimate.config.RefitConfig)")


def _frame_ids(ds, choice: str, max_frames: int | None) -> list[str]:
    """The ids to refit of a :class:`~scanimate.data.dataset.SubjectDataset` (all splits)."""
    from scanimate.data.dataset import select_frames
    from scanimate.errors import InputError

    if choice == "all":
        names = [s for s in ("train", "interp", "extrap") if ds.splits.get(s)]
    elif choice == "both":
        names = [s for s in ("interp", "extrap") if ds.splits.get(s)]
    else:
        names = [choice] if ds.splits.get(choice) else []
    ids = [fid for name in names for fid in select_frames(ds.splits[name], max_frames)]
    if not ids:
        raise InputError(f"subject has no frames in split {choice!r} to refit", ds.root)
    return ids


def run(args: argparse.Namespace) -> int:
    """Run ``scanimate refit``; returns the exit code."""
    import time

    from scanimate.animate.avatar import Avatar
    from scanimate.config import RefitConfig, parse_overrides
    from scanimate.data.dataset import SubjectDataset
    from scanimate.data.units import UNITS
    from scanimate.errors import InputError
    from scanimate.refit.output import RefinedFit, write_refit_subject
    from scanimate.refit.refine import Refitter
    from scanimate.utils.device import resolve_device
    from scanimate.utils.io import check_output_dir

    if args.frames is not None and args.frames < 1:
        raise InputError("--frames must be >= 1")
    if not Path(args.run).is_dir():
        raise InputError("run directory not found", args.run)
    config = parse_overrides(RefitConfig, list(args.overrides or []), "refit")
    check_output_dir(args.out, args.force)  # refuse before any work
    if config.problem():
        raise InputError(f"refit settings: {config.problem()}")
    t0 = time.perf_counter()
    avatar = Avatar(args.run, resolve_device(args.device), subject_dir=args.data)
    subject_dir = Path(args.data) if args.data else avatar.subject.root
    ds = SubjectDataset(subject_dir)
    ids = _frame_ids(ds, args.split, args.frames)
    refitter = Refitter(avatar, config)
    # frames the run refined while training start from its refined poses, frames between them
    # from the fit moved by their neighbours' corrections and from the fit (the better kept),
    # the rest from the fit
    refined = avatar.run.refined_poses()
    gap = avatar.cfg.poses.neighbour_gap
    bar = None
    if not args.quiet:
        from scanimate.utils.progress import progress_bar

        bar = progress_bar(total=len(ids), unit="frame", desc="refit", dynamic_ncols=True)
    fits, frames = [], {}
    try:
        for fid in ids:
            frame = ds[fid]
            starts = [(frame.pose, frame.transl)] if refined is None else \
                refined.starts(fid, frame.pose, frame.transl, gap)
            res = refitter.refit_best(frame.scan, starts,
                                      avatar.frame_motion(frame, subject_dir))
            fits.append(RefinedFit(fid, res.pose, res.transl / UNITS[frame.units], frame.betas,
                                   frame.pose_path))
            frames[fid] = {"scan_to_avatar_mm": [round(res.before_mm, 3),
                                                 round(res.after_mm, 3)],
                           "kept": res.kept, "seconds": round(res.seconds, 2)}
            if bar is not None:
                bar.set_postfix_str(f"{fid}: {res.before_mm:.2f} -> {res.after_mm:.2f} mm")
                bar.update()
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - t0
    before = [f["scan_to_avatar_mm"][0] for f in frames.values()]
    after = [f["scan_to_avatar_mm"][1] for f in frames.values()]
    summary = {"frames": len(ids), "kept": sum(f["kept"] for f in frames.values()),
               "scan_to_avatar_mm": [sum(before) / len(before), sum(after) / len(after)],
               "seconds": seconds, "seconds_per_frame": seconds / len(ids)}
    info = {"run": Path(args.run).resolve().name, "source": subject_dir.resolve().name,
            "split": args.split, "frames": ids, "config": config.to_json(),
            "report": "refit_report.json"}
    write_refit_subject(subject_dir, args.out, fits, info,
                        {"summary": summary, "frames": frames, "config": config.to_json()},
                        args.force, config=config)
    print(f"refitted {len(ids)} frames ({summary['kept']} improved) in {seconds:.1f} s "
          f"({summary['seconds_per_frame']:.2f} s per frame); scan to avatar, median: "
          f"{summary['scan_to_avatar_mm'][0]:.2f} -> {summary['scan_to_avatar_mm'][1]:.2f} mm "
          f"(mean over frames) -> {args.out}")
    return 0
