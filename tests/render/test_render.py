"""Headless rendering, video writing and the ``scanimate render`` command."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import trimesh

from scanimate import cli
from scanimate.body import load_body_model
from scanimate.data.meshio import Mesh, write_mesh
from scanimate.render import offscreen
from scanimate.render.raster import contact_sheet
from scanimate.render.video import read_video_frames, read_video_info, side_by_side, write_video

COLOUR = np.array([0.8, 0.3, 0.2])
BACKGROUND = np.array(offscreen.BACKGROUND)


@pytest.fixture(scope="module")
def body():
    return load_body_model("anny24-small")


def _sphere():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    return sphere.vertices, sphere.faces, np.tile(COLOUR, (len(sphere.vertices), 1))


def _covered(image: np.ndarray) -> float:
    """Fraction of pixels that differ from the background."""
    return float((np.abs(image.astype(int) - BACKGROUND).sum(-1) > 12).mean())


def test_coloured_sphere_pyrender_or_fallback():
    v, f, c = _sphere()
    image = offscreen.render_mesh(v, f, c, size=(96, 80))
    assert image.shape == (80, 96, 3) and image.dtype == np.uint8
    assert 0.1 < _covered(image) < 0.9
    centre = image[40, 48] / 255.0
    tolerance = 0.08 if offscreen.backend() == "pyrender" else 0.2
    assert np.abs(centre - COLOUR).max() < tolerance, (centre, offscreen.backend())
    assert (image[2, 2] == BACKGROUND).all()
    grey = offscreen.render_mesh(v, f, None, size=(96, 80))
    assert np.ptp(grey[40, 48].astype(int)) <= 3  # no colours: grey


def test_numpy_backend_when_forced(monkeypatch):
    monkeypatch.setenv("SCANIMATE_RENDER_BACKEND", "numpy")
    v, f, c = _sphere()
    image = offscreen.render_mesh(v, f, c, size=(64, 64), elevation=0.3)
    assert offscreen.backend() == "numpy"
    assert _covered(image) > 0.1 and np.argmax(image[32, 32]) == 0  # red dominates


def test_fallback_without_opengl(tmp_path):
    """With pyrender unimportable the numpy rasteriser is used and one warning is logged."""
    fake = tmp_path / "fake" / "pyrender"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("raise ImportError('no OpenGL here')\n")
    code = textwrap.dedent("""
        import logging, numpy as np, trimesh
        logging.basicConfig(level=logging.WARNING, format="%(message)s")
        from scanimate.render.offscreen import backend, render_mesh
        s = trimesh.creation.icosphere(2)
        image = render_mesh(s.vertices, s.faces, None, size=(40, 30))
        print(backend(), image.shape, int((image != 245).any(-1).sum()))
    """)
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "fake"))
    env.pop("SCANIMATE_RENDER_BACKEND", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    name, *_, covered = out.stdout.split()
    assert name == "numpy" and int(covered) > 100
    warnings = [line for line in out.stderr.splitlines() if "numpy rasteriser" in line]
    assert len(warnings) == 1


def test_turntable_views_differ(body):
    colors = np.random.default_rng(0).random((body.num_vertices, 3))
    views = offscreen.turntable(body.v_template, body.faces, colors, n_views=4, size=(64, 80))
    assert len(views) == 4 and all(v.shape == (80, 64, 3) for v in views)
    for i in range(4):
        for j in range(i + 1, 4):
            assert np.abs(views[i].astype(int) - views[j]).mean() > 1.0, (i, j)
    sheet = contact_sheet(views, offscreen.grid_labels(4), columns=2)
    assert sheet.shape[1] == 128


def test_write_video_frame_count_fps_and_atomicity(tmp_path):
    frames = [np.full((31, 45, 3), 20 * k, np.uint8) for k in range(7)]
    path = tmp_path / "clip.mp4"
    assert write_video(path, iter(frames), fps=15) == 7
    assert read_video_info(path) == (7, 15.0)
    decoded = read_video_frames(path)
    assert decoded[0].shape == (32, 46, 3)  # padded to even sizes for yuv420p
    assert abs(int(decoded[3][10, 10, 0]) - 60) <= 3
    before = path.read_bytes()
    with pytest.raises(ValueError, match="first was"):
        write_video(path, [frames[0], frames[1][:20]], fps=10)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]  # no temporary left


def test_side_by_side_shapes():
    a, b = np.zeros((20, 10, 3), np.uint8), np.zeros((16, 7, 3), np.uint8)
    out = side_by_side([a, b], labels=["a", "b"])
    assert out.shape == (20, 17, 3) and (out[18, 12] == 255).all()


@pytest.fixture(scope="module")
def sequences(tmp_path_factory, body):
    """An animate-like folder (5 posed bodies + motion.json) and a shifted 'ground truth'."""
    root = tmp_path_factory.mktemp("seq")
    colors = np.random.default_rng(1).random((body.num_vertices, 3))
    for k in range(5):
        pose = np.zeros(72)
        pose[16 * 3 + 2], pose[17 * 3 + 2] = -0.2 * k, 0.2 * k
        v = body(pose).vertices[0].numpy()
        write_mesh(root / "pred" / f"frame_{k:05d}.ply", Mesh(v, body.faces, colors))
        write_mesh(root / "gt" / f"frame_{k:05d}.ply", Mesh(v + [0.0, 0.0, 0.01], body.faces))
    (root / "pred" / "motion.json").write_text(json.dumps({"fps": 24, "frames": 5}))
    return root


@pytest.fixture
def render_cli(monkeypatch):
    """cli.main with ``render`` registered (the lead wires it into cli.py)."""
    if "render" not in cli.COMMANDS:
        monkeypatch.setitem(cli.COMMANDS, "render", ("scanimate.render.command", "render"))
    return cli.main


def test_video_command(sequences, tmp_path, render_cli):
    out = tmp_path / "v.mp4"
    assert render_cli(["render", "video", str(sequences / "pred"), "--out", str(out),
                       "--size", "64", "80"]) == 0
    assert read_video_info(out) == (5, 24.0)
    out2 = tmp_path / "v2.mp4"
    assert render_cli(["render", "video", str(sequences / "gt"), "--out", str(out2),
                       "--size", "64", "80", "--fps", "10"]) == 0
    assert read_video_info(out2) == (5, 10.0)


def test_video_of_a_frames_folder_lists_its_compact_scans(body, tmp_path, render_cli):
    """A subject's ``frames/`` as synth and fit write it: ``<id>.mesh.npz`` scans next to the
    ``<id>.npz`` body fits, which are not meshes and are left out."""
    from scanimate.render.command import list_meshes

    frames = tmp_path / "frames"
    v = body(np.zeros(72)).vertices[0].numpy()
    for k in range(3):
        write_mesh(frames / f"seq_{k:04d}.mesh.npz", Mesh(v + [0.01 * k, 0.0, 0.0], body.faces))
        np.savez(frames / f"seq_{k:04d}.npz", pose=np.zeros(72), transl=np.zeros(3))
    assert [p.name for p in list_meshes(frames)] == [f"seq_{k:04d}.mesh.npz" for k in range(3)]
    out = tmp_path / "frames.mp4"
    assert render_cli(["render", "video", str(frames), "--out", str(out),
                       "--size", "32", "40"]) == 0
    assert read_video_info(out) == (3, 30.0)


def test_video_of_a_subject_lists_its_scans_and_its_gt_meshes(body, tmp_path, render_cli):
    """A subject as synth writes it: ``scanimate render video SUBJECT`` shows its scans
    (compact ``.mesh.npz`` and any other format the reader takes, here STL), not its fits or
    minimal body; ``render video SUBJECT/gt`` shows the clean ``gt/<id>.npz`` meshes (sharing
    ``gt/topology.npz``), not the topology, the true poses or the canonical and rest meshes."""
    from scanimate.data.subject_dir import SubjectDir, SubjectMeta
    from scanimate.render.command import list_meshes

    subject = SubjectDir(tmp_path / "subject")
    subject.write_meta(SubjectMeta(name="subject"))
    v = body(np.zeros(72)).vertices[0].numpy()
    mesh = Mesh(v, body.faces)
    write_mesh(subject.minimal_body_path, mesh)
    ids = [f"walk_{k:04d}" for k in range(3)]
    for k, fid in enumerate(ids[:2]):
        subject.write_scan(fid, Mesh(v + [0.01 * k, 0.0, 0.0], body.faces))
    trimesh.Trimesh(v, body.faces, process=False).export(subject.frames_dir / f"{ids[2]}.stl")
    for fid in ids:
        subject.write_fit(fid, np.zeros(72), np.zeros(3), np.zeros(10))
    write_mesh(subject.gt_topology_path, mesh)
    for k, fid in enumerate(ids):
        write_mesh(subject.gt_frame_path(fid), Mesh(v + [0.0, 0.01 * k, 0.0], body.faces),
                   topology=subject.gt_topology_path.name)
    for path in (subject.gt_canonical_path, subject.gt_rest_path):
        write_mesh(path, mesh)
    np.savez(subject.gt_poses_path, ids=np.array(ids), pose=np.zeros((3, 72)),
             transl=np.zeros((3, 3)))
    assert [p.name for p in list_meshes(subject.root)] == [
        "walk_0000.mesh.npz", "walk_0001.mesh.npz", "walk_0002.stl"]
    assert list_meshes(subject.frames_dir) == list_meshes(subject.root)
    assert [p.name for p in list_meshes(subject.gt_dir)] == [f"{i}.npz" for i in ids]
    out = tmp_path / "gt.mp4"
    assert render_cli(["render", "video", str(subject.gt_dir), "--out", str(out),
                       "--size", "32", "40"]) == 0
    assert read_video_info(out) == (3, 30.0)


def test_compare_and_turntable_commands(sequences, tmp_path, render_cli, capsys):
    out = tmp_path / "c.mp4"
    assert render_cli(["render", "compare", str(sequences / "gt"), str(sequences / "pred"),
                       "--out", str(out), "--size", "48", "64"]) == 0
    assert read_video_info(out) == (5, 24.0)
    assert read_video_frames(out)[0].shape == (64, 3 * 48 + 4, 3)
    assert "mean vertex error" in capsys.readouterr().out
    png = tmp_path / "t.png"
    assert render_cli(["render", "turntable", str(sequences / "pred" / "frame_00002.ply"),
                       "--out", str(png), "--views", "3", "--size", "40", "48"]) == 0
    assert png.stat().st_size > 0


def test_missing_folder_returns_2(tmp_path, render_cli, capsys):
    missing = tmp_path / "nothing_here"
    assert render_cli(["render", "video", str(missing), "--out", str(tmp_path / "x.mp4")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(missing) in err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert render_cli(["render", "compare", str(empty), str(missing),
                       "--out", str(tmp_path / "x.mp4")]) == 2
    assert not (tmp_path / "x.mp4").exists()
