"""``scanimate train SUBJECT_DIR --out RUN_DIR [--preset fast|paper] [--stages ...] [k=v ...]``."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from scanimate import config as C
from scanimate.errors import ConfigError, InputError

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("subject", type=Path, help="subject directory (scans + fits)")
    parser.add_argument("--out", type=Path, required=True, help="run directory")
    parser.add_argument("--preset", default="fast", help="fast (2 CPU cores) or paper")
    parser.add_argument("--stages", default=None,
                        help=f"comma-separated stages to run, from: {', '.join(C.STAGES)} "
                        "(default: all; without texture when the scans have no colours)")
    parser.add_argument("--resume", action="store_true", help="continue an existing run")
    parser.add_argument("--force", action="store_true", help="delete an existing run first")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument("overrides", nargs="*", metavar="key=value",
                        help="config overrides, e.g. skinning.joint.epochs=5 seed=1")


def stage_report(stage: str, summary: dict, run) -> str:
    """One line per finished stage of ``run`` (a :class:`~scanimate.models.trained_run.
    TrainedRun`): its time and main figures."""
    canonical_dir = run.canonical_dir
    if stage == "skinning":
        times = ", ".join(f"{k} {v:.1f} s" for k, v in summary["times"].items())
        return (f"skinning done ({times}); kept scan area "
                f"{100 * summary['kept_area_fraction']:.1f} %; canonical scans in "
                f"{canonical_dir}")
    losses = ", ".join(f"{k} {v:.4f}" for k, v in summary["losses"].items() if k != "lr")
    line = f"{stage} done ({summary['seconds']:.1f} s); last losses: {losses}"
    poses = summary.get("poses")
    if poses:
        line += (f"; {poses['frames']} training poses refined (largest joint change "
                 f"{poses['max_joint_change_deg_mean']:.1f} deg on average, translation "
                 f"{poses['transl_change_mm_mean']:.1f} mm; per frame: "
                 f"{run.pose_report_html_path})")
    return line


def colour_plan(subject, stages: list[str], explicit: bool) -> tuple[list[str], str | None]:
    """The stages to run given which scans of the train split have vertex colours, and the
    line to tell the user (None: nothing to say). Decided from the loaded frames, before any
    training.

    * no scan has colours: the texture stage is dropped from the default stages (line
      "no colours in the scans: no texture stage"); asked for by name (``--stages``) it is a
      one-line :class:`~scanimate.errors.InputError` naming the subject;
    * some scans have colours: the texture stage learns from those only (a line says how many);
    * every scan has colours: nothing changes.
    """
    if "texture" not in stages:
        return stages, None
    coloured = [f.scan.colors is not None for f in subject.frames]
    if all(coloured):
        return stages, None
    if not any(coloured):
        if explicit:
            raise InputError("the scans have no vertex colours, so there is no texture to "
                             "learn; leave texture out of --stages", subject.root)
        return [s for s in stages if s != "texture"], "no colours in the scans: no texture stage"
    return stages, (f"colours in {sum(coloured)} of {len(coloured)} scans: the texture stage "
                    "learns from those")


def run(args: argparse.Namespace) -> int:
    from scanimate.models.trained_run import TrainedRun
    from scanimate.train import distributed as D
    from scanimate.train.logger import RunLogger
    from scanimate.train.run import train_geometry_stage, train_skinning, train_texture_stage
    from scanimate.utils.device import resolve_device, resolve_precision

    explicit = args.stages is not None
    stages = ([s.strip() for s in args.stages.split(",") if s.strip()] if explicit
              else list(C.STAGES))
    unknown = [s for s in stages if s not in C.STAGES]
    if unknown:
        raise ConfigError(f"unknown stage(s) {', '.join(unknown)}; choose from "
                          f"{', '.join(C.STAGES)}")
    if args.resume and args.force:
        raise ConfigError("--resume and --force exclude each other")
    for item in args.overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not key=value")
    if not Path(args.subject).is_dir():
        raise InputError("subject directory not found", args.subject)
    cfg = C.load_config(args.preset, args.overrides)
    cfg.subject = str(Path(args.subject).resolve())
    for key in ("pose_encoding", "bridged_pose_encoding"):  # before the skinning stage
        value = getattr(cfg.geometry, key)
        if value is not None and value not in ("local", "global"):
            raise ConfigError(f"geometry.{key} must be local or global, got {value!r}")
    for key in ("near_surface", "bridged_near_surface"):
        value = getattr(cfg.geometry, key)
        if value is not None and not float(value) >= 0:
            raise ConfigError(f"geometry.{key} must be a weight >= 0, got {value!r}")
    for key in ("gap_share", "bridged_gap_share"):
        value = getattr(cfg.geometry, key)
        if value is not None and not 0 <= float(value) < 1:
            raise ConfigError(f"geometry.{key} must be a share in [0, 1), got {value!r}")
    for key in ("motion_lags", "bridged_motion_lags"):
        value = getattr(cfg.geometry, key)
        if value is not None and not all(float(lag) > 0 for lag in value):
            raise ConfigError(f"geometry.{key} must be positive seconds, got {list(value)}")
    if not float(cfg.geometry.motion_break_speed) > 0:
        raise ConfigError(f"geometry.motion_break_speed must be > 0 radians per second, "
                          f"got {cfg.geometry.motion_break_speed!r}")
    if not 0 <= float(cfg.geometry.motion_min_share) <= 1:
        raise ConfigError(f"geometry.motion_min_share must be a share in [0, 1], "
                          f"got {cfg.geometry.motion_min_share!r}")
    if not 0 < cfg.geometry.gap_threshold <= 0.5:
        raise ConfigError(f"geometry.gap_threshold must be in (0, 0.5], "
                          f"got {cfg.geometry.gap_threshold!r}")
    if cfg.geometry.near_surface_band <= 0 or cfg.geometry.near_surface_points < 1:
        raise ConfigError("geometry.near_surface_band must be > 0 metres and "
                          "geometry.near_surface_points at least 1")
    from scanimate.nets.skinning import PRIOR_FIELDS

    for key in ("prior_field", "bridged_prior_field"):
        value = getattr(cfg.skinning.net, key)
        if value is not None and value not in PRIOR_FIELDS:
            raise ConfigError(f"skinning.net.{key} must be one of {', '.join(PRIOR_FIELDS)}, "
                              f"got {value!r}")
    for key in ("prior_diffusion_margin", "prior_legs_margin"):
        if not float(getattr(cfg.skinning.net, key)) >= 0:
            raise ConfigError(f"skinning.net.{key} must be >= 0 metres, "
                              f"got {getattr(cfg.skinning.net, key)!r}")
    device = resolve_device(cfg.device)
    resolve_precision(cfg.precision, device)  # a bad value fails before the run is made
    D.init_from_env(device)
    TrainedRun.check_creatable(args.out, args.resume, args.force)  # before the long read
    run_ = TrainedRun(args.out, cfg)
    subject = run_.subject()  # every scan read and checked before the run directory is made
    stages, note = colour_plan(subject, stages, explicit)
    if D.is_main():
        TrainedRun.create(args.out, cfg, resume=args.resume, force=args.force)
        if note:
            print(note)
    D.barrier()
    runners = {"skinning": train_skinning, "geometry": train_geometry_stage,
               "texture": train_texture_stage}
    for stage in C.STAGES:
        if stage not in stages:
            continue
        if args.resume and run_.stage_complete(stage):
            if D.is_main():
                print(f"{stage}: already complete, skipped")
            continue
        logger = RunLogger(run_.log_dir, every=cfg.log_every, enabled=D.is_main())
        summary = runners[stage](run_, subject, resume=args.resume, progress=not args.quiet,
                                 logger=logger)
        logger.close()
        if D.is_main():
            print(stage_report(stage, summary, run_))
    return 0
