"""Bad inputs that cross stages: each gets one line naming the file, exit code 2, and nothing
half-written. (Reader-level cases live beside their readers in tests/data and tests/body;
docs/bad_inputs.md lists them all.)"""

import errno
import json
import shutil

import numpy as np
import pytest
import torch

from scanimate.cli import main
from scanimate.data.meshio import Mesh, read_mesh, write_mesh
from scanimate.errors import InputError
from scanimate.models.checkpoint import load_checkpoint, save_checkpoint

TINY = ["--quiet", "skinning.net.widths=[16,16,16]", "skinning.scan_points=200",
        "skinning.body_points=200", "skinning.smooth_triangles=50",
        "skinning.pretrain.epochs=1", "skinning.joint.epochs=1"]


def _one_line_error(capsys, code, needle):
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, captured.err
    assert len(lines) == 1, lines
    assert "Traceback" not in captured.err
    assert needle in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def subject(body_subject, tmp_path):
    dst = tmp_path / "subject"
    shutil.copytree(body_subject, dst)
    return dst


@pytest.fixture(scope="module")
def trained(body_subject, tmp_path_factory):
    run = tmp_path_factory.mktemp("run") / "run"
    assert main(["train", str(body_subject), "--out", str(run), "--stages", "skinning",
                 *TINY]) == 0
    return run


def test_scan_far_from_its_fit(subject, tmp_path, capsys):
    scan = subject / "frames" / "seq_0002.ply"
    mesh = read_mesh(scan)
    mesh.vertices = mesh.vertices + np.array([0.0, 0.0, 0.5])  # half a metre off
    write_mesh(scan, mesh)
    code = main(["train", str(subject), "--out", str(tmp_path / "r"), *TINY])
    _one_line_error(capsys, code, "seq_0002.ply")
    assert not (tmp_path / "r" / "checkpoints").exists()


def test_non_manifold_scan_warns_and_goes_on(subject, tmp_path, caplog):
    scan = subject / "frames" / "seq_0001.ply"
    mesh = read_mesh(scan)
    f = mesh.faces
    extra = np.array([[f[0, 0], f[0, 1], f[5, 2]], [f[0, 0], f[0, 1], f[9, 2]]])
    write_mesh(scan, Mesh(mesh.vertices, np.concatenate([f, extra]), mesh.colors))
    with caplog.at_level("WARNING"):
        assert main(["train", str(subject), "--out", str(tmp_path / "r"), "--stages",
                     "skinning", *TINY]) == 0
    assert any("non-manifold" in r.message and "seq_0001" in r.message for r in caplog.records)


def test_missing_checkpoint(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt")


def test_corrupt_and_truncated_checkpoints(trained, tmp_path):
    good = (trained / "checkpoints" / "skinning.pt").read_bytes()
    bad = tmp_path / "bad.pt"
    bad.write_bytes(good[: len(good) // 2])
    with pytest.raises(InputError, match="corrupt"):
        load_checkpoint(bad)
    bad.write_bytes(b"\x00" * 100)
    with pytest.raises(InputError, match="bad.pt"):
        load_checkpoint(bad)


class Evil:
    """Any non-tensor class: weights_only loading must refuse to build it."""


def test_pickled_object_in_checkpoint_is_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"model": Evil()}, path)
    with pytest.raises(InputError, match="evil.pt"):
        load_checkpoint(path)


def test_checkpoint_from_another_config(trained, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    cfg = (run / "config.yaml").read_text().replace("- 16\n", "- 24\n")
    (run / "config.yaml").write_text(cfg)
    code = main(["eval-skinning", str(run)])
    _one_line_error(capsys, code, "skinning.pt")


def test_corrupt_checkpoint_on_resume(trained, tmp_path, capsys, body_subject):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    (run / "checkpoints" / "skinning.pt").write_bytes(b"garbage")
    code = main(["train", str(body_subject), "--out", str(run), "--resume", *TINY])
    _one_line_error(capsys, code, "skinning.pt")


@pytest.mark.parametrize("args,needle", [
    (["skinning.no_such_key=1"], "no_such_key"),
    (["skinning.pretrain.epochs=many"], "epochs"),
    (["--preset", "nonexistent"], "nonexistent"),
    (["--stages", "skinning,dance"], "dance"),
    (["--resume", "--force"], "--resume"),
    (["precision=half"], "unknown precision 'half'"),
    (["geometry.bridged_pose_encoding=both"], "bridged_pose_encoding must be local or global"),
    (["skinning.net.bridged_prior_field=smooth"], "bridged_prior_field must be one of"),
    (["geometry.bridged_near_surface=-1"], "bridged_near_surface must be a weight >= 0"),
    (["geometry.near_surface_band=0"], "near_surface_band must be > 0"),
    (["geometry.bridged_gap_share=1"], "bridged_gap_share must be a share in [0, 1)"),
    (["geometry.gap_threshold=0.6"], "gap_threshold must be in (0, 0.5]"),
    (["geometry.bridged_motion_lags=[0.2,0]"], "bridged_motion_lags must be positive seconds"),
    (["geometry.motion_lags=[-0.1]"], "motion_lags must be positive seconds"),
    (["geometry.motion_break_speed=0"], "motion_break_speed must be > 0"),
    (["skinning.net.prior_legs_margin=-0.01"], "prior_legs_margin must be >= 0 metres"),
    (["geometry.motion_min_share=1.5"], "motion_min_share must be a share in [0, 1]"),
])
def test_bad_options(body_subject, tmp_path, capsys, args, needle):
    code = main(["train", str(body_subject), "--out", str(tmp_path / "r"), *TINY, *args])
    _one_line_error(capsys, code, needle)
    assert not (tmp_path / "r").exists()


def test_missing_subject_and_run_dirs(tmp_path, capsys):
    code = main(["train", str(tmp_path / "nowhere"), "--out", str(tmp_path / "r")])
    _one_line_error(capsys, code, "nowhere")
    code = main(["animate", str(tmp_path / "norun"), "--motion", "cmu_01_01", "--out",
                 str(tmp_path / "a")])
    _one_line_error(capsys, code, "norun")


def test_a_negative_animation_batch_is_one_error_and_writes_nothing(tmp_path, capsys):
    code = main(["animate", str(tmp_path / "norun"), "--motion", "cmu_01_01", "--batch", "-1",
                 "--out", str(tmp_path / "a")])
    _one_line_error(capsys, code, "--batch must be >= 0")
    assert not (tmp_path / "a").exists()


def test_disk_full_leaves_nothing_half_written(tmp_path, monkeypatch, capsys, body_subject):
    """A failing write (simulated ENOSPC) leaves no partial file and gives one line."""
    import scanimate.utils.io as io

    real_replace = io.os.replace

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", str(dst))

    monkeypatch.setattr(io.os, "replace", full)
    target = tmp_path / "out.json"
    with pytest.raises(OSError):
        io.atomic_write_json(target, {"a": 1})
    assert not target.exists() and list(tmp_path.iterdir()) == []
    code = main(["train", str(body_subject), "--out", str(tmp_path / "r"), *TINY])
    line = _one_line_error(capsys, code, "No space left on device")
    assert "config.yaml" in line
    monkeypatch.setattr(io.os, "replace", real_replace)
    assert not (tmp_path / "r" / "config.yaml").exists()
    assert not [p for p in (tmp_path / "r").rglob("*") if p.is_file()]


@pytest.mark.parametrize("body_model", [
    "smplx-unknown",  # an unknown body model name
    "smpl",  # SMPL without its model file
])
def test_body_model_in_subject_that_cannot_load(subject, tmp_path, capsys, body_model):
    meta = json.loads((subject / "subject.json").read_text())
    meta["body_model"] = body_model
    (subject / "subject.json").write_text(json.dumps(meta))
    code = main(["train", str(subject), "--out", str(tmp_path / "r"), *TINY])
    _one_line_error(capsys, code, body_model)


def test_save_checkpoint_failure_keeps_old_file(tmp_path, monkeypatch):
    path = tmp_path / "c.pt"
    save_checkpoint(path, {"a": torch.ones(2)})
    monkeypatch.setattr(torch, "save", lambda *a, **k: (_ for _ in ()).throw(
        OSError(errno.ENOSPC, "No space left on device")))
    with pytest.raises(OSError):
        save_checkpoint(path, {"a": torch.zeros(2)})
    assert torch.equal(load_checkpoint(path)["a"], torch.ones(2))
    assert [p.name for p in tmp_path.iterdir()] == ["c.pt"]
