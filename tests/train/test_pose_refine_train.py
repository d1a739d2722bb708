"""A tiny subject trained from perturbed fits: the refined training poses end nearer the
truth than the perturbed fits they started from, and the run keeps them."""

import json
import shutil

import numpy as np
import pytest

from scanimate.cli import main
from scanimate.models.trained_run import TrainedRun

pytestmark = pytest.mark.filterwarnings("ignore")


def _joint_error(pose: np.ndarray, truth: np.ndarray) -> float:
    """Mean absolute axis-angle difference of the non-root joints (radians)."""
    return float(np.abs(pose[3:] - truth[3:]).mean())


@pytest.fixture(scope="module")
def perturbed_run(body_subject, tmp_path_factory):
    root = tmp_path_factory.mktemp("pose_refine")
    subject = root / "subject"
    shutil.copytree(body_subject, subject)
    rng = np.random.default_rng(3)
    truth = {}
    for path in sorted((subject / "frames").glob("*.npz")):
        data = dict(np.load(path))
        truth[path.stem] = (data["pose"].copy(), data["transl"].copy())
        data["pose"] = data["pose"] + np.concatenate([rng.normal(0, 0.02, 3),
                                                      rng.normal(0, 0.08, 69)])
        data["transl"] = data["transl"] + rng.normal(0, 0.01, 3)
        np.savez(path, **data)
    run_dir = root / "run"
    code = main(["train", str(subject), "--out", str(run_dir), "--quiet",
                 "--stages", "skinning,geometry", "poses.enabled=always", "poses.method=gradient",
                 "skinning.pretrain.epochs=2", "skinning.joint.epochs=2",
                 "geometry.iterations=150", "geometry.refined_iterations=null"])
    assert code == 0
    return TrainedRun.open(run_dir), truth


def test_refined_poses_are_nearer_the_truth_than_the_perturbed_fits(perturbed_run):
    run, truth = perturbed_run
    poses = run.refined_poses()
    assert poses is not None and sorted(poses.ids) == sorted(truth)
    before = np.mean([_joint_error(poses.fit_pose[i], truth[f][0])
                      for i, f in enumerate(poses.ids)])
    after = np.mean([_joint_error(poses.pose[i], truth[f][0]) for i, f in enumerate(poses.ids)])
    t_before = np.mean([np.linalg.norm(poses.fit_transl[i] - truth[f][1])
                        for i, f in enumerate(poses.ids)])
    t_after = np.mean([np.linalg.norm(poses.transl[i] - truth[f][1])
                       for i, f in enumerate(poses.ids)])
    assert after < before, (after, before)
    assert t_after < t_before, (t_after, t_before)


@pytest.fixture(scope="module")
def refit_run(perturbed_run, tmp_path_factory):
    """The perturbed subject's geometry stage trained again with ``poses.method=refit`` (one
    short round at half the stage), on the skinning stage of :func:`perturbed_run`."""
    run, _ = perturbed_run
    root = tmp_path_factory.mktemp("pose_refit") / "run"
    (root / "checkpoints").mkdir(parents=True)
    shutil.copy(run.checkpoint_path("skinning"), root / "checkpoints")
    shutil.copy(run.canonical_space_path, root)
    shutil.copytree(run.canonical_dir, root / run.canonical_dir.name)
    code = main(["train", run.cfg.subject, "--out", str(root), "--quiet", "--resume",
                 "--stages", "geometry", "poses.enabled=always", "poses.method=refit",
                 "poses.refit_at=[0.5]", "poses.refit_iterations=40",
                 "poses.refit_resolution=32", "poses.refit_points=1000",
                 "skinning.pretrain.epochs=2", "skinning.joint.epochs=2",
                 "geometry.iterations=60", "geometry.refined_iterations=80"])
    assert code == 0
    return TrainedRun.open(root)


def test_refit_method_runs_its_round_and_keeps_the_poses_it_found(refit_run):
    """The round runs at its share of the stage, lowers the scans' distance to the avatar's
    posed surface, and the run keeps the poses it found (the frames sampled with them)."""
    poses = refit_run.refined_poses()
    assert poses is not None and len(poses.ids) == 6
    assert poses.rotation_change_degrees().max() > 0.1  # the round moved them
    summary = json.loads(refit_run.summary_path("geometry").read_text())["poses"]
    assert summary["method"] == "refit"
    (round_,) = summary["refit_rounds"]
    # at half of the refined run's 80 steps (geometry.refined_iterations), not of 60
    assert round_["iteration"] == 40 and round_["frames"] == 6
    assert round_["after_mm"] < round_["before_mm"]


def test_the_run_reports_each_training_frames_move_from_its_fit(refit_run):
    """``poses_report.json`` has every training frame with how far training moved it (the same
    figures as ``poses.npz``), the round's per-frame distances (whose mean is the round's
    figure), and the page and its picture are written beside it."""
    poses = refit_run.refined_poses()
    report = json.loads(refit_run.pose_report_path.read_text())
    assert sorted(f["id"] for f in report["frames"]) == sorted(poses.ids)
    moved = dict(zip(poses.ids, poses.rotation_change_degrees(), strict=True))
    for frame in report["frames"]:
        assert frame["max_joint_change_deg"] == pytest.approx(moved[frame["id"]], abs=0.01)
    changes = [f["max_joint_change_deg"] for f in report["frames"]]
    assert changes == sorted(changes, reverse=True)
    (round_,) = report["rounds"]
    before = [f["scan_to_avatar_mm"][0][0] for f in report["frames"]]
    after = [f["scan_to_avatar_mm"][0][1] for f in report["frames"]]
    assert np.mean(before) == pytest.approx(round_["before_mm"], abs=0.01)
    assert np.mean(after) == pytest.approx(round_["after_mm"], abs=0.01)
    page = refit_run.pose_report_html_path.read_text()
    assert "poses_overlay.png" in page and poses.ids[0] in page
    assert (refit_run.root / "poses_overlay.png").stat().st_size > 1000
