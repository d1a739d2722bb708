"""Subjects whose frames are OBJ (textured), GLB and STL scans; ``info``'s units and up axis."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch
import trimesh

from scanimate import cli
from scanimate.data.dataset import DataWarning, SubjectDataset
from scanimate.data.units import rotation_to_y_up
from tests.data.test_scan_files import write_textured_obj


@pytest.fixture(autouse=True)
def only_info(monkeypatch):
    monkeypatch.setattr(cli, "COMMANDS", {"info": cli.COMMANDS["info"]})


def run_info(capsys, root):
    rc = cli.main(["info", str(root)])
    out, err = capsys.readouterr()
    return rc, out, err


def rows_of(out):
    return dict(re.split(r"\s{2,}", line, maxsplit=1) for line in out.splitlines())


def replace_scan(root, frame_id, suffix):
    """Re-save frames/<id>.ply as <id><suffix> (trimesh's exporter)."""
    ply = root / "frames" / f"{frame_id}.ply"
    mesh = trimesh.load(ply, process=False)
    ply.unlink()
    out = root / "frames" / f"{frame_id}{suffix}"
    mesh.export(out)
    return out


def test_frames_in_every_format(make_subject, tmp_path, capsys):
    root = make_subject(n_frames=4, colors=True)
    replace_scan(root, "walk_0000", ".glb")
    replace_scan(root, "walk_0001", ".stl")
    replace_scan(root, "walk_0002", ".obj")
    data = SubjectDataset(root)
    assert data.all_ids == ["walk_0000", "walk_0001", "walk_0002", "walk_0003"]
    frames = list(data)
    assert [f.scan_path.suffix for f in frames] == [".glb", ".stl", ".obj", ".ply"]
    assert all(f.scan.n_vertices == 42 and f.scan.n_faces == 80 for f in frames)
    assert frames[0].scan.colors is not None and frames[1].scan.colors is None
    rc, out, err = run_info(capsys, root)
    assert rc == 0, err
    rows = rows_of(out)
    assert rows["detected units"] == "m (3 of 4 scans checked)"
    assert "(3 of 4 scans checked)" in rows["up axis"]  # spheres: any axis, they are round


def test_textured_obj_frame_missing_image_warns(make_subject, capsys):
    root = make_subject(n_frames=2)
    ply = root / "frames" / "walk_0000.ply"
    sphere = trimesh.load(ply, process=False)
    ply.unlink()
    write_textured_obj(root / "frames", image="gone.png", write_image=False)
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in sphere.vertices]
    lines += ["vt 0.5 0.5", "usemtl skin"]
    lines += [f"f {a + 1}/1 {b + 1}/1 {c + 1}/1" for a, b, c in sphere.faces]
    (root / "frames" / "walk_0000.obj").write_text("mtllib scan.mtl\n" + "\n".join(lines))
    (root / "frames" / "scan.obj").unlink()
    with pytest.warns(DataWarning, match=r"walk_0000\.obj: texture image 'gone\.png'"):
        rc, out, err = run_info(capsys, root)
    assert rc == 0, err


@pytest.mark.parametrize("problem", ["no_faces", "truncated"])
def test_bad_glb_frame_is_one_line_error(make_subject, capsys, problem):
    root = make_subject(n_frames=2)
    path = replace_scan(root, "walk_0001", ".glb")
    if problem == "no_faces":
        points = trimesh.PointCloud(trimesh.load(path, force="mesh").vertices)
        trimesh.Scene(points).export(path)
    else:
        path.write_bytes(path.read_bytes()[:100])
    rc, _, err = run_info(capsys, root)
    assert rc == 2 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("scanimate: error: ")
    assert "walk_0001.glb" in lines[0]
    assert ("0 faces" if problem == "no_faces" else "truncated") in lines[0]


def test_info_reports_centimetres_z_up(make_subject, capsys):
    from scanimate.body import load_body_model

    body = load_body_model("anny24-small")
    vertices = body.forward(torch.zeros(1, 72)).vertices[0].double().numpy()
    root = make_subject(n_frames=2)
    for frame_id in ("walk_0000", "walk_0001"):
        (root / "frames" / f"{frame_id}.ply").unlink()
        raw = vertices @ rotation_to_y_up("z") * 100.0  # z up, centimetres
        trimesh.Trimesh(raw, body.faces, process=False).export(root / "frames" / f"{frame_id}.stl")
    with pytest.warns(DataWarning, match="centimetres"):
        rc, out, err = run_info(capsys, root)
    assert rc == 0, err
    rows = rows_of(out)
    assert rows["detected units"] == "cm (2 of 2 scans checked)"  # the loader agrees now
    assert rows["units"] == "cm -> m (2 of 2 scans converted)"
    assert rows["up axis"] == "z (2 of 2 scans checked); the pipeline expects y up"
    assert np.isfinite(float(rows["vertices/scan"].split()[1].rstrip(",")))
