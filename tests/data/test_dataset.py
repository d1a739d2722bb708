"""SubjectDataset: layout, splits, CAPE variants, unit conversion and every bad-input case."""

from __future__ import annotations

import json
import pickle
import warnings

import numpy as np
import pytest

from scanimate.data import dataset as dataset_module
from scanimate.data.dataset import DataWarning, SubjectDataset, parse_frame_id
from scanimate.data.meshio import Mesh, write_mesh
from scanimate.errors import InputError
from tests.data.conftest import icosphere


def test_load_subject(make_subject):
    root = make_subject(n_frames=5, gt=True)
    ds = SubjectDataset(root)
    assert len(ds) == 5 and ds.ids == [f"walk_{i:04d}" for i in range(5)]
    assert ds.meta["name"] == "tiny" and ds.meta["body_model"] == "anny24-small"
    assert {k: len(v) for k, v in ds.splits.items()} == {"train": 3, "interp": 1, "extrap": 1}
    frame = ds[1]
    assert (frame.id, frame.seq, frame.index) == ("walk_0001", "walk", 1)
    assert frame.pose.shape == (72,) and frame.pose.dtype == np.float64
    assert frame.transl.shape == (3,) and frame.betas.shape == (10,)
    assert frame.scan.n_vertices == 42 and frame.scan.n_faces == 80
    np.testing.assert_allclose(frame.scan.vertices.mean(0), frame.transl, atol=1e-6)
    assert frame.gt_path == root / "gt" / "walk_0001.ply"
    assert ds["walk_0002"].id == "walk_0002" and ds[-1].id == "walk_0004"
    assert [f.id for f in ds] == ds.ids
    assert ds.validate() == []
    assert ds.minimal_body().n_vertices == 42
    canon, weights = ds.gt_canonical()
    assert weights.shape == (canon.n_vertices, 24) and weights.dtype == np.float32
    stats = ds.stats()
    assert [s.n_holes for s in stats] == [0] * 5 and stats[0].units == "m"
    with pytest.raises(IndexError):
        ds[5]


def test_splits_and_eager(make_subject):
    root = make_subject(n_frames=5)
    assert SubjectDataset(root, split="train").ids == ["walk_0000", "walk_0001", "walk_0002"]
    assert SubjectDataset(root, split="interp").ids == ["walk_0003"]
    eager = SubjectDataset(root, split="extrap", lazy=False)
    assert eager[0] is eager[0] and eager[0].id == "walk_0004"


def test_optional_extras_absent(make_subject):
    ds = SubjectDataset(make_subject(minimal=False))
    assert ds.minimal_body() is None and ds.gt_canonical() is None and ds[0].gt_path is None


def test_plain_cape_folder(tmp_path):
    """No subject.json, scans and fits side by side, CAPE's 'trans' key and (24, 3) poses."""
    root = tmp_path / "cape"
    root.mkdir()
    for i in range(3):
        icosphere().export(root / f"longshort.{i + 1:06d}.ply")
        np.savez(root / f"longshort.{i + 1:06d}.npz", pose=np.zeros((24, 3)), trans=np.ones(3))
    icosphere(0.2).export(root / "minimal_body.ply")
    ds = SubjectDataset(root)
    assert len(ds) == 3 and ds.splits["train"] == ds.ids and ds.splits["interp"] == []
    assert ds.meta["body_model"] == "anny24"
    frame = ds[2]
    assert (frame.seq, frame.index) == ("longshort", 3)
    np.testing.assert_array_equal(frame.transl, np.ones(3))
    assert frame.pose.shape == (72,) and frame.betas.shape == (0,)
    assert SubjectDataset(root, body_model="smpl").meta["body_model"] == "smpl"


def test_compact_scans_pair_with_their_fits(make_subject):
    """frames/<id>.mesh.npz (what synth and fit write) is a scan; <id>.npz stays its fit, and
    a frame with both a PLY and a compact scan is refused."""
    from scanimate.data.subject_dir import SubjectDir

    root = make_subject(n_frames=3)
    scans = {frame.id: frame.scan for frame in SubjectDataset(root)}
    plain = scans["walk_0001"]
    for fid, scan in scans.items():
        write_mesh(SubjectDir(root).scan_path(fid), scan)
        (root / "frames" / f"{fid}.ply").unlink()
    ds = SubjectDataset(root)
    assert ds.ids == ["walk_0000", "walk_0001", "walk_0002"]
    assert ds[1].scan.n_faces == plain.n_faces
    np.testing.assert_allclose(ds[1].scan.vertices, plain.vertices, atol=1e-6)
    subject = SubjectDir(root)
    assert subject.scan_path("walk_0001") == root / "frames" / "walk_0001.mesh.npz"
    assert subject.fit_path("walk_0001") == root / "frames" / "walk_0001.npz"
    write_mesh(root / "frames" / "walk_0001.ply", plain)
    with pytest.raises(InputError, match="two scans for frame 'walk_0001'"):
        SubjectDataset(root)


def test_pickle_needs_opt_in(make_subject):
    root = make_subject(n_frames=2, with_json=False)
    npz = root / "frames" / "walk_0000.npz"
    with np.load(npz) as data:
        fit = {"pose": data["pose"], "trans": data["transl"]}
    npz.unlink()
    with open(root / "frames" / "walk_0000.pkl", "wb") as handle:
        pickle.dump(fit, handle)
    ds = SubjectDataset(root)
    with pytest.raises(InputError, match="--allow-pickle") as info:
        ds[0]
    assert "walk_0000.pkl" in str(info.value)
    frame = SubjectDataset(root, allow_pickle=True)[0]
    np.testing.assert_allclose(frame.transl, fit["trans"])


def test_millimetre_scans_detected(make_subject):
    root = make_subject(n_frames=2, scale=1000.0)
    ds = SubjectDataset(root)
    with pytest.warns(DataWarning, match=r"walk_0000\.ply.*millimetres"):
        frame = ds[0]
    assert frame.units == "mm"
    assert frame.scan.diagonal() == pytest.approx(0.6 * np.sqrt(3) * 0.9, rel=0.2)
    np.testing.assert_allclose(frame.transl, [0.0, 0.9, 0.0], atol=1e-9)
    np.testing.assert_allclose(frame.scan.vertices.mean(0), frame.transl, atol=1e-6)
    messages = ds.validate()
    assert any("walk_0001.ply" in m and "millimetres" in m for m in messages)
    assert all("\n" not in m for m in messages)


def test_millimetre_units_declared(make_subject):
    root = make_subject(n_frames=2, scale=10.0, meta={"units": "mm"})  # diagonal 10: not detected
    with pytest.warns(DataWarning, match=r"subject\.json.*mm"):
        ds = SubjectDataset(root)
    np.testing.assert_allclose(ds[1].transl, [0.001, 0.009, 0.0], atol=1e-9)


def test_holes_counted(make_subject):
    root = make_subject(n_frames=2)
    tm = icosphere()
    write_mesh(root / "frames" / "walk_0001.ply", Mesh(tm.vertices + [0.1, 0.9, 0], tm.faces[1:]))
    assert [s.n_holes for s in SubjectDataset(root).stats()] == [0, 1]


def test_frame_check_hook(make_subject, monkeypatch):
    monkeypatch.setattr(dataset_module, "FRAME_CHECKS", [])
    dataset_module.register_frame_check(lambda frame: [f"{frame.scan_path}: far from fit"])
    messages = SubjectDataset(make_subject(n_frames=2)).validate()
    assert sum("far from fit" in m for m in messages) == 2


def test_parse_frame_id():
    assert parse_frame_id("jump_high_0012") == ("jump_high", 12)
    assert parse_frame_id("odd") == ("odd", 0)


# ----------------------------------------------------------------------------- bad inputs


def _rewrite_npz(path, **changes):
    with np.load(path) as data:
        fit = {k: data[k] for k in data.files}
    fit.update(changes)
    fit = {k: v for k, v in fit.items() if v is not None}
    np.savez(path, **fit)


def _expect(root, needle, filename, split=None, on_load=True):
    """The InputError is one line, matches ``needle`` and names ``filename``."""
    with pytest.raises(InputError, match=needle) as info, warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        ds = SubjectDataset(root, split=split)
        if on_load:
            ds.validate()
    message = str(info.value)
    assert filename in message and "\n" not in message
    return message


def test_root_missing(tmp_path):
    _expect(tmp_path / "nope", "not found", "nope")


def test_root_not_a_directory(tmp_path):
    (tmp_path / "file.txt").write_text("x")
    _expect(tmp_path / "file.txt", "not a directory", "file.txt")


def test_no_frames(tmp_path):
    (tmp_path / "empty" / "frames").mkdir(parents=True)
    _expect(tmp_path / "empty", "no frames found", "frames")


def test_scan_without_pose(make_subject):
    root = make_subject()
    (root / "frames" / "walk_0002.npz").unlink()
    _expect(root, "no pose file", "walk_0002.ply")


def test_pose_without_scan(make_subject):
    root = make_subject()
    (root / "frames" / "walk_0001.ply").unlink()
    _expect(root, "has no scan", "walk_0001.npz")


@pytest.mark.parametrize("pose", [np.zeros(69), np.zeros(75), np.zeros((23, 3))])
def test_pose_wrong_length(make_subject, pose):
    root = make_subject()
    _rewrite_npz(root / "frames" / "walk_0003.npz", pose=pose)
    _expect(root, "'pose' has shape", "walk_0003.npz")


@pytest.mark.parametrize(
    "key,value",
    [("pose", np.full(72, np.nan)), ("transl", np.array([0, np.inf, 0])),
     ("betas", np.array([np.nan] * 10))],
)  # fmt: skip
def test_non_finite_fit(make_subject, key, value):
    root = make_subject()
    _rewrite_npz(root / "frames" / "walk_0001.npz", **{key: value})
    _expect(root, f"'{key}' contains NaN or inf", "walk_0001.npz")


def test_missing_transl(make_subject):
    root = make_subject()
    _rewrite_npz(root / "frames" / "walk_0001.npz", transl=None)
    _expect(root, "no 'transl'", "walk_0001.npz")


def test_non_finite_vertices(make_subject):
    root = make_subject()
    tm = icosphere()
    verts = tm.vertices.copy()
    verts[5] = np.nan
    write_mesh(root / "frames" / "walk_0000.ply", Mesh(verts, tm.faces))
    _expect(root, "NaN or inf", "walk_0000.ply")


def test_empty_mesh(make_subject):
    root = make_subject()
    write_mesh(root / "frames" / "walk_0002.ply", Mesh(icosphere().vertices, np.zeros((0, 3))))
    _expect(root, "empty mesh", "walk_0002.ply")


@pytest.mark.parametrize("case", ["flat", "three_vertices"])
def test_degenerate_mesh(make_subject, case):
    root = make_subject()
    if case == "flat":  # every vertex on one line: zero-area faces
        tm = icosphere()
        verts = np.zeros_like(tm.vertices)
        verts[:, 0] = np.linspace(0, 1, len(verts))
        mesh = Mesh(verts, tm.faces)
    else:
        mesh = Mesh(np.eye(3), [[0, 1, 2]])
    write_mesh(root / "frames" / "walk_0002.ply", mesh)
    _expect(root, "degenerate", "walk_0002.ply")


def test_corrupt_scan(make_subject):
    root = make_subject()
    (root / "frames" / "walk_0001.ply").write_bytes(b"ply\nformat ascii 1.0\n\x00\xff garbage")
    _expect(root, "corrupt", "walk_0001.ply")


def test_corrupt_pose_file(make_subject):
    root = make_subject()
    (root / "frames" / "walk_0001.npz").write_bytes(b"PK\x03\x04 not really a zip")
    _expect(root, "corrupt or unreadable", "walk_0001.npz")


def test_unknown_split(make_subject):
    _expect(make_subject(), "unknown split 'val'", "subject.json", split="val", on_load=False)


def test_split_ids_missing(make_subject):
    root = make_subject(split={"train": ["walk_0000", "walk_0099"]})
    _expect(root, "do not exist: walk_0099", "subject.json", on_load=False)


@pytest.mark.parametrize(
    "text,needle",
    [("{not json", "not valid JSON"), ("[1, 2]", "JSON object"),
     (json.dumps({"body_model": "smplx"}), "unknown body_model"),
     (json.dumps({"units": "km"}), "units must be")],
)  # fmt: skip
def test_bad_subject_json(make_subject, text, needle):
    root = make_subject()
    (root / "subject.json").write_text(text)
    _expect(root, needle, "subject.json", on_load=False)


def test_bad_gt_weights(make_subject):
    root = make_subject(gt=True)
    np.save(root / "gt" / "weights.npy", np.ones((10, 24)))
    _expect(root, "weights have shape", "weights.npy")
