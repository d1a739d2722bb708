"""The written layout: complete, consistent, readable by the subject loader, deterministic."""

import json
from pathlib import Path

import numpy as np
import pytest

from scanimate.cli import main as cli_main
from scanimate.data.dataset import SubjectDataset
from scanimate.data.meshio import read_mesh
from scanimate.errors import InputError
from scanimate.synth.subject import synthesize_subject


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


def test_layout_complete(tiny_subject):
    meta = json.loads((tiny_subject / "subject.json").read_text())
    for key in ("name", "body_model", "betas", "garments", "noise", "seed", "units", "fps",
                "motions", "split", "scanimate_version", "preset"):
        assert key in meta
    assert meta["body_model"] == "anny24-small" and meta["units"] == "m"
    assert len(meta["betas"]) == 10
    split = meta["split"]
    ids = split["train"] + split["interp"] + split["extrap"]
    assert len(ids) == len(set(ids)) == 13
    assert split["interp"] == ["walk_0004", "arms_0004"]
    assert split["extrap"] == ["kick_0000", "kick_0001", "kick_0002"]
    fits = [np.load(tiny_subject / "frames" / f"{i}.npz")["pose"] for i in split["extrap"]]
    assert len({f.round(6).tobytes() for f in fits}) == 3  # no repeated pose
    frames = {m: v["frames"] for m, v in meta["motions"].items()}
    assert frames == {"walk": 5, "arms": 5, "kick": 3}
    weights = np.load(tiny_subject / "gt" / "weights.npy")
    canonical = read_mesh(tiny_subject / "gt" / "canonical.ply")
    rest = read_mesh(tiny_subject / "gt" / "rest.ply")
    assert weights.shape == (canonical.n_vertices, 24) and weights.dtype == np.float32
    assert rest.n_vertices == canonical.n_vertices and canonical.colors is not None
    assert read_mesh(tiny_subject / "minimal_body.ply").n_vertices == 1229
    for frame_id in ids:
        scan = read_mesh(tiny_subject / "frames" / f"{frame_id}.mesh.npz")
        assert scan.colors is not None and scan.n_faces > 1000
        gt = read_mesh(tiny_subject / "gt" / f"{frame_id}.npz")
        assert np.array_equal(gt.faces, canonical.faces)
        assert np.abs(gt.colors - canonical.colors).max() <= 0.5 / 255 + 1e-7
        with np.load(tiny_subject / "gt" / f"{frame_id}.npz") as stored:  # faces shared
            assert sorted(stored.files) == ["topology", "vertex_bytes"]
        with np.load(tiny_subject / "frames" / f"{frame_id}.npz") as fit:
            assert fit["pose"].shape == (72,) and fit["transl"].shape == (3,)
            assert np.allclose(fit["betas"], meta["betas"])
    assert not list(tiny_subject.rglob(".*"))  # no temporary files left behind


def test_loader_reads_it(tiny_subject):
    data = SubjectDataset(tiny_subject, split="interp")
    assert len(data) == 2
    frame = data[0]
    assert frame.gt_path is not None and frame.scan.n_vertices > 1000
    assert data.gt_canonical()[1].shape[1] == 24
    assert data.validate() == []


def test_same_seed_same_bytes_even_with_workers(tiny_subject, tmp_path):
    # the walk frames of the tiny preset again, in 2 worker processes: frames are seeded by
    # (seed, sequence, index), so they must match the inline run byte for byte
    again = synthesize_subject(tmp_path / "again", preset="tiny", seed=0, motions="walk:5",
                               extrap_motions="", workers=2)
    first, second = _files(tiny_subject), _files(again)
    shared = [n for n in second if n not in ("subject.json", "gt/poses.npz")]
    assert len(shared) == 5 + 5 * 3  # static files; scans, fits, GT of 5 frames
    assert all(first[n] == second[n] for n in shared)
    a, b = (json.loads(d["subject.json"]) for d in (first, second))
    assert a["betas"] == b["betas"] and a["motions"]["walk"] == b["motions"]["walk"]


def test_other_seed_differs(tiny_subject, tmp_path):
    other = synthesize_subject(tmp_path / "s1", preset="tiny", seed=1, motions="walk:1",
                               extrap_motions="")
    assert (other / "gt" / "canonical.ply").read_bytes() != (
        tiny_subject / "gt" / "canonical.ply").read_bytes()
    assert json.loads((other / "subject.json").read_text())["betas"] != json.loads(
        (tiny_subject / "subject.json").read_text())["betas"]


def test_millimetres_and_pose_noise(tiny_subject, tmp_path):
    mm = synthesize_subject(tmp_path / "mm", preset="tiny", seed=0, motions="walk:5",
                            extrap_motions="", units="mm", pose_noise=0.05)
    assert json.loads((mm / "subject.json").read_text())["units"] == "mm"
    for rel in ("frames/walk_0000.mesh.npz", "gt/walk_0000.npz", "gt/canonical.ply",
                "minimal_body.ply"):
        metres = read_mesh(tiny_subject / rel)
        millis = read_mesh(mm / rel)
        assert np.allclose(millis.vertices, 1000.0 * metres.vertices, atol=1e-6)
    with np.load(tiny_subject / "frames/walk_0000.npz") as m, np.load(
            mm / "frames/walk_0000.npz") as k, np.load(mm / "gt/poses.npz") as truth:
        assert np.allclose(k["transl"], 1000.0 * m["transl"])
        noise = k["pose"] - truth["pose"][0]
        assert np.allclose(truth["pose"][0], m["pose"])
        assert 0.02 < noise.std() < 0.08
    with pytest.warns(UserWarning, match="mm"):
        frame = SubjectDataset(mm)[0]
    assert frame.scan.diagonal() < 3.0


def test_refuses_non_empty_dir(tmp_path):
    (tmp_path / "keep.txt").write_text("mine")
    with pytest.raises(InputError, match="not empty"):
        synthesize_subject(tmp_path, preset="tiny")
    assert cli_main(["synth", "--out", str(tmp_path), "--preset", "tiny"]) == 2
    assert (tmp_path / "keep.txt").read_text() == "mine"


def test_preview_png(tiny_subject):
    from PIL import Image

    image = np.asarray(Image.open(tiny_subject / "preview.png").convert("RGB"))
    assert image.shape[0] > 300 and image.shape[1] > 600
    background = (image == np.array([245, 245, 245])).all(-1) | (image == 255).all(-1)
    assert 0.1 < (~background).mean() < 0.9
    assert image[~background].std() > 20
