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


def _geometry_again(run: TrainedRun, root, overrides: list[str]) -> TrainedRun:
    """The perturbed subject's geometry stage trained again with ``poses.method=refit`` (one
    short round at half the stage) and ``overrides``, on the skinning stage of ``run``."""
    (root / "checkpoints").mkdir(parents=True)
    shutil.copy(run.checkpoint_path("skinning"), root / "checkpoints")
    shutil.copy(run.canonical_space_path, root)
    shutil.copytree(run.canonical_dir, root / run.canonical_dir.name)
    code = main(["train", run.cfg.subject, "--out", str(root), "--quiet", "--resume",
                 "--stages", "geometry", "poses.enabled=always", "poses.method=refit",
                 "poses.refit_at=[0.5]", "poses.refit_resolution=32", "poses.refit_points=1000",
                 "skinning.pretrain.epochs=2", "skinning.joint.epochs=2",
                 "geometry.iterations=60", "geometry.refined_iterations=80", *overrides])
    assert code == 0
    return TrainedRun.open(root)


@pytest.fixture(scope="module")
def refit_run(perturbed_run, tmp_path_factory):
    """:func:`_geometry_again` of :func:`perturbed_run` with 40 steps per frame in the round."""
    return _geometry_again(perturbed_run[0], tmp_path_factory.mktemp("pose_refit") / "run",
                           ["poses.refit_iterations=40"])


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


@pytest.fixture(scope="module")
def skeleton_run(perturbed_run, tmp_path_factory):
    """:func:`_geometry_again` with the skeleton fitted in its round (``poses.skeleton``)."""
    return _geometry_again(perturbed_run[0], tmp_path_factory.mktemp("pose_skeleton") / "run",
                           ["poses.refit_iterations=20", "poses.skeleton=true",
                            "poses.skeleton_frames=4", "poses.skeleton_iterations=15",
                            "poses.skeleton_points=500"])


def test_a_run_that_fits_its_skeleton_keeps_it_and_its_avatar_is_skinned_with_it(skeleton_run):
    """The round's skeleton fit is recorded; the shape it found is saved beside the poses, and
    the run's rest joints (what the avatar, export and eval skin with) are that shape's, not the
    subject's; the canonical body stays the subject's."""
    import torch

    from scanimate.animate.avatar import Avatar

    poses = skeleton_run.refined_poses()
    assert poses.betas is not None and poses.fit_betas is not None
    summary = json.loads(skeleton_run.summary_path("geometry").read_text())["poses"]
    (fit,) = summary["skeleton_rounds"]
    assert fit["frames"] == 4 and fit["energy_after"] <= fit["energy_before"]
    subject = skeleton_run.subject(all_frames=False)
    assert np.allclose(poses.fit_betas[:len(subject.betas)], subject.betas)
    joints = skeleton_run.rest_joints(subject)
    expected = subject.body.shape(poses.betas)[1][0]
    assert torch.allclose(joints, expected.float(), atol=1e-6)
    moved = 1000 * (joints - subject.rest_joints()).norm(dim=-1).mean().item()
    assert moved == pytest.approx(summary["rest_joints_moved_mm"], abs=1e-3)
    if fit["kept"]:
        assert moved > 0
    avatar = Avatar(skeleton_run)
    assert torch.allclose(avatar.rest_joints, joints)
    assert torch.allclose(avatar.subject.canonical_body(avatar.space.pose),
                          subject.canonical_body(avatar.space.pose))


def test_a_run_without_the_skeleton_skins_with_the_subjects_joints(refit_run):
    import torch

    assert refit_run.refined_poses().betas is None
    subject = refit_run.subject(all_frames=False)
    assert torch.equal(refit_run.rest_joints(subject), subject.rest_joints())


@pytest.fixture(scope="module")
def prior_run(perturbed_run, tmp_path_factory):
    """:func:`_geometry_again` with the body prior turned to meet the canonical scans."""
    return _geometry_again(perturbed_run[0], tmp_path_factory.mktemp("prior_ends") / "run",
                           ["poses.refit_iterations=10", "geometry.prior=body",
                            "geometry.prior_ends=always", "geometry.prior_end_iterations=40"])


def test_a_run_that_turns_its_prior_body_saves_the_pose_and_loads_its_surface_on_it(prior_run):
    """The fit of the prior's end segments is recorded; the surface's prior, as the stage
    trained it and as the run loads it back, is the body in the saved pose, whose segments lie
    nearer the canonical scans; the canonical space keeps its own pose."""
    import torch

    summary = json.loads(prior_run.summary_path("geometry").read_text())["prior_ends"]
    assert len(summary["turn_deg"]) == 10
    ckpt = prior_run.checkpoint("geometry")
    saved = np.asarray(ckpt["prior_pose"])
    subject = prior_run.subject(all_frames=False)
    space = prior_run.canonical_space(subject)
    geometry = prior_run.load_geometry(subject, space)
    prior = torch.as_tensor(geometry.body_distance.vertices, dtype=torch.float32)
    assert torch.allclose(prior, subject.canonical_body(saved), atol=1e-5)
    if summary["kept"]:
        assert summary["median_after_mm"] < summary["median_before_mm"]
        assert max(summary["turn_deg"].values()) > 0.1
        assert not np.allclose(saved, space.pose)
        assert not torch.allclose(prior, subject.canonical_body(space.pose), atol=1e-4)


def test_a_run_that_does_not_turn_its_prior_body_saves_no_pose(refit_run):
    assert "prior_pose" not in refit_run.checkpoint("geometry")
    assert "prior_ends" not in json.loads(refit_run.summary_path("geometry").read_text())
