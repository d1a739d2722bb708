"""``scanimate eval RUN_DIR [--data SUBJECT_DIR] [--split interp|extrap|both] [--json FILE]
[--baseline-run GLOBAL_RUN_DIR] [--res 128] [--picture DIR] [--frames N]
[--poses per-method|shared|both] [--refit-setting KEY=VALUE]``.

Poses the trained avatar for every held-out frame of the split(s) and prints D_s2m, D_n,
Chamfer and the between-the-legs share (:mod:`scanimate.eval.between_legs`; "-" where no frame
has cloth between the legs) against the GT posed meshes (or the raw scans where there is no
GT), next to the naked-body, rigged-scan and (with ``--baseline-run``) global-pose-encoding
baselines. With ``--poses both`` (the default) two tables: first the headline, each method in
the frame's pose refined for its own surface against the frame's scan
(:mod:`scanimate.eval.surface`), then every method in the data subject's poses (the fit's).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from scanimate.config import RefitConfig, add_settings_option
from scanimate.errors import ConfigError, InputError

SPLIT_CHOICES = ("interp", "extrap", "both", "train")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", type=Path, help="a run directory, as the train command writes it")
    parser.add_argument("--data", type=Path, default=None,
                        help="subject directory (default: the one the run was trained on)")
    parser.add_argument("--split", default="both",
                        help="interp, extrap, both (default; the non-empty ones) or train")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    parser.add_argument("--baseline-run", type=Path, default=None,
                        help="a run trained with geometry.pose_encoding=global, scored alike")
    parser.add_argument("--res", type=int, default=128, help="mesh on ~R^3 cubic cells")
    parser.add_argument("--picture", type=Path, default=None,
                        help="folder for <split>.png: GT | ours | ours coloured by error")
    parser.add_argument("--frames", type=int, default=None,
                        help="at most N frames per split, spread evenly (default: all)")
    parser.add_argument("--video", type=Path, default=None,
                        help="folder for <split>.mp4: GT | prediction | error, side by side")
    parser.add_argument("--points", type=int, default=20000,
                        help="points sampled per mesh (default 20000)")
    parser.add_argument("--seed", type=int, default=0, help="sampling seed")
    parser.add_argument("--rig-frame", default=None,
                        help="scan of the rigged-scan baseline (default: first train frame)")
    parser.add_argument("--no-baselines", action="store_true",
                        help="skip the naked-body and rigged-scan baselines")
    parser.add_argument("--poses", default="both", choices=("per-method", "shared", "both"),
                        help="score each method in poses refined for its own surface "
                             "(per-method), every method in the subject's fits (shared), or "
                             "both tables, the per-method one first (default)")
    add_settings_option(parser, "--refit-setting", RefitConfig,
                        "the per-method pose refinement (the evaluation starts from passes=3 "
                        "iterations=450)",
                        "iterations=100")
    parser.add_argument("--device", default="auto", help="auto, cpu or cuda[:N]")


def _check_args(args: argparse.Namespace) -> None:
    if args.split not in SPLIT_CHOICES:
        raise ConfigError(f"unknown split {args.split!r}; choose from {', '.join(SPLIT_CHOICES)}")
    if args.res < 16:
        raise ConfigError("--res must be >= 16")
    if args.frames is not None and args.frames < 1:
        raise ConfigError("--frames must be >= 1")
    if args.points < 100:
        raise ConfigError("--points must be >= 100")
    for name, path in (("run", args.run), ("baseline run", args.baseline_run)):
        if path is not None and not Path(path).is_dir():
            raise InputError(f"{name} directory not found", path)


EVAL_REFINEMENT = ("passes=3", "iterations=450")
"""The evaluation's own defaults for the per-method refinement, over RefitConfig's (which
``scanimate refit`` keeps): a held-out frame starts at the fit, farther from its pose than a
refit's frames, and every method is scored in the pose the refinement reaches, so the score
should depend on the surface rather than on where the search stopped."""


def _refit_config(args: argparse.Namespace):
    """The :class:`~scanimate.config.RefitConfig` of :data:`EVAL_REFINEMENT` and then
    ``--refit-setting`` (checked)."""
    from scanimate.config import parse_overrides

    config = parse_overrides(RefitConfig, [*EVAL_REFINEMENT, *(args.refit_setting or [])],
                             "refit")
    if config.problem():
        raise ConfigError(f"--refit-setting: {config.problem()}")
    return config


def _splits(subject_dir: Path, choice: str) -> list[str]:
    """The splits to score; "both" keeps the non-empty ones of interp and extrap."""
    from scanimate.data.dataset import SubjectDataset

    if choice != "both":
        return [choice]
    ds = SubjectDataset(subject_dir)
    chosen = [s for s in ("interp", "extrap") if ds.splits.get(s)]
    if not chosen:
        raise InputError("subject has no interp or extrap frames to evaluate on", subject_dir)
    return chosen


def run(args: argparse.Namespace) -> int:
    import sys

    from scanimate.animate.avatar import Avatar
    from scanimate.eval.color import color_errors, format_color_table
    from scanimate.eval.surface import BASELINES, evaluate_split, format_report
    from scanimate.utils.device import resolve_device
    from scanimate.utils.io import atomic_write_json

    _check_args(args)
    refit = _refit_config(args)
    device = resolve_device(args.device)
    avatar = Avatar(args.run, device, subject_dir=args.data)
    subject_dir = Path(args.data) if args.data else avatar.subject.root
    baseline = None
    if args.baseline_run is not None:
        baseline = Avatar(args.baseline_run, device, subject_dir=subject_dir)
    results = {}
    baseline_colors: dict = {}  # GT canonical mesh and nearest-scan colours, once for all splits
    splits = _splits(subject_dir, args.split)
    # "ours" posed once per frame, for the surface figures, the colours and the video
    meshes: dict[str, dict] = {s: {} for s in splits}
    for split in splits:
        picture = None if args.picture is None else Path(args.picture) / f"{split}.png"
        print(f"evaluating {split} ...", file=sys.stderr, flush=True)
        results[split] = evaluate_split(
            avatar, subject_dir, split, resolution=args.res, num_points=args.points,
            seed=args.seed, baselines=() if args.no_baselines else BASELINES,
            global_avatar=baseline, rig_frame=args.rig_frame, max_frames=args.frames,
            picture=picture, ours_meshes=meshes[split], poses=args.poses, refit=refit)
        results[split]["color"] = color_errors(avatar, subject_dir, split,
                                               resolution=args.res, max_frames=args.frames,
                                               posed_meshes=meshes[split],
                                               baseline_cache=baseline_colors)
    print(format_report(results))
    colors = format_color_table(results)
    if colors:
        print()
        print(colors)
    if args.json:
        atomic_write_json(args.json, {
            "run": str(args.run), "data": str(subject_dir),
            "baseline_run": None if args.baseline_run is None else str(args.baseline_run),
            "poses": args.poses, "refit_config": refit.to_json(), "splits": results})
        print(f"json: {args.json}")
    for res in results.values():
        if "picture" in res:
            print(f"picture: {res['picture']}")
    if args.video is not None:
        from scanimate.eval.video import split_video

        for split in splits:
            path = Path(args.video) / f"{split}.mp4"
            n = split_video(path, avatar, subject_dir, split, args.res, args.frames,
                            posed_meshes=meshes[split])
            print(f"video: {path} ({n} frames: GT | prediction | error)")
    return 0
