"""A subject whose scans have no vertex colours (plain OBJ, STL, many scanners' exports) trains
skinning and geometry, drops the texture stage with one line before any training, and every
later command (animate, export, eval) works on the run; asking for the texture stage by name is a
one-line error before anything is written."""

import contextlib
import io
import json
import shutil
from types import SimpleNamespace

import numpy as np
import pytest

from scanimate.cli import main
from scanimate.data.meshio import Mesh, read_mesh, write_mesh
from scanimate.errors import InputError
from scanimate.train.command import colour_plan

TINY = ["--quiet", "seed=0", "skinning.net.widths=[16,16,16]", "skinning.scan_points=200",
        "skinning.body_points=200", "skinning.smooth_triangles=50",
        "skinning.pretrain.epochs=1", "skinning.joint.epochs=1", "skinning.refine_iterations=0",
        "geometry.iterations=20", "geometry.net.widths=[32,32,32,32]",
        "geometry.net.skip_layer=2", "geometry.net.num_freqs=2", "geometry.surface_points=300",
        "geometry.box_points=100", "geometry.perturbed_points=300", "device=cpu"]


def strip_colours(subject, ids=None) -> None:
    """Rewrite the subject's scans (all, or those of ``ids``) without vertex colours."""
    for path in sorted((subject / "frames").glob("*.ply")):
        if ids is None or path.stem in ids:
            mesh = read_mesh(path)
            write_mesh(path, Mesh(mesh.vertices, mesh.faces))


@pytest.fixture(scope="module")
def bare_subject(body_subject, tmp_path_factory):
    """The session's body subject without colours; its last two frames held out (interp,
    extrap) so that eval has something to score."""
    subject = tmp_path_factory.mktemp("colourless") / "subject"
    shutil.copytree(body_subject, subject)
    strip_colours(subject)
    meta = json.loads((subject / "subject.json").read_text())
    ids = meta["split"]["train"]
    meta["split"] = {"train": ids[:4], "interp": ids[4:5], "extrap": ids[5:]}
    (subject / "subject.json").write_text(json.dumps(meta))
    assert all(read_mesh(p).colors is None for p in (subject / "frames").glob("*.ply"))
    return subject


@pytest.fixture(scope="module")
def bare_run(bare_subject, tmp_path_factory):
    """(run folder, train stdout) of the default stages on the colourless subject."""
    run = tmp_path_factory.mktemp("colourless_run") / "run"
    return run, _train(bare_subject, run)


def _train(subject, run, *more: str) -> str:
    """``scanimate train`` with the default stages; returns what it printed."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["train", str(subject), "--out", str(run), *more, *TINY])
    assert code == 0, out.getvalue()
    return out.getvalue()


def test_colourless_subject_trains_without_a_texture_stage(bare_subject, bare_run):
    run, stdout = bare_run
    lines = stdout.strip().splitlines()
    assert lines[0] == "no colours in the scans: no texture stage"  # said first, before training
    assert [line.split()[0] for line in lines[1:]] == ["skinning", "geometry"]
    assert (run / "checkpoints" / "skinning.pt").is_file()
    assert (run / "checkpoints" / "geometry.pt").is_file()
    assert not (run / "checkpoints" / "texture.pt").exists()
    assert not (run / "texture.json").exists()
    # again with --resume: the same line first, and nothing left to train
    assert _train(bare_subject, run, "--resume").strip().splitlines() == [
        "no colours in the scans: no texture stage", "skinning: already complete, skipped",
        "geometry: already complete, skipped"]


def test_every_later_command_works_on_a_colourless_run(bare_run, tmp_path, capsys):
    from scanimate.export.gltf_read import read_rigged_glb

    run, _ = bare_run
    anim = tmp_path / "anim"
    assert main(["animate", str(run), "--motion", "cmu_01_01", "--frames", "0:2", "--res", "24",
                 "--out", str(anim), "--quiet", "--format", "glb"]) == 0
    assert len(list(anim.glob("*.glb"))) == 2
    assert main(["animate", str(run), "--motion", "cmu_01_01", "--frames", "0:1", "--res", "24",
                 "--out", str(tmp_path / "ply"), "--quiet"]) == 0
    (ply,) = (tmp_path / "ply").glob("*.ply")
    posed = read_mesh(ply)
    assert posed.n_faces > 0 and posed.colors is None

    glb = tmp_path / "avatar.glb"
    assert main(["export", str(run), "--out", str(glb), "--res", "24", "--motion", "cmu_01_01",
                 "--frames", "0:2"]) == 0
    rigged = read_rigged_glb(glb)
    assert rigged.colors is None and len(rigged.vertices) > 0

    metrics = tmp_path / "metrics.json"
    assert main(["eval", str(run), "--frames", "1", "--res", "24", "--points", "1000",
                 "--json", str(metrics)]) == 0
    figures = json.loads(metrics.read_text())["splits"]
    assert set(figures) == {"interp", "extrap"}
    for split in figures.values():
        assert split["color"] is None  # no colour metrics, and no crash
        assert np.isfinite(split["methods"]["ours"]["s2m_mm"])

    capsys.readouterr()
    code = main(["export", str(run), "--out", str(tmp_path / "atlas.glb"), "--res", "24",
                 "--texture-atlas", "8"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--texture-atlas needs a colour field" in err[0]
    assert not (tmp_path / "atlas.glb").exists()


@pytest.mark.parametrize("stages", ["texture", "skinning,geometry,texture"])
def test_texture_stage_by_name_is_a_one_line_error(bare_subject, tmp_path, capsys, stages):
    run = tmp_path / "run"
    code = main(["train", str(bare_subject), "--out", str(run), "--stages", stages, *TINY])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2 and len(lines) == 1, captured.err
    assert str(bare_subject) in lines[0] and "no vertex colours" in lines[0]
    assert not run.exists()  # refused before the run directory was made


def _subject(colours: list[bool]) -> SimpleNamespace:
    frames = [SimpleNamespace(scan=SimpleNamespace(colors=np.zeros((3, 3)) if c else None))
              for c in colours]
    return SimpleNamespace(frames=frames, root="subj")


def test_colour_plan():
    stages = ["skinning", "geometry", "texture"]
    assert colour_plan(_subject([True, True]), stages, explicit=False) == (stages, None)
    assert colour_plan(_subject([True, True]), stages, explicit=True) == (stages, None)
    # some scans coloured: the texture stage stays, learning from those (told how many)
    kept, note = colour_plan(_subject([True, False, True]), stages, explicit=True)
    assert kept == stages and note.startswith("colours in 2 of 3 scans")
    # none coloured: dropped from the default stages, refused by name
    assert colour_plan(_subject([False, False]), stages, explicit=False) == (
        ["skinning", "geometry"], "no colours in the scans: no texture stage")
    with pytest.raises(InputError, match="subj: the scans have no vertex colours"):
        colour_plan(_subject([False, False]), stages, explicit=True)
    # without the texture stage nothing is looked at or said
    assert colour_plan(_subject([False]), ["skinning"], explicit=True) == (["skinning"], None)
