"""The training-pose report's figures from known poses."""

import numpy as np

from scanimate.models.frame_poses import FramePoses
from scanimate.train.pose_report import report_dict, report_html


def _poses() -> FramePoses:
    fit = np.zeros((3, 72))
    pose = fit.copy()
    pose[1, 3 * 18 + 2] = np.radians(30.0)  # frame b: joint 18 turned 30 degrees
    pose[2, 0] = np.radians(5.0)  # frame c: the root turned 5 degrees
    transl = np.zeros((3, 3))
    transl[2] = [0.0, 0.004, 0.003]  # frame c moved 5 mm
    return FramePoses(["s_0000", "s_0001", "s_0002"], pose, transl, fit, np.zeros((3, 3)))


def test_each_frame_has_its_largest_joint_change_and_translation_most_moved_first():
    distances = [np.array([[3.0, 2.0], [4.0, np.nan], [2.5, 2.25]])]
    rounds = [{"iteration": 10, "frames": 3, "kept": 2, "before_mm": 3.2, "after_mm": 2.1,
               "seconds": 1.0}]
    report = report_dict(_poses(), "refit", rounds, distances)
    ids = [f["id"] for f in report["frames"]]
    assert ids == ["s_0001", "s_0002", "s_0000"]
    b, c, a = report["frames"]
    assert b["max_joint_change_deg"] == 30.0 and b["joint"] == "left_elbow"
    assert c["root_change_deg"] == 5.0 and c["transl_change_mm"] == 5.0
    assert a["max_joint_change_deg"] == 0.0 and a["transl_change_mm"] == 0.0
    assert b["scan_to_avatar_mm"] == [[4.0, None]]  # a frame the round did not refine
    assert c["scan_to_avatar_mm"] == [[2.5, 2.25]]
    assert report["summary"]["joint_change_deg_mean"]["left_elbow"] == 10.0
    page = report_html(report)
    assert "round 1 at step 10" in page and "s_0001" in page


def test_a_run_without_rounds_reports_the_changes_alone():
    report = report_dict(_poses(), "gradient", [], [])
    assert all(f["scan_to_avatar_mm"] == [] for f in report["frames"])
    assert "none (the gradient method" in report_html(report)
    resumed = report_dict(_poses(), "refit", [], [])
    assert "none recorded" in report_html(resumed)


def test_a_refined_skeleton_reports_how_far_each_rest_joint_moved():
    """Against the rest joints computed from the two shapes by hand; none without a skeleton."""
    from scanimate.body import load_body_model
    from scanimate.train.pose_report import skeleton_change

    body = load_body_model("anny24-small")
    base = _poses()
    assert skeleton_change(base, body) is None
    fit_betas = np.zeros(body.num_betas)
    betas = fit_betas.copy()
    betas[0] = body.betas_std[0]
    poses = FramePoses(base.ids, base.pose, base.transl, base.fit_pose, base.fit_transl, betas,
                       fit_betas)
    change = skeleton_change(poses, body)
    moved = 1000 * np.linalg.norm(body.shape(betas)[1][0].numpy()
                                  - body.shape(fit_betas)[1][0].numpy(), axis=-1)
    assert moved.mean() > 1
    assert change["rest_joint_change_mm_mean"] == round(float(moved.mean()), 2)
    assert change["rest_joint_change_mm"]["left_knee"] == round(float(moved[4]), 2)
    report = report_dict(poses, "refit", [], [], change)
    assert report["skeleton"] == change
    assert "refined the skeleton" in report_html(report)
    assert "skeleton" not in report_dict(base, "refit", [], [])
