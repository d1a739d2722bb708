"""Writing a fitted subject: the layout ``scanimate train`` reads, and nothing half-written.

::

    <subject>/subject.json        body_model, betas, units "m", fps, split, fit (world, source)
    <subject>/minimal_body.ply    the fitted shape at rest (metres, y up)
    <subject>/frames/<id>.mesh.npz  each accepted scan in metres, y up, vertex colours, as
                                    compact arrays (float32, faces sorted)
    <subject>/frames/<id>.npz     its fit: pose (72,) radians, transl (3,) metres, betas (K,)
    <subject>/fit_report.json     per-frame residuals, rejected frames, timings
    <subject>/fit_report.html     the same with pictures of the fit over the scan

Everything is written into a sibling temporary folder that replaces ``<subject>`` only when
complete (so a failure leaves no partial subject and an old one, with ``--force``, intact).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from scanimate import __version__
from scanimate.body.model import BodyModel
from scanimate.data.dataset import frame_paths, write_fit
from scanimate.data.meshio import Mesh, write_mesh
from scanimate.errors import InputError
from scanimate.fit.fitter import FitResult
from scanimate.mesh.topology import sort_faces
from scanimate.utils.io import (
    atomic_write_json,
    check_output_dir,
    staged_directory,
)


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
                  source: str, force: bool) -> None:
    """Write the fitted subject (see the module docstring) into ``out``."""
    from scanimate.render.raster import write_png

    check_output_dir(out, force)
    with staged_directory(out) as tmp:
        (tmp / "frames").mkdir()
        for fit in result.fits:
            frame = result.frames[fit.file.id]
            scan_file, fit_file = frame_paths(tmp, fit.file.id)
            mesh = frame.mesh  # faces sorted already, unless --max-faces decimated it
            write_mesh(scan_file, Mesh(mesh.vertices, sort_faces(mesh.faces), mesh.colors))
            write_fit(fit_file, fit.pose, fit.transl, result.betas)
        with torch.no_grad():
            rest = body.shape(torch.as_tensor(result.betas, dtype=torch.float64),
                              torch.float64)[0][0].numpy()
        write_mesh(tmp / "minimal_body.ply", Mesh(rest, body.faces))
        meta = {
            "name": out.resolve().name,
            "scanimate_version": __version__,
            "body_model": body.name,
            "betas": [float(b) for b in result.betas],
            "units": "m",
            "fps": float(fps),
            "split": split,
            "source": {"kind": "scanimate fit", "scans": source},
            "fit": {"world": result.world.to_json(), "detected": result.detected,
                    "report": "fit_report.json", "frames": len(result.fits),
                    "rejected": [r["id"] for r in result.rejected]},
        }
        atomic_write_json(tmp / "subject.json", meta)
        atomic_write_json(tmp / "fit_report.json", report)
        (tmp / "fit_report.html").write_text(html, encoding="utf-8")
        for name, image in pictures.items():
            write_png(tmp / name, image)
