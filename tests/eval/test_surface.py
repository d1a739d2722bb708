"""Surface figures of an avatar and its baselines on held-out frames (scanimate eval)."""

import argparse
import dataclasses
import json
import math

import numpy as np
import pytest
import torch
import trimesh

from scanimate.body import load_body_model
from scanimate.cli import main as cli_main
from scanimate.data.dataset import SubjectDataset
from scanimate.data.meshio import Mesh, write_mesh
from scanimate.errors import ConfigError, ScanimateError
from scanimate.eval import command
from scanimate.eval.baselines import REGISTRY, Baseline, NakedBody, RiggedScan
from scanimate.eval.surface import (
    METRICS,
    TriMesh,
    error_picture,
    evaluate_split,
    format_report,
    frame_metrics,
    reference_mesh,
)

TINY = ["skinning.pretrain.epochs=2", "skinning.joint.epochs=2", "skinning.net.widths=[32,32,32]",
        "skinning.scan_points=300", "skinning.body_points=300", "skinning.smooth_triangles=100",
        "geometry.iterations=20", "geometry.net.widths=[32,32,32,32]", "geometry.net.skip_layer=2",
        "geometry.net.num_freqs=2", "geometry.surface_points=300", "geometry.box_points=100",
        "geometry.perturbed_points=300", "device=cpu"]


def make_split_subject(root, num_frames=6, seed=0):
    """Posed small bodies; GT = the body pushed out by 1 cm along its normals, scan = the GT
    with 20 triangles cut out. Frames 0-2 train, 3-4 interp, 5 extrap."""
    body = load_body_model("anny24-small")
    rng = np.random.default_rng(seed)
    (root / "frames").mkdir(parents=True)
    (root / "gt").mkdir()
    ids = []
    for i in range(num_frames):
        pose = np.zeros(72)
        pose[3:] = rng.normal(0, 0.25, 69)
        pose[:3] = rng.normal(0, 0.2, 3)
        transl = rng.normal(0, 0.1, 3)
        out = body.forward(torch.as_tensor(pose, dtype=torch.float32)[None], None,
                           torch.as_tensor(transl, dtype=torch.float32)[None])
        verts = out.vertices[0].double().numpy()
        verts = verts + 0.01 * trimesh.Trimesh(verts, body.faces, process=False).vertex_normals
        keep = np.ones(len(body.faces), dtype=bool)
        keep[rng.choice(len(body.faces), 20, replace=False)] = False
        fid = f"seq_{i:04d}"
        ids.append(fid)
        write_mesh(root / "frames" / f"{fid}.ply", Mesh(verts, body.faces[keep]))
        write_mesh(root / "gt" / f"{fid}.ply", Mesh(verts, body.faces))
        np.savez(root / "frames" / f"{fid}.npz", pose=pose, transl=transl, betas=np.zeros(10))
    meta = {"name": "splitsubject", "body_model": "anny24-small", "betas": [0.0] * 10,
            "units": "m", "fps": 30.0,
            "split": {"train": ids[:3], "interp": ids[3:5], "extrap": ids[5:]}}
    (root / "subject.json").write_text(json.dumps(meta))
    return root


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """(subject dir, local-encoding run, global-encoding run), each trained for seconds."""
    from scanimate.animate.avatar import Avatar

    base = tmp_path_factory.mktemp("evalsurface")
    subject = make_split_subject(base / "subject")
    runs = {}
    for encoding in ("local", "global"):
        out = base / f"run_{encoding}"
        args = ["train", str(subject), "--out", str(out), "--quiet",
                "--stages", "skinning,geometry", *TINY, f"geometry.pose_encoding={encoding}"]
        assert cli_main(args) == 0
        runs[encoding] = out
    return subject, Avatar(runs["local"]), Avatar(runs["global"]), runs


@pytest.fixture(scope="module")
def interp_results(trained):
    subject, avatar, global_avatar, _ = trained
    return evaluate_split(avatar, subject, "interp", resolution=32, num_points=2000,
                          global_avatar=global_avatar)


def test_every_method_gives_finite_json_able_figures(interp_results):
    res = interp_results
    assert res["split"] == "interp" and res["frames"] == ["seq_0003", "seq_0004"]
    assert res["reference"] == "gt"
    assert list(res["methods"]) == ["ours", "global_encoding", "rigged_scan", "naked_body"]
    for figures in res["methods"].values():
        assert set(figures["per_frame"]) == set(res["frames"])
        for metric in METRICS:
            assert math.isfinite(figures[metric]) and figures[metric] >= 0
            mean = np.mean([f[metric] for f in figures["per_frame"].values()])
            assert figures[metric] == pytest.approx(mean)
    json.dumps(res, allow_nan=False)
    assert res["rigged_scan"]["frame"] == "seq_0000"


def test_naked_body_is_one_centimetre_inside_the_gt(interp_results):
    naked = interp_results["methods"]["naked_body"]
    assert 8.5 < naked["s2m_mm"] < 10.5
    assert 8.5 < naked["chamfer_mm"] < 10.5
    assert naked["normal"] < 0.1
    # the rigged scan is the GT shape (minus holes, LBS artefacts): much closer than the body
    assert interp_results["methods"]["rigged_scan"]["s2m_mm"] < 0.5 * naked["s2m_mm"]


def test_perfect_prediction_scores_zero(trained):
    subject = trained[0]
    frame = SubjectDataset(subject, split="extrap")[0]
    ref, kind = reference_mesh(frame)
    assert kind == "gt" and len(ref.faces) > len(frame.scan.faces)
    figures = frame_metrics(ref, TriMesh(ref.vertices.copy(), ref.faces.copy()), 3000)
    assert figures["s2m_mm"] < 1e-6 and figures["chamfer_mm"] < 1e-6
    assert figures["normal"] < 1e-6
    raw, kind = reference_mesh(dataclasses.replace(frame, gt_path=None))
    assert kind == "scan" and len(raw.faces) == len(frame.scan.faces)


def test_rigged_scan_reposed_to_its_own_frame_is_the_scan(trained):
    subject, avatar = trained[0], trained[1]
    frame = SubjectDataset(subject, split="train")[0]
    rig = RiggedScan(avatar.subject.body, frame, avatar.space.pose)
    assert 0.5 < rig.kept_area_fraction <= 1.0
    posed = rig.posed_mesh(frame, frame.pose, frame.transl)
    np.testing.assert_allclose(posed.vertices, frame.scan.vertices[rig.source_index], atol=1e-4)
    assert rig.info() == {"frame": frame.id, "kept_area_fraction": rig.kept_area_fraction}
    body = NakedBody(avatar.subject.body).posed_mesh(frame, frame.pose, frame.transl)
    assert body.vertices.shape == (len(avatar.subject.body.v_template), 3)


class GroundTruthCopy(Baseline):
    """A baseline that returns each frame's reference surface, moved by the translation it is
    given less the frame's own: perfect when scored in the frame's fit."""

    name = "gt_copy"
    label = "GT copy"

    def __init__(self, subject_dir):
        self.subject_dir = subject_dir

    @classmethod
    def build(cls, inputs):
        return cls(inputs.subject_dir)

    def posed_mesh(self, frame, pose, transl):
        reference, _ = reference_mesh(frame)
        shift = np.asarray(transl) - frame.transl
        return TriMesh(reference.vertices + shift, reference.faces)

    def info(self):
        return {"subject": self.subject_dir.name}


def test_the_scorer_builds_and_scores_every_registered_baseline_asked_for(trained,
                                                                          monkeypatch):
    subject, avatar = trained[0], trained[1]
    monkeypatch.setitem(REGISTRY, GroundTruthCopy.name, GroundTruthCopy)
    res = evaluate_split(avatar, subject, "extrap", resolution=16, num_points=500,
                         baselines=("gt_copy", "naked_body"))
    assert list(res["methods"]) == ["ours", "naked_body", "gt_copy"]  # the registry's order
    assert res["methods"]["gt_copy"]["s2m_mm"] < 1e-6
    assert res["methods"]["naked_body"]["s2m_mm"] > 5.0
    assert res["gt_copy"] == {"subject": subject.name} and "rigged_scan" not in res
    rows = [line for line in format_report({"extrap": res}).splitlines()
            if line.startswith("| ")]
    assert [r.split(" | ")[0] for r in rows[1:]] == ["| ours", "| naked body", "| GT copy"]
    with pytest.raises(ConfigError, match="unknown baseline.*nope"):
        evaluate_split(avatar, subject, "extrap", baselines=("nope",))


def test_report_table_and_picture(interp_results, trained, tmp_path):
    table = format_report({"interp": interp_results})
    rows = [line for line in table.splitlines() if line.startswith("| ")]
    assert rows[0].startswith("| method | interp D_s2m (mm) | interp D_n | interp Chamfer")
    assert rows[1].startswith("| ours |") and rows[-1].startswith("| naked body |")
    frame = SubjectDataset(trained[0], split="extrap")[0]
    ref, _ = reference_mesh(frame)
    from scanimate.eval.surface import PictureRow

    shifted = TriMesh(ref.vertices + [0.0, 0.0, 0.01], ref.faces)
    path = error_picture(tmp_path / "p.png", [PictureRow(frame.id, ref, shifted)],
                         size=(60, 80))
    assert path.is_file() and path.read_bytes()[:4] == b"\x89PNG"


def _main(argv):
    """What scanimate.cli does for a subcommand: parse, run, ScanimateError -> exit code."""
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    try:
        return command.run(parser.parse_args(argv))
    except ScanimateError as exc:
        print(f"scanimate: error: {exc}")
        return exc.exit_code


def test_command_writes_json_and_pictures(trained, tmp_path, capsys):
    subject, _, _, runs = trained
    out = tmp_path / "eval.json"
    argv = [str(runs["local"]), "--data", str(subject), "--json", str(out), "--res", "32",
            "--points", "500", "--frames", "1", "--picture", str(tmp_path / "pics"),
            "--baseline-run", str(runs["global"]), "--device", "cpu",
            "--refit-setting", "iterations=10", "--refit-setting", "avatar_points=500"]
    assert _main(argv) == 0
    printed = capsys.readouterr().out
    assert "| ours |" in printed and "| global pose encoding |" in printed
    # the default --poses both: the per-method table first, then the shared one, titled
    from scanimate.eval.surface import TABLE_TITLES

    assert printed.index(TABLE_TITLES["per_method"]) < printed.index(TABLE_TITLES["shared"])
    assert printed.count("| rigged scan |") == 2
    saved = json.loads(out.read_text())
    assert list(saved["splits"]) == ["interp", "extrap"]
    assert saved["poses"] == "both" and saved["refit_config"]["iterations"] == 10
    assert saved["refit_config"]["passes"] == 3  # the evaluation's own default (EVAL_REFINEMENT)
    interp = saved["splits"]["interp"]
    assert interp["frames"] == ["seq_0003"]  # --frames 1
    assert interp["poses"] == "per_method" and interp["title"] == TABLE_TITLES["per_method"]
    assert interp["shared_poses"]["title"] == TABLE_TITLES["shared"]
    assert set(interp["shared_poses"]["methods"]) == set(interp["methods"])
    refined = interp["pose_refinement"]
    assert set(refined) == {"ours", "global_encoding", "rigged_scan", "naked_body"}
    assert all(len(refined[m]["per_frame"]["seq_0003"]["pose"]) == 72
               for m in ("ours", "global_encoding", "rigged_scan"))
    assert "per_frame" not in refined["naked_body"]
    assert (tmp_path / "pics" / "interp.png").is_file()
    assert (tmp_path / "pics" / "extrap.png").is_file()


def test_command_bad_input_exits_2(trained, tmp_path, capsys):
    subject, _, _, runs = trained
    assert _main([str(tmp_path / "missing"), "--data", str(subject)]) == 2
    assert _main([str(runs["local"]), "--data", str(subject), "--split", "nope"]) == 2
    assert _main([str(runs["local"]), "--data", str(tmp_path / "nodata")]) == 2
    assert _main([str(runs["local"]), "--data", str(subject), "--refit-setting",
                  "iterations=-1"]) == 2
    assert _main([str(runs["local"]), "--data", str(subject), "--refit-setting", "nope=1"]) == 2
    err = capsys.readouterr().out.strip().splitlines()
    assert len(err) == 5 and all(line.startswith("scanimate: error:") for line in err)
