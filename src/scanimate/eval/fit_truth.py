"""Comparing ``scanimate fit`` with the truth of a subject ``scanimate synth`` made.

:func:`fit_figures` reads a fitted subject and the synthetic one it came from and returns the
bench's figures (:func:`scanimate.eval.fit_metrics.fit_errors`, the fitted world mapped back to
the synthetic one); :func:`attach_ground_truth` copies the synthetic clean posed meshes into
the fitted subject so that ``scanimate eval`` can score an avatar trained on the fitted bodies.
Neither is used by the fitter.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from scanimate.body.model import BodyModel
from scanimate.data.meshio import referenced_files
from scanimate.data.subject_dir import SubjectDir
from scanimate.data.units import UNITS
from scanimate.errors import InputError


def _world(fitted: SubjectDir) -> tuple[float, np.ndarray]:
    """(s, R) of ``subject.json``'s ``fit.world``: x_fitted = s R x_file (metres)."""
    world = (fitted.meta.fit or {}).get("world")
    try:
        return float(world["scale"]), np.asarray(world["rotation"], dtype=np.float64)
    except (TypeError, KeyError, ValueError) as exc:
        raise InputError("subject.json has no fit world (not a subject scanimate fit wrote)",
                         fitted.meta_path) from exc


def _metres_per_unit(subject: SubjectDir) -> float:
    """The subject's declared unit in metres, else the one its scans show ("auto")."""
    declared = subject.meta.metres_per_unit
    return declared if declared is not None else UNITS[subject.dataset().units]


def fit_figures(body: BodyModel, fitted: Path, synthetic: Path,
                file_transform: tuple[float, np.ndarray] = (1.0, np.eye(3)),
                ids: list[str] | None = None,
                poses: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
                betas: np.ndarray | None = None) -> dict:
    """MPJPE, rotation and rest-body errors of every fitted frame (or of ``ids``) against the
    truth.

    Args:
        fitted: the subject ``scanimate fit`` wrote; synthetic: the ``scanimate synth``
            subject whose scans (or a transformed copy of them) were fitted.
        file_transform: (s, A): how the fitted files relate to the synthetic world in metres,
            x_file = s A x_synth (identity when the synthetic scans were fitted as written).
        poses: (72,) pose (radians) and (3,) translation (metres) by frame id, scored in
            place of the fitted subject's own for those frames (poses refined from its fits,
            say; the shape stays the fitted subject's unless ``betas`` (K,) is given: the
            shape those poses go with, a skeleton refined in training).

    Returns:
        ``fit_errors``' figures plus "frames" and "ids".
    """
    from scanimate.eval.fit_metrics import fit_errors

    fitted, synthetic = SubjectDir(fitted), SubjectDir(synthetic)
    truth = synthetic.read_gt_poses()
    if truth is None or synthetic.meta.betas is None:
        raise InputError("no true poses or betas (not a subject scanimate synth wrote)",
                         synthetic.root)
    scale, rot = _world(fitted)
    s, a = file_transform
    if ids is None:
        ids = sorted(fitted.frame_ids())
    if not ids:
        raise InputError("no fitted frames", fitted.root)
    fits = [fitted.read_fit(fid) for fid in ids]  # pose, transl (fitted units), betas
    per_unit = _metres_per_unit(fitted)
    given = poses or {}
    pose = np.stack([np.asarray(given[fid][0]) if fid in given else f[0]
                     for fid, f in zip(ids, fits, strict=True)])
    transl = np.stack([np.asarray(given[fid][1]) if fid in given else f[1] * per_unit
                       for fid, f in zip(ids, fits, strict=True)])
    idx = truth.rows(ids)
    out = fit_errors(body, pose, transl, fits[0][2] if betas is None else np.asarray(betas),
                     truth.pose[idx], truth.transl[idx] * _metres_per_unit(synthetic),
                     np.asarray(synthetic.meta.betas, dtype=np.float64),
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
    fitted, synthetic = SubjectDir(fitted), SubjectDir(synthetic)
    scale, rot = _world(fitted)
    if abs(scale - 1.0) > 1e-9 or not np.allclose(rot, np.eye(3)):
        raise InputError("the fitted scans were converted (units or axes): ground truth "
                         "can be attached only to a subject fitted as written", fitted.root)
    fitted.gt_dir.mkdir(exist_ok=True)
    count = 0
    copied: set[Path] = set()
    for fid in fitted.frame_ids():
        src = synthetic.find_gt_frame(fid)
        if src is not None:
            for path in (src, *referenced_files(src)):  # a shared topology too, once
                if path not in copied:
                    shutil.copyfile(path, fitted.gt_dir / path.name)
                    copied.add(path)
            count += 1
    return count
