"""``scanimate fit`` end to end on small scan folders, and its bad inputs (one line, exit 2,
nothing written)."""

from __future__ import annotations

import json
from dataclasses import fields

import numpy as np
import pytest

from scanimate.cli import main
from scanimate.config import FitConfig, settings_from_yaml
from scanimate.data.dataset import SubjectDataset
from scanimate.eval.fit_metrics import fit_errors
from tests.fit.conftest import quick_overrides, quick_solver, true_poses, write_scans

FRAMES = 4


@pytest.fixture(scope="module")
def scans(tmp_path_factory, small_body):
    root = tmp_path_factory.mktemp("scans")
    poses, transl = true_poses(FRAMES)
    write_scans(root / "plain", small_body, poses, transl, floor=True)
    # the same scans in millimetres, z up, with names in another sequence
    write_scans(root / "mm_z", small_body, poses, transl, scale=1000.0, up="z", floor=True)
    return root, poses, transl


@pytest.fixture(scope="module")
def fitted(scans, tmp_path_factory):
    root, _, _ = scans
    out = tmp_path_factory.mktemp("fits")
    for name in ("plain", "mm_z"):
        code = main(["fit", str(root / name), "--out", str(out / name), "--body",
                     "anny24-small", "--every", "2", "--quiet", *quick_overrides()])
        assert code == 0
    return out


def _errors(small_body, subject, poses, transl):
    fits = [np.load(subject / "frames" / f"walk_{i:04d}.npz") for i in range(FRAMES)]
    pose = np.stack([f["pose"] for f in fits])
    tr = np.stack([f["transl"] for f in fits])
    return fit_errors(small_body, pose, tr, fits[0]["betas"], poses, transl,
                      np.zeros(small_body.num_betas))


def test_fit_writes_a_subject_that_training_reads(fitted, scans, small_body):
    _, poses, transl = scans
    subject = fitted / "plain"
    meta = json.loads((subject / "subject.json").read_text())
    assert meta["body_model"] == "anny24-small" and meta["units"] == "m"
    assert meta["split"] == {"train": ["walk_0000", "walk_0002"],
                             "interp": ["walk_0001", "walk_0003"], "extrap": []}
    frames = list(SubjectDataset(subject, split="train"))
    assert [f.id for f in frames] == ["walk_0000", "walk_0002"]
    assert (subject / "minimal_body.ply").is_file() and (subject / "fit_overlay.png").is_file()
    report = json.loads((subject / "fit_report.json").read_text())
    assert report["summary"]["frames"] == FRAMES and report["rejected"] == []
    assert all(f["outside_mm"] < 5 for f in report["frames"])
    assert "<table>" in (subject / "fit_report.html").read_text()
    # the solver settings it was fitted with, the overrides included, read back
    assert meta["fit"]["config"] == "fit_config.yaml"
    saved = settings_from_yaml(FitConfig, (subject / "fit_config.yaml").read_text(), "fit")
    assert saved == quick_solver() and saved != FitConfig()
    err = _errors(small_body, subject, poses, transl)
    assert err["mpjpe_mm"] < 30 and err["rest_vertex_mm"] < 15, err
    # the per-joint figures average to the whole ones
    assert len(err["per_joint_rotation_deg"]) == 24
    assert np.isclose(np.mean(list(err["per_joint_rotation_deg"].values())),
                      err["rotation_deg"], atol=0.01)
    assert np.isclose(np.mean(list(err["per_joint_mpjpe_mm"].values())), err["mpjpe_mm"],
                      atol=0.01)


def test_units_and_up_axis_do_not_change_the_fit(fitted, scans, small_body):
    _, poses, transl = scans
    world = json.loads((fitted / "mm_z" / "subject.json").read_text())["fit"]["world"]
    assert world["units"] == "mm" and world["up"] == "z"
    a = _errors(small_body, fitted / "plain", poses, transl)["mpjpe_mm"]
    # the mm / z-up fit lives in its own y-up world: compare it after mapping the truth there
    rot = np.asarray(world["rotation"])
    fits = [np.load(fitted / "mm_z" / "frames" / f"walk_{i:04d}.npz") for i in range(FRAMES)]
    from scanimate.eval.fit_metrics import posed_joints_and_rotations

    jf, _ = posed_joints_and_rotations(small_body, np.stack([f["pose"] for f in fits]),
                                       fits[0]["betas"], np.stack([f["transl"] for f in fits]))
    jt, _ = posed_joints_and_rotations(small_body, poses, np.zeros(small_body.num_betas),
                                       transl)
    # file = world_true @ R (see conftest.write_scans); fit world = R file = world_true
    assert np.allclose(rot @ rot.T, np.eye(3), atol=1e-9)
    b = 1000 * np.linalg.norm(jf - jt, axis=-1).mean()
    assert abs(a - b) < 5.0, (a, b)


def test_extrap_and_bad_split(scans, tmp_path, capsys, monkeypatch):
    import scanimate.fit.fitter as fitter

    def no_fit(*args, **kwargs):
        raise AssertionError("a bad --extrap must be refused before any fitting")

    monkeypatch.setattr(fitter, "fit_scans", no_fit)
    root, _, _ = scans
    code = main(["fit", str(root / "plain"), "--out", str(tmp_path / "s"), "--body",
                 "anny24-small", "--extrap", "nope", "--quiet", *quick_overrides()])
    assert code == 2 and "--extrap names sequence 'nope'" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def _run(args, capsys):
    code = main(["fit", *args, "--body", "anny24-small", "--quiet", *quick_overrides()])
    err = capsys.readouterr().err.strip()
    return code, err


def test_bad_inputs_one_line_and_nothing_written(tmp_path, scans, capsys, small_body):
    root, poses, transl = scans
    out = tmp_path / "out"
    empty = tmp_path / "empty"
    empty.mkdir()
    code, err = _run([str(empty), "--out", str(out)], capsys)
    assert code == 2 and "no scans found" in err and len(err.splitlines()) == 1
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "a_0000.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9")
    code, err = _run([str(bad), "--out", str(out)], capsys)
    assert code == 2 and "a_0000.ply" in err and len(err.splitlines()) == 1
    faceless = tmp_path / "faceless"
    faceless.mkdir()
    (faceless / "a_0000.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\n"
                                         "property float x\nproperty float y\nproperty float z\n"
                                         "end_header\n0 0 0\n1 0 0\n0 1 0\n")
    code, err = _run([str(faceless), "--out", str(out)], capsys)
    assert code == 2 and "no faces" in err
    assert not out.exists()
    # an output folder that exists needs --force
    out.mkdir()
    (out / "keep.txt").write_text("x")
    code, err = _run([str(root / "plain"), "--out", str(out)], capsys)
    assert code == 2 and "--force" in err and (out / "keep.txt").is_file()
    # a landmarks file naming an unknown joint
    marks = tmp_path / "marks.json"
    marks.write_text(json.dumps({"left_elbo": [0, 1, 0]}))
    code, err = _run([str(root / "plain"), "--out", str(tmp_path / "o2"), "--landmarks",
                      str(marks)], capsys)
    assert code == 2 and "unknown joint 'left_elbo'" in err and not (tmp_path / "o2").exists()
    # solver settings: an unknown key lists the known ones, a wrong type names the type
    errors = []
    for setting in ("outside_weigth=5", "refine_shape=perhaps"):
        code = main(["fit", str(root / "plain"), "--out", str(tmp_path / "o4"), "--quiet",
                     setting])
        errors.append(capsys.readouterr().err.strip())
        assert code == 2 and "\n" not in errors[-1], errors[-1]
    assert "unknown fit setting 'outside_weigth'" in errors[0]
    assert errors[0].split("settings: ", 1)[1].split(", ") == [f.name for f in fields(FitConfig)]
    assert "fit setting refine_shape needs a value of type bool" in errors[1]
    assert not (tmp_path / "o4").exists()


def test_mixed_units_and_non_person(tmp_path, capsys, small_body):
    poses, transl = true_poses(2)
    mixed = tmp_path / "mixed"
    write_scans(mixed, small_body, poses[:1], transl[:1], names=["a_0000"])
    write_scans(mixed, small_body, poses[1:], transl[1:], scale=1000.0, names=["a_0001"])
    code, err = _run([str(mixed), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "a_0001.ply" in err and "mm" in err
    # a box among the scans is rejected and listed, the person is fitted
    import trimesh

    from scanimate.data.meshio import Mesh, write_mesh

    folder = tmp_path / "withbox"
    write_scans(folder, small_body, poses[:1], transl[:1], names=["s_0000"])
    box = trimesh.creation.box((3.0, 0.2, 3.0))
    write_mesh(folder / "s_0001.ply", Mesh(box.vertices, box.faces))
    code, err = _run([str(folder), "--out", str(tmp_path / "o3")], capsys)
    assert code == 0, err
    report = json.loads((tmp_path / "o3" / "fit_report.json").read_text())
    assert [r["id"] for r in report["rejected"]] == ["s_0001"]
    assert "not a person" in report["rejected"][0]["reason"] or "height" in report[
        "rejected"][0]["reason"]


def test_landmarks_pull_a_joint(tmp_path, capsys, small_body):
    poses, transl = true_poses(1)
    folder = tmp_path / "one"
    write_scans(folder, small_body, poses, transl)
    wrist = 20  # left_wrist
    from scanimate.eval.fit_metrics import posed_joints_and_rotations

    true_joints, _ = posed_joints_and_rotations(small_body, poses, np.zeros(10), transl)
    goal = true_joints[0, wrist] + np.array([0.0, 0.0, 0.25])  # 25 cm in front of the wrist
    marks = tmp_path / "marks.json"
    marks.write_text(json.dumps({"frames": {"walk_0000": {"left_wrist": goal.tolist()}}}))
    heights = []
    for name, extra in (("free", []), ("marked", ["--landmarks", str(marks)])):
        code, err = _run([str(folder), "--out", str(tmp_path / name), "--reject-mm", "1000",
                          *extra], capsys)
        assert code == 0, err
        fit = np.load(tmp_path / name / "frames" / "walk_0000.npz")
        joints, _ = posed_joints_and_rotations(small_body, fit["pose"][None], fit["betas"],
                                               fit["transl"][None])
        heights.append(np.linalg.norm(joints[0, wrist] - goal))
    assert heights[1] < 0.5 * heights[0], heights


def _textured_obj(folder, small_body, write_image: bool):
    from PIL import Image

    from scanimate.data.meshio import read_mesh

    poses, transl = true_poses(1)
    write_scans(folder / "ply", small_body, poses, transl)
    mesh = read_mesh(folder / "ply" / "walk_0000.ply")
    uv = np.stack([np.linspace(0, 1, mesh.n_vertices), np.full(mesh.n_vertices, 0.5)], 1)
    lines = ["mtllib scan.mtl", "usemtl skin"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in mesh.vertices]
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in uv]
    lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in mesh.faces]
    scans = folder / "scans"
    scans.mkdir()
    (scans / "walk_0000.obj").write_text("\n".join(lines) + "\n")
    (scans / "scan.mtl").write_text("newmtl skin\nmap_Kd skin.png\n")
    if write_image:
        Image.new("RGB", (8, 8), (20, 200, 40)).save(scans / "skin.png")
    return scans


@pytest.mark.parametrize("with_image", [True, False])
def test_textured_obj_colours_or_a_warning(tmp_path, capsys, small_body, with_image):
    import warnings

    from scanimate.data.meshio import read_mesh

    scans = _textured_obj(tmp_path, small_body, with_image)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, err = _run([str(scans), "--out", str(tmp_path / "o")], capsys)
    assert code == 0, err
    said = " ".join(str(w.message) for w in caught)
    written = read_mesh(tmp_path / "o" / "frames" / "walk_0000.mesh.npz")
    if with_image:
        assert written.colors is not None
        assert np.allclose(written.colors.mean(0), np.array([20, 200, 40]) / 255, atol=0.02)
    else:
        assert "skin.png" in said
        assert written.colors is None


def test_the_neutral_pull_keeps_wrists_hands_and_toes_still(tmp_path, capsys, small_body):
    from scanimate.fit.solver import NEUTRAL_JOINTS

    poses, transl = true_poses(1, seed=3)
    folder = tmp_path / "one"
    write_scans(folder, small_body, poses, transl)
    turned = {}
    for w in (0, 100):
        out = tmp_path / f"w{w}"
        code, err = _run([str(folder), "--out", str(out), "--reject-mm", "1000",
                          f"w_neutral={w}"], capsys)
        assert code == 0, err
        pose = np.load(out / "frames" / "walk_0000.npz")["pose"].reshape(24, 3)
        turned[w] = np.linalg.norm(pose[list(NEUTRAL_JOINTS)], axis=1).mean()
    # free, the fit turns them somewhere (the scan barely says where); pulled, it leaves them
    assert turned[0] > 0.05 and turned[100] < 0.2 * turned[0], turned
