"""Centimetre / millimetre / auto-detected units in the loader, mixed units, scans not y-up."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest

from scanimate.data.dataset import DataWarning, SubjectDataset
from scanimate.data.meshio import read_mesh, write_mesh
from scanimate.data.units import rotation_to_y_up
from scanimate.errors import InputError

SCALES = {"cm": 100.0, "mm": 1000.0}


def rescale_subject(src, dst, units, frame_scales=None, rotation=None):
    """Copy ``src`` (a metre subject) to ``dst`` with scans and transl in ``units`` (per frame:
    ``frame_scales`` id -> factor), declared as ``units`` in subject.json (None: key removed)."""
    shutil.copytree(src, dst)
    meta = json.loads((dst / "subject.json").read_text())
    for npz in sorted((dst / "frames").glob("*.npz")):
        factor = (frame_scales or {}).get(npz.stem, SCALES.get(units, 1.0))
        scan = dst / "frames" / f"{npz.stem}.ply"
        mesh = read_mesh(scan)
        vertices = mesh.vertices if rotation is None else mesh.vertices @ rotation.T
        mesh.vertices = vertices * factor
        write_mesh(scan, mesh)
        fit = dict(np.load(npz))
        fit["transl"] = fit["transl"] * factor
        np.savez(npz, **fit)
    if units is None:
        meta.pop("units")
    else:
        meta["units"] = units if units in ("m", "cm", "mm", "auto") else "auto"
    (dst / "subject.json").write_text(json.dumps(meta))
    return dst


def frames_of(root):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frames = list(SubjectDataset(root))
    return frames, [str(w.message) for w in caught]


@pytest.mark.parametrize("declared", ["cm", "auto", None])
def test_centimetre_subject_reads_like_the_metre_one(body_subject, tmp_path, declared):
    reference, ref_warnings = frames_of(body_subject)
    assert not ref_warnings  # the metre subject is y-up, metres: nothing to say
    root = rescale_subject(body_subject, tmp_path / "cm", "cm")
    if declared != "cm":  # "auto" or no "units" key: detected
        meta = json.loads((root / "subject.json").read_text())
        meta.pop("units") if declared is None else meta.update(units="auto")
        (root / "subject.json").write_text(json.dumps(meta))
    frames, messages = frames_of(root)
    assert len(frames) == len(reference) == 6
    for got, want in zip(frames, reference, strict=True):
        assert got.units == "cm"
        np.testing.assert_allclose(got.scan.vertices, want.scan.vertices, atol=1e-6)
        np.testing.assert_allclose(got.transl, want.transl, atol=1e-6)
        np.testing.assert_array_equal(got.pose, want.pose)
    assert len(messages) == 1 and "\n" not in messages[0]  # one line for the whole subject
    assert ("units are 'cm'" if declared == "cm" else "detected as 'cm'") in messages[0]


def test_auto_detects_millimetres_and_metres(body_subject, tmp_path):
    mm = rescale_subject(body_subject, tmp_path / "mm", "auto", {f"seq_{i:04d}": 1000.0
                                                                 for i in range(6)})
    frames, messages = frames_of(mm)
    reference, _ = frames_of(body_subject)
    assert [f.units for f in frames] == ["mm"] * 6
    np.testing.assert_allclose(frames[3].transl, reference[3].transl, atol=1e-9)
    assert len(messages) == 1 and "detected as 'mm'" in messages[0]
    metres = rescale_subject(body_subject, tmp_path / "m", "auto")
    frames, messages = frames_of(metres)
    assert [f.units for f in frames] == ["m"] * 6 and not messages
    assert SubjectDataset(metres).units == "m"
    with pytest.warns(DataWarning, match="detected as 'mm'"):
        assert SubjectDataset(mm).units == "mm"


def test_declared_metres_with_centimetre_scans_are_detected(body_subject, tmp_path):
    root = rescale_subject(body_subject, tmp_path / "cm", "cm")
    meta = json.loads((root / "subject.json").read_text())
    (root / "subject.json").write_text(json.dumps(meta | {"units": "m"}))
    frames, messages = frames_of(root)
    reference, _ = frames_of(body_subject)
    assert [f.units for f in frames] == ["cm"] * 6  # the diagonal rule once read these as mm
    np.testing.assert_allclose(frames[0].scan.vertices, reference[0].scan.vertices, atol=1e-6)
    assert all("looks like centimetres" in m for m in messages)


def test_mixed_units_is_one_line_error(body_subject, tmp_path):
    scales = {f"seq_{i:04d}": 1000.0 for i in range(6)} | {"seq_0004": 100.0}
    root = rescale_subject(body_subject, tmp_path / "mixed", "auto", scales)
    ds = SubjectDataset(root)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds[0]  # agrees with the first scan
        with pytest.raises(InputError) as info:
            ds.validate()
    message = str(info.value)
    assert "\n" not in message and "seq_0004.ply" in message
    assert "mixed units" in message and "centimetres" in message and "millimetres" in message


def test_z_up_subject_warns_once(body_subject, tmp_path):
    root = rescale_subject(body_subject, tmp_path / "zup", "m", rotation=rotation_to_y_up("z").T)
    frames, messages = frames_of(root)
    up = [m for m in messages if "not y up" in m]
    assert len(up) == 1 and "\n" not in up[0] and "'bodysubject'" in up[0], messages
    assert "z up" in up[0]
    reference, _ = frames_of(body_subject)  # not rotated back by the loader
    np.testing.assert_allclose(frames[0].scan.vertices,
                               reference[0].scan.vertices @ rotation_to_y_up("z"), atol=1e-6)
    assert len(SubjectDataset(root).validate()) == 1


def test_round_scans_do_not_warn_about_up(make_subject):
    frames, messages = frames_of(make_subject(n_frames=3))  # spheres: no up axis to speak of
    assert len(frames) == 3 and not messages
