"""Writing a fitted subject, in the layout of :class:`scanimate.data.subject_dir.SubjectDir`
(what ``scanimate train`` reads), and nothing half-written.

What ``scanimate fit`` puts there: ``subject.json`` (body model, betas, units "m", fps, split,
``source``, and ``fit``: the world the scans were converted by, detection, report and config
file names, frame counts), ``minimal_body.ply`` (the fitted shape at rest), each accepted
scan in metres, y up, with vertex colours, as compact arrays (float32, faces sorted), its fit
(pose (72,) radians, transl (3,) metres, the subject's betas (K,)), ``fit_report.json``
(per-frame residuals, rejected frames, timings), ``fit_config.yaml`` (the solver settings,
:class:`scanimate.config.FitConfig`) and ``fit_report.html`` with its pictures.

The subject is written into a sibling temporary folder that replaces it only when complete
(:meth:`SubjectDir.create`: a failure leaves no partial subject and an old one, with
``--force``, intact).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from scanimate import __version__
from scanimate.body.model import BodyModel
from scanimate.config import FitConfig, to_yaml
from scanimate.data.meshio import Mesh, write_mesh
from scanimate.data.subject_dir import SubjectDir, SubjectMeta
from scanimate.errors import InputError
from scanimate.fit.fitter import FitResult
from scanimate.mesh.topology import sort_faces
from scanimate.utils.io import atomic_write_json


def make_split(ids: list[str], seqs: list[str], extrap: list[str], every: int
               ) -> dict[str, list[str]]:
    """train / interp / extrap ids: frames of the ``extrap`` sequences are "extrap"; of the
    others every ``every``-th frame of a sequence (the ``every``-th, 2 ``every``-th, ...) is
    "interp" (none when ``every`` is 0).

    Raises:
        InputError: an ``extrap`` name that is no sequence, or no training frame left.
    """
    known = list(dict.fromkeys(seqs))
    for name in extrap:
        if name not in known:
            raise InputError(f"--extrap names sequence {name!r}, but the sequences are "
                             f"{', '.join(known)}")
    out: dict[str, list[str]] = {"train": [], "interp": [], "extrap": []}
    count: dict[str, int] = {}
    for fid, seq in zip(ids, seqs, strict=True):
        if seq in extrap:
            out["extrap"].append(fid)
            continue
        k = count.get(seq, 0)
        count[seq] = k + 1
        held = every > 0 and k % every == every - 1
        out["interp" if held else "train"].append(fid)
    if not out["train"]:
        raise InputError("no training frame left after the --extrap and --every hold-outs")
    return out


def write_subject(out: Path, result: FitResult, body: BodyModel, split: dict[str, list[str]],
                  report: dict, html: str, pictures: dict[str, np.ndarray], fps: float,
                  source: str, force: bool, *, config: FitConfig) -> None:
    """Write the fitted subject (see the module docstring) into ``out``; ``config``: the
    solver settings it was fitted with."""
    from scanimate.render.raster import write_png

    with SubjectDir.create(out, force) as subject:
        for fit in result.fits:
            # faces sorted already, unless --max-faces decimated it (the decimator's order)
            mesh = result.frames[fit.file.id].mesh
            subject.write_scan(fit.file.id, Mesh(mesh.vertices, sort_faces(mesh.faces),
                                                 mesh.colors))
            subject.write_fit(fit.file.id, fit.pose, fit.transl, result.betas)
        with torch.no_grad():
            rest = body.shape(torch.as_tensor(result.betas, dtype=torch.float64),
                              torch.float64)[0][0].numpy()
        write_mesh(subject.minimal_body_path, Mesh(rest, body.faces))
        subject.write_meta(SubjectMeta(
            name=subject.name, body_model=body.name, betas=[float(b) for b in result.betas],
            units="m", fps=float(fps), split=split,
            source={"kind": "scanimate fit", "scans": source},
            fit={"world": result.world.to_json(), "detected": result.detected,
                 "report": subject.fit_report_path.name, "config": subject.fit_config_path.name,
                 "frames": len(result.fits), "rejected": [r["id"] for r in result.rejected]},
            scanimate_version=__version__))
        atomic_write_json(subject.fit_report_path, report)
        subject.fit_config_path.write_text(to_yaml(config), encoding="utf-8")
        subject.fit_report_html_path.write_text(html, encoding="utf-8")
        for name, image in pictures.items():
            write_png(subject.root / name, image)
