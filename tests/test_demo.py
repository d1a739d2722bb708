"""The demo pipeline end to end at the tiny preset: every output exists, and the figures reach
a known quality.

Measured on this run (tiny subject, seed 0, 2 CPU cores, about 75 s in all), interp / extrap:
D_s2m ours 4.73 / 4.72 mm, naked body 7.70 / 7.66 mm, rigged scan 2.00 / 1.80 mm; colour error
ours 0.061 / 0.061, nearest scan 0.029, the best constant colour (the GT's per-channel median)
0.20. The thresholds below leave a margin on each and are out of reach of a broken stage: with
``geometry.prior=body`` an untrained or unused f is the naked body, and an untrained f^c is
about a constant colour.
"""

import json

import numpy as np
import pytest

from scanimate.cli import main
from scanimate.data.meshio import read_mesh
from scanimate.render.video import read_video_info
from tests.fit.conftest import quick_overrides


def test_demo_fit_step(tiny_subject, tmp_path):
    """The demo's fit step: the scans fitted without their true fits, the ground truth
    attached for eval, and fit.json with the fit's figures against the truth."""
    import argparse

    from scanimate.demo import _fit

    fitted = tmp_path / "fitted"
    # the quick solver's fits are rough: the plausibility checks (tests/fit/test_checks.py)
    # and the fresh starts of large steps are off here, where the step's plumbing is tested
    settings = quick_overrides() + ["step=9", "check_feet=9", "check_far_share=9",
                                    "check_region_share=9", "check_jump=9"]
    _fit(tiny_subject, fitted, argparse.Namespace(quiet=True, fit_setting=settings))
    meta = json.loads((fitted / "subject.json").read_text())
    truth = json.loads((tiny_subject / "subject.json").read_text())
    # --extrap and --every rebuild the synthetic split (frames in name order)
    assert {k: sorted(v) for k, v in meta["split"].items()} == {
        k: sorted(v) for k, v in truth["split"].items()}
    assert sorted(p.stem for p in (fitted / "gt").glob("*.npz")) == sorted(
        [p.name.removesuffix(".mesh.npz") for p in (tiny_subject / "frames").glob("*.mesh.npz")]
        + ["topology"])
    assert read_mesh(next((fitted / "gt").glob("walk_*.npz"))).n_faces > 1000
    fit = json.loads((tmp_path / "fit.json").read_text())
    assert fit["frames"] == 13 and fit["rejected"] == []
    assert fit["rest_vertex_mm"] < 40 and np.median(fit["per_frame_mpjpe_mm"]) < 40

TINY_TRAIN = ["skinning.net.widths=[32,32,32]", "skinning.scan_points=300",
              "skinning.body_points=300", "skinning.smooth_triangles=100",
              "skinning.pretrain.epochs=2", "skinning.joint.epochs=2",
              "geometry.iterations=60", "geometry.net.widths=[64,64,64,64]",
              "geometry.surface_points=500", "geometry.box_points=200",
              "geometry.perturbed_points=500", "texture.iterations=60",
              "texture.widths=[32,32,32]", "texture.surface_points=300"]


def test_tiny_demo(tmp_path, capsys):
    out = tmp_path / "demo"
    # the true fits: this test holds the trained stages to figures; the fit step is tested on
    # its own below (the tiny preset's 5 frames per motion are too far apart to track well)
    code = main(["demo", "--out", str(out), "--preset", "tiny", "--quiet", "--motion-frames",
                 "0:1200", "--stride", "400", "--res", "32", "--eval-frames", "1",
                 "--true-fits", *TINY_TRAIN])
    assert code == 0, capsys.readouterr().err
    for name in ("report.md", "report.html", "animation.mp4", "turntable.png", "interp.png",
                 "extrap.png", "interp.mp4", "extrap.mp4", "metrics.json",
                 "subject/preview.png"):
        assert (out / name).is_file(), name
    meshes = sorted((out / "animation").glob("frame_*.ply"))
    motion = json.loads((out / "animation" / "motion.json").read_text())
    assert len(meshes) == motion["frames"] == 3
    frames, fps = read_video_info(out / "animation.mp4")
    assert frames == 3 and abs(fps - motion["fps"]) < 1e-6
    assert read_video_info(out / "interp.mp4")[0] == 1  # --eval-frames 1
    mesh = read_mesh(meshes[0])
    assert mesh.to_trimesh().is_watertight
    assert mesh.colors is not None and mesh.colors.min() >= 0 and mesh.colors.max() <= 1
    metrics = json.loads((out / "metrics.json").read_text())
    splits = metrics.get("splits", metrics)
    gt = read_mesh(next((out / "subject" / "gt").glob("walk_*.npz")))
    constant_color = np.abs(gt.colors - np.median(gt.colors, axis=0)).mean()
    assert constant_color > 0.15
    for split in ("interp", "extrap"):
        methods = splits[split]["methods"]
        ours, naked = methods["ours"], methods["naked_body"]
        assert ours["s2m_mm"] < 6.5 and ours["s2m_mm"] < 0.8 * naked["s2m_mm"]
        assert ours["chamfer_mm"] < 0.8 * naked["chamfer_mm"]
        assert ours["normal"] < 0.2
        assert methods["rigged_scan"]["s2m_mm"] < 0.5 * naked["s2m_mm"]
        color = splits[split]["color"]
        assert color["ours"] < 0.1 and color["ours"] < 0.5 * constant_color
        assert color["nearest_scan"] < 0.05
        assert color["field_at_gt"] < 0.1
    report = (out / "report.md").read_text()
    assert "| ours |" in report and "Wall time per step" in report
    assert "nearest training-scan point" in report
    # without a GT canonical mesh (fitted bodies, simulated cloth) the colours are compared
    # through the avatar's own surface: the same "ours", a baseline near the exact one's
    import shutil

    from scanimate.animate.avatar import Avatar
    from scanimate.eval.color import color_errors, format_color_table

    bare = tmp_path / "bare"
    shutil.copytree(out / "subject", bare)
    (bare / "gt" / "canonical.ply").unlink()
    (bare / "gt" / "rest.ply").unlink()
    avatar = Avatar(out / "run")
    exact = color_errors(avatar, out / "subject", "interp", resolution=32, max_frames=1)
    near = color_errors(avatar, bare, "interp", resolution=32, max_frames=1)
    assert exact["correspondence"] == "gt_canonical" and near["correspondence"] == "avatar"
    assert "field_at_gt" not in near and near["ours"] == pytest.approx(exact["ours"])
    assert abs(near["nearest_scan"] - exact["nearest_scan"]) < 0.03
    table = format_color_table({"interp": {"color": near}})
    assert "looked up at the avatar's surface" in table and "true surface" not in table
    assert f"{splits['interp']['methods']['ours']['s2m_mm']:.2f}" in report
    # the same run animated to GLB: one file per frame and the whole motion as one file
    glb_dir = tmp_path / "glb"
    code = main(["animate", str(out / "run"), "--motion", "cmu_01_01", "--frames", "0:240",
                 "--stride", "120", "--res", "32", "--format", "glb", "--sequence",
                 str(tmp_path / "motion.glb"), "--out", str(glb_dir), "--quiet"])
    assert code == 0
    import trimesh

    frames = sorted(glb_dir.glob("frame_*.glb"))
    assert len(frames) == 2
    assert len(trimesh.load(frames[0], force="mesh").vertices) > 0
    # one topology for both frames is written as morph targets (one mesh), else one node each
    printed = capsys.readouterr().out
    assert "(2 frames, " in printed
    morph = "2 frames, morph animation" in printed
    assert len(trimesh.load(tmp_path / "motion.glb").geometry) == (1 if morph else 2)
    # frames made two at a time (their grids evaluated together) are the frames made alone
    for batch in ("1", "2"):
        assert main(["animate", str(out / "run"), "--motion", "cmu_01_01", "--frames", "0:240",
                     "--stride", "80", "--res", "32", "--batch", batch, "--out",
                     str(tmp_path / f"batch{batch}"), "--quiet"]) == 0
    alone = sorted((tmp_path / "batch1").glob("frame_*.ply"))
    paired = sorted((tmp_path / "batch2").glob("frame_*.ply"))
    assert [p.name for p in alone] == [p.name for p in paired] and len(alone) == 3
    for a, b in zip(alone, paired, strict=True):
        ma, mb = read_mesh(a), read_mesh(b)
        assert np.array_equal(ma.faces, mb.faces)
        assert np.abs(ma.vertices - mb.vertices).max() < 1e-5
    # the rigged avatar: a skinned GLB with the SMPL skeleton, g^c weights and an animation
    from scanimate.body import PARENTS
    from scanimate.export.gltf import read_rigged_glb

    glb = tmp_path / "avatar.glb"
    assert main(["export", str(out / "run"), "--out", str(glb), "--res", "32", "--motion",
                 "cmu_01_01", "--frames", "0:240", "--stride", "60"]) == 0
    rig = read_rigged_glb(glb)
    assert len(rig.joint_names) == 24 and list(rig.parents) == list(PARENTS)
    assert np.allclose(rig.weights.sum(1), 1.0, atol=1e-5)
    assert len(rig.vertices) > 100 and rig.times is not None and len(rig.times) == 4
    assert main(["export", str(out / "run"), "--out", str(tmp_path / "avatar.obj")]) == 2


def test_demo_evaluate_step(tiny_subject, tmp_path_factory):
    """The demo's evaluate step with per-method poses: metrics.json with both tables,
    poses.json with the refinement's seconds and ours's refined poses against the truth
    before and after, and the report's sentences on them."""
    import shutil

    from scanimate.demo import _evaluate, _poses_summary
    from tests.view.tiny import tiny_run

    run = tiny_run(tiny_subject, tmp_path_factory.getbasetemp())
    root = tmp_path_factory.mktemp("demo_eval")
    fitted = root / "fitted"  # the true fits, as if `scanimate fit` had found them exactly
    shutil.copytree(tiny_subject, fitted)
    meta = json.loads((fitted / "subject.json").read_text())
    meta["fit"] = {"world": {"scale": 1.0, "rotation": np.eye(3).tolist()}}
    (fitted / "subject.json").write_text(json.dumps(meta))
    out = root / "demo"
    out.mkdir()
    _evaluate(["eval", str(run), "--data", str(fitted), "--split", "both", "--poses", "both",
               "--json", str(out / "metrics.json"), "--frames", "1", "--res", "32",
               "--points", "1000", "--no-baselines", "--refit-setting", "iterations=20"],
              tiny_subject, fitted, out)
    metrics = json.loads((out / "metrics.json").read_text())["splits"]
    assert all(res["poses"] == "per_method" and "shared_poses" in res
               for res in metrics.values())
    info = json.loads((out / "poses.json").read_text())
    split = json.loads((tiny_subject / "subject.json").read_text())["split"]
    assert info["ids"] == [min(split["interp"]), min(split["extrap"])]  # the first by name
    assert info["mpjpe_mm"][0] < 1e-3 and np.isfinite(info["mpjpe_mm"][1])
    assert set(info["seconds_per_frame"]) == {"ours"} and len(info["scan_to_avatar_mm"]) == 2
    text = _poses_summary(out)
    assert "2 scored frames' poses refined against their scans" in text
    assert "MPJPE 0.0 ->" in text
    (out / "poses.json").unlink()
    assert "shared poses" in _poses_summary(out)
