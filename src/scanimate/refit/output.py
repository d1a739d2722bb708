"""Writing a refitted subject: the input subject with some frames' fits replaced.

Every file of the input subject is linked into the new one (hard links, copies where the file
system has none), but the fit files of the refined frames, written anew where a writer puts a
fit (:meth:`scanimate.data.subject_dir.SubjectDir.fit_path`: pose (72,) radians, transl (3,)
in the scan file's units, betas (K,)), and ``subject.json``, which gains a ``refit`` entry.
``refit_report.json`` lists each frame's residuals, ``refit_config.yaml`` the settings of the
refit (:class:`scanimate.config.RefitConfig`). As :mod:`scanimate.fit.output`, the subject is
written into a sibling temporary folder that replaces ``out`` only when complete
(:meth:`~scanimate.data.subject_dir.SubjectDir.create`).
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from scanimate.config import RefitConfig, to_yaml
from scanimate.data.subject_dir import SubjectDir
from scanimate.errors import InputError
from scanimate.utils.io import atomic_write_json, check_output_dir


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
                        report: dict, force: bool, *, config: RefitConfig) -> None:
    """Write ``source`` with ``fits`` in place of those frames' fit files into ``out``.

    Args:
        refit_info: recorded under ``refit`` in the new ``subject.json``.
        report: written as ``refit_report.json``.
        config: the settings of the refit, written as ``refit_config.yaml``.

    Raises:
        InputError: ``out`` is ``source`` or inside it, or exists without ``force``.
    """
    source, out = Path(source).resolve(), Path(out)
    target = out.resolve()
    if target == source or source in target.parents:
        raise InputError("the refitted subject must be written outside the input subject", out)
    check_output_dir(out, force)
    replaced = {f.replaces.resolve() for f in fits}
    old = SubjectDir(source)
    rewritten = {old.meta_path.name, old.refit_report_path.name, old.refit_config_path.name}
    meta = old.meta
    with SubjectDir.create(out, force) as new:
        for folder, dirs, files in os.walk(source):
            rel = Path(folder).relative_to(source)
            dirs[:] = [d for d in dirs if not d.startswith(".")]
            (new.root / rel).mkdir(exist_ok=True)
            for name in files:
                src = Path(folder) / name
                if name.startswith(".") or src.resolve() in replaced or (
                        rel == Path(".") and name in rewritten):
                    continue
                _link_or_copy(src, new.root / rel / name)
        for fit in fits:
            new.write_fit(fit.frame_id, fit.pose, fit.transl, fit.betas)
        new.write_meta(replace(meta, name=new.name, refit=refit_info))
        atomic_write_json(new.refit_report_path, report)
        new.refit_config_path.write_text(to_yaml(config), encoding="utf-8")
