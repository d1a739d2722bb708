"""Shared helpers for tests that build models the way a run does (through TrainedRun)."""

from __future__ import annotations

from pathlib import Path

from scanimate.config import RunConfig
from scanimate.models.trained_run import TrainedRun


def skinning_setup(subject_dir: Path, cfg: RunConfig, run_dir: Path | None = None):
    """(run, subject, space, scans) of a subject as ``scanimate train`` prepares them; the run
    directory is not created."""
    run = TrainedRun(run_dir or Path("unused-run"), cfg, subject_dir)
    subject = run.subject()
    space = run.canonical_space(subject)
    return run, subject, space, run.posed_scans(subject, space)
