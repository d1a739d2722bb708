"""SubjectDir: the subject folder's layout, subject.json schema and versions, frame I/O, writing a
subject whole, and an old subject (tests/fixtures/subject_v0) that still loads."""

from __future__ import annotations

import ast
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from scanimate.data import SubjectDir, SubjectMeta
from scanimate.data.dataset import DataWarning, SubjectDataset
from scanimate.data.meshio import Mesh
from scanimate.data.subject_dir import SUBJECT_VERSION
from scanimate.errors import InputError
from tests.data.conftest import icosphere

OLD = Path(__file__).resolve().parents[1] / "fixtures" / "subject_v0"
SRC = Path(__file__).resolve().parents[2] / "src" / "scanimate"
SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def _mesh(shift: float = 0.0) -> Mesh:
    sphere = icosphere()
    return Mesh(np.asarray(sphere.vertices) + [shift, 0.9, 0.0], np.asarray(sphere.faces))


def test_layout(tmp_path):
    subject = SubjectDir(tmp_path / "s")
    root = subject.root
    assert subject.name == "s" and subject.meta_path == root / "subject.json"
    assert subject.scan_path("walk_0003") == root / "frames" / "walk_0003.mesh.npz"
    assert subject.fit_path("walk_0003") == root / "frames" / "walk_0003.npz"
    assert subject.gt_frame_path("walk_0003") == root / "gt" / "walk_0003.npz"
    assert (subject.gt_canonical_path, subject.gt_weights_path, subject.gt_rest_path,
            subject.gt_poses_path, subject.gt_topology_path) == tuple(
        root / "gt" / n for n in ("canonical.ply", "weights.npy", "rest.ply", "poses.npz",
                                  "topology.npz"))
    assert subject.minimal_body_path == root / "minimal_body.ply"
    assert subject.fit_report_path.name == "fit_report.json"
    assert subject.refit_report_path.name == "refit_report.json"
    assert subject.relative(subject.gt_poses_path) == "gt/poses.npz"
    # a plain CAPE folder holds its frames itself; minimal_body there is not a frame
    flat = tmp_path / "cape"
    flat.mkdir()
    icosphere().export(flat / "minimal_body.ply")
    assert SubjectDir(flat).frames_dir == flat / "frames"
    icosphere().export(flat / "a.000001.ply")
    np.savez(flat / "a.000001.npz", pose=np.zeros(72), trans=np.zeros(3))
    cape = SubjectDir(flat)
    assert cape.frames_dir == flat and cape.frame_ids() == ["a.000001"]
    assert cape.splits() == {"train": ["a.000001"], "interp": [], "extrap": []}


def test_schema_round_trip(tmp_path):
    meta = SubjectMeta(
        name="anna", body_model="smpl", betas=[0.5, -1.0], units="mm", fps=24.0,
        split={"train": ["a_0000"], "interp": [], "extrap": ["b_0000"], "val": []},
        canonical_pose={"name": "vitruvian", "hip_degrees": 25.0},
        motions={"a": {"frames": 1, "fps": 24.0}}, gt={"vertices": 10},
        source={"kind": "scanimate fit"}, fit={"world": {"scale": 1.0}}, refit={"frames": []},
        scanimate_version="9.9", version=0, extra={"garments": ["tshirt"], "seed": 3})
    subject = SubjectDir(tmp_path)
    subject.write_meta(meta)
    data = json.loads(subject.meta_path.read_text())
    assert list(data)[:2] == ["version", "name"] and data["version"] == SUBJECT_VERSION
    assert data["garments"] == ["tshirt"] and "extra" not in data  # extra keys at the top
    back = SubjectDir(tmp_path).meta
    assert back == SubjectMeta(**{**meta.__dict__, "version": SUBJECT_VERSION})
    assert back.metres_per_unit == 0.001 and SubjectMeta("x").metres_per_unit is None
    # without a subject.json: the defaults, the folder's name
    empty = SubjectDir(tmp_path / "none").meta
    assert (empty.name, empty.body_model, empty.units, empty.split) == (
        "none", "anny24", "auto", None)


def test_versions(tmp_path):
    subject = SubjectDir(tmp_path)
    subject.meta_path.write_text(json.dumps({"name": "old", "units": "m"}))
    assert SubjectDir(tmp_path).meta.version == 0  # written before versions: reads the same
    subject.meta_path.write_text(json.dumps({"version": SUBJECT_VERSION + 1}))
    with pytest.raises(InputError, match="newer than this scanimate reads") as info:
        SubjectDir(tmp_path).read_meta()
    assert "subject.json" in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("text,needle", [
    ("{not json", "not valid JSON"),
    ("[1, 2]", "JSON object"),
    (json.dumps({"version": "one"}), "'version' must be"),
    (json.dumps({"body_model": "smplx"}), "unknown body_model"),
    (json.dumps({"units": "km"}), "units must be"),
    (json.dumps({"betas": [1, "x"]}), "'betas' must be"),
    (json.dumps({"fps": -2}), "'fps' must be"),
    (json.dumps({"split": ["walk_0000"]}), "'split' must map"),
    (json.dumps({"split": {"train": "walk_0000"}}), "split 'train' must be a list"),
    (json.dumps({"fit": 3}), "'fit' must be a JSON object"),
])
def test_bad_subject_json_is_one_line(tmp_path, text, needle):
    (tmp_path / "subject.json").write_text(text)
    with pytest.raises(InputError, match=needle) as info:
        SubjectDir(tmp_path).read_meta()
    message = str(info.value)
    assert message.startswith(str(tmp_path / "subject.json")) and "\n" not in message


def test_frames_io_and_splits(tmp_path):
    subject = SubjectDir(tmp_path)
    assert subject.frame_files() == {}
    for k, fid in enumerate(["walk_0010", "walk_0002", "kick_0000"]):
        subject.write_scan(fid, _mesh(0.1 * k))
        subject.write_fit(fid, np.full(72, 0.01 * k), [0.1 * k, 0.9, 0.0], np.ones(10))
    assert subject.frame_ids() == ["kick_0000", "walk_0002", "walk_0010"]  # sequence, number
    files = subject.frame_files()["walk_0002"]
    assert (files.scan.name, files.fit.name) == ("walk_0002.mesh.npz", "walk_0002.npz")
    np.testing.assert_allclose(subject.read_scan("walk_0002").vertices, _mesh(0.1).vertices,
                               atol=1e-6)
    pose, transl, betas = subject.read_fit("walk_0002")
    assert np.allclose(pose, 0.01) and np.allclose(transl, [0.1, 0.9, 0.0])
    assert betas.shape == (10,)
    subject.write_meta(SubjectMeta("s", split={"train": ["walk_0002", "walk_0010"],
                                                "extrap": ["kick_0000"]}))
    assert subject.splits() == {"train": ["walk_0002", "walk_0010"], "interp": [],
                                "extrap": ["kick_0000"]}
    subject.write_meta(SubjectMeta("s", split={"train": ["walk_0099"]}))
    with pytest.raises(InputError, match="do not exist: walk_0099"):
        subject.splits()
    with pytest.raises(InputError, match="no frame 'run_0000'"):
        subject.read_fit("run_0000")
    subject.fit_path("walk_0010").unlink()
    with pytest.raises(InputError, match="scan has no pose file"):
        SubjectDir(tmp_path).frame_files()


def test_create_writes_whole_or_nothing(tmp_path):
    out = tmp_path / "new"
    with SubjectDir.create(out) as subject:
        assert subject.root != out and subject.name == "new"
        subject.write_scan("a_0000", _mesh())
        subject.write_fit("a_0000", np.zeros(72), np.zeros(3), np.zeros(0))
        subject.write_meta(SubjectMeta(subject.name, units="m"))
    written = SubjectDir(out)
    assert written.meta.name == "new" and written.frame_ids() == ["a_0000"]
    with pytest.raises(InputError, match="not empty"):
        with SubjectDir.create(out):
            pass
    with pytest.raises(RuntimeError, match="boom"):
        with SubjectDir.create(out, force=True) as subject:
            subject.write_meta(SubjectMeta("other"))
            raise RuntimeError("boom")
    assert SubjectDir(out).meta.name == "new"  # the old subject, intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new"]  # no staging left


def test_old_subject_still_loads():
    subject = SubjectDir(OLD)
    meta = subject.meta
    assert meta.version == 0 and meta.body_model == "anny24-small" and meta.units == "m"
    assert len(meta.betas) == 10 and meta.extra["preset"] == "tiny"
    assert subject.splits() == {"train": ["walk_0000", "walk_0001"], "interp": ["walk_0004"],
                                "extrap": ["kick_0000"]}
    assert subject.frame_ids() == ["kick_0000", "walk_0000", "walk_0001", "walk_0004"]
    scan = subject.read_scan("walk_0004")
    assert scan.n_faces > 1000 and scan.colors is not None
    assert 1.0 < np.ptp(scan.vertices[:, 1]) < 2.2  # a person, in metres, y up
    pose, transl, betas = subject.read_fit("walk_0001")
    assert pose.shape == (72,) and transl.shape == (3,)
    np.testing.assert_allclose(betas, meta.betas)
    truth = subject.read_gt_poses()
    np.testing.assert_allclose(truth.pose[truth.rows(["walk_0001"])[0]], pose)  # no noise
    assert subject.find_minimal_body() is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataWarning)  # metres, y up: nothing to warn about
        data = SubjectDataset(OLD, split="interp")
        frame = data[0]
    assert meta.name == "subject_v0" and data.info == meta
    assert frame.id == "walk_0004" and frame.units == "m" and frame.gt_path is None
    np.testing.assert_allclose(frame.transl, subject.read_fit("walk_0004")[1])


def test_only_subject_dir_names_subject_json():
    """No module but subject_dir.py spells the file name, in the package or in scripts/:
    every reader and writer of subject.json goes through SubjectDir."""
    found = []
    for path in sorted([*SRC.rglob("*.py"), *SCRIPTS.rglob("*.py")]):
        if path.name == "subject_dir.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Constant) and node.value == "subject.json":
                found.append(f"{path.relative_to(SRC.parents[1])}:{node.lineno}")
    assert found == []
