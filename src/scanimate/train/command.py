"""``scanimate train SUBJECT_DIR --out RUN_DIR [--preset fast|paper] [--stages ...] [k=v ...]``."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from scanimate.errors import ConfigError, InputError
from scanimate.train import config as C

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("subject", type=Path, help="subject directory (scans + fits)")
    parser.add_argument("--out", type=Path, required=True, help="run directory")
    parser.add_argument("--preset", default="fast", help="fast (2 CPU cores) or paper")
    parser.add_argument("--stages", default=",".join(C.STAGES),
                        help=f"comma-separated stages to run, from: {', '.join(C.STAGES)}")
    parser.add_argument("--resume", action="store_true", help="continue an existing run")
    parser.add_argument("--force", action="store_true", help="delete an existing run first")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument("overrides", nargs="*", metavar="key=value",
                        help="config overrides, e.g. skinning.joint.epochs=5 seed=1")


def stage_report(stage: str, summary: dict, canonical_dir: Path) -> str:
    """One line per finished stage: its time and main figures."""
    if stage == "skinning":
        times = ", ".join(f"{k} {v:.1f} s" for k, v in summary["times"].items())
        return (f"skinning done ({times}); kept scan area "
                f"{100 * summary['kept_area_fraction']:.1f} %; canonical scans in "
                f"{canonical_dir}")
    losses = ", ".join(f"{k} {v:.4f}" for k, v in summary["losses"].items() if k != "lr")
    return f"{stage} done ({summary['seconds']:.1f} s); last losses: {losses}"


def run(args: argparse.Namespace) -> int:
    from scanimate.models.trained_run import TrainedRun
    from scanimate.train import distributed as D
    from scanimate.train.logger import RunLogger
    from scanimate.train.run import train_geometry_stage, train_skinning, train_texture_stage
    from scanimate.utils.device import resolve_device, resolve_precision

    stages = [s.strip() for s in args.stages.split(",") if s.strip()]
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
    device = resolve_device(cfg.device)
    resolve_precision(cfg.precision, device)  # a bad value fails before the run is made
    D.init_from_env(device)
    if D.is_main():
        TrainedRun.create(args.out, cfg, resume=args.resume, force=args.force)
    D.barrier()
    run_ = TrainedRun(args.out, cfg)
    subject = run_.subject()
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
            print(stage_report(stage, summary, run_.canonical_dir))
    return 0
