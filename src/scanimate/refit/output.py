"""Writing a refitted subject: the input subject with some frames' fits replaced.

Every file of the input subject is linked into the new one (hard links, copies where the file
system has none), but the fit files of the refined frames, written anew as ``<id>.npz`` (pose
(72,) radians, transl (3,) in the scan file's units, betas (K,)) beside the scan, and
``subject.json``, which gains a ``refit`` entry. ``refit_report.json`` lists each frame's
residuals. As :mod:`scanimate.fit.output`, the subject is written into a sibling temporary
folder that replaces ``out`` only when complete.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanimate.data.dataset import write_fit
from scanimate.errors import InputError
from scanimate.utils.io import (
    atomic_write_json,
    check_output_dir,
    staged_directory,
)


@dataclass
class RefinedFit:
    """The new fit of one frame: pose (72,) radians, transl (3,) in the units of the scan
    file (as the subject's fit files hold it), betas (K,); ``replaces`` the frame's old fit
    file."""

    frame_id: str
    pose: np.ndarray
    transl: np.ndarray
    betas: np.ndarray
    replaces: Path


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def write_refit_subject(source: Path, out: Path, fits: list[RefinedFit], refit_info: dict,
                        report: dict, force: bool) -> None:
    """Write ``source`` with ``fits`` in place of those frames' fit files into ``out``.

    Args:
        refit_info: recorded under ``refit`` in the new ``subject.json``.
        report: written as ``refit_report.json``.

    Raises:
        InputError: ``out`` is ``source`` or inside it, or exists without ``force``.
    """
    source, out = Path(source).resolve(), Path(out)
    target = out.resolve()
    if target == source or source in target.parents:
        raise InputError("the refitted subject must be written outside the input subject", out)
    check_output_dir(out, force)
    replaced = {f.replaces.resolve() for f in fits}
    meta = json.loads((source / "subject.json").read_text())
    meta["name"] = target.name
    meta["refit"] = refit_info
    with staged_directory(out) as tmp:
        for folder, dirs, files in os.walk(source):
            rel = Path(folder).relative_to(source)
            dirs[:] = [d for d in dirs if not d.startswith(".")]
            (tmp / rel).mkdir(exist_ok=True)
            for name in files:
                src = Path(folder) / name
                if name.startswith(".") or src.resolve() in replaced or (
                        rel == Path(".") and name in ("subject.json", "refit_report.json")):
                    continue
                _link_or_copy(src, tmp / rel / name)
        for fit in fits:
            folder = tmp / fit.replaces.resolve().parent.relative_to(source)
            write_fit(folder / f"{fit.frame_id}.npz", fit.pose, fit.transl, fit.betas)
        atomic_write_json(tmp / "subject.json", meta)
        atomic_write_json(tmp / "refit_report.json", report)
