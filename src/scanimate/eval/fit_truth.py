"""Comparing ``scanimate fit`` with the truth of a subject ``scanimate synth`` made.

:func:`fit_figures` reads a fitted subject and the synthetic one it came from and returns the
bench's figures (:func:`scanimate.eval.fit_metrics.fit_errors`, the fitted world mapped back to
the synthetic one); :func:`attach_ground_truth` copies the synthetic clean posed meshes into
the fitted subject so that ``scanimate eval`` can score an avatar trained on the fitted bodies.
Neither is used by the fitter.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from scanimate.body.model import BodyModel
from scanimate.data.dataset import SubjectDataset
from scanimate.data.meshio import referenced_files
from scanimate.errors import InputError


def _world(fitted: Path) -> tuple[float, np.ndarray]:
    meta = json.loads((fitted / "subject.json").read_text())
    w = meta["fit"]["world"]
    return float(w["scale"]), np.asarray(w["rotation"], dtype=np.float64)


def fit_figures(body: BodyModel, fitted: Path, synthetic: Path,
                file_transform: tuple[float, np.ndarray] = (1.0, np.eye(3)),
                ids: list[str] | None = None) -> dict:
    """MPJPE, rotation and rest-body errors of every fitted frame (or of ``ids``) against the
    truth.

    Args:
        fitted: the subject ``scanimate fit`` wrote; synthetic: the ``scanimate synth``
            subject whose scans (or a transformed copy of them) were fitted.
        file_transform: (s, A): how the fitted files relate to the synthetic world in metres,
            x_file = s A x_synth (identity when the synthetic scans were fitted as written).

    Returns:
        ``fit_errors``' figures plus "frames" and "ids".
    """
    from scanimate.eval.fit_metrics import fit_errors

    truth = np.load(synthetic / "gt" / "poses.npz")
    true_ids = [str(i) for i in truth["ids"]]
    meta = json.loads((synthetic / "subject.json").read_text())
    units = 1000.0 if meta.get("units") == "mm" else 1.0
    scale, rot = _world(fitted)
    s, a = file_transform
    if ids is None:
        ids = sorted(SubjectDataset(fitted).all_ids)
    if not ids:
        raise InputError("no fitted frames", fitted)
    fits = [np.load(fitted / "frames" / f"{fid}.npz") for fid in ids]
    idx = [true_ids.index(i) for i in ids]
    out = fit_errors(body, np.stack([f["pose"] for f in fits]),
                     np.stack([f["transl"] for f in fits]), fits[0]["betas"],
                     truth["pose"][idx], truth["transl"][idx] / units,
                     np.asarray(meta["betas"], dtype=np.float64),
                     world=(scale * s, rot @ np.asarray(a)))
    out["frames"] = len(ids)
    out["ids"] = ids
    return out


def attach_ground_truth(synthetic: Path, fitted: Path) -> int:
    """Copy the clean mesh ``gt/<id>.*`` of every fitted frame (and the topology file it
    shares) from the synthetic subject (fitted as written: same world) into ``fitted/gt/``;
    returns the count of frames.

    Raises:
        InputError: the fitted subject's scans were converted (units or axes).
    """
    scale, rot = _world(fitted)
    if abs(scale - 1.0) > 1e-9 or not np.allclose(rot, np.eye(3)):
        raise InputError("the fitted scans were converted (units or axes): ground truth "
                         "can be attached only to a subject fitted as written", fitted)
    (fitted / "gt").mkdir(exist_ok=True)
    count = 0
    copied: set[Path] = set()
    truth = SubjectDataset(synthetic)
    for fid in SubjectDataset(fitted).all_ids:
        src = truth.gt_path(fid)
        if src is not None:
            for path in (src, *referenced_files(src)):  # a shared topology too, once
                if path not in copied:
                    shutil.copyfile(path, fitted / "gt" / path.name)
                    copied.add(path)
            count += 1
    return count
