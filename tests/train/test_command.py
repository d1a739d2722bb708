"""The train command's one line per finished stage."""

from types import SimpleNamespace

from scanimate.train.command import stage_report


def test_a_geometry_stage_that_refined_its_poses_points_at_their_report(tmp_path):
    run = SimpleNamespace(canonical_dir=tmp_path / "canonical",
                          pose_report_html_path=tmp_path / "poses_report.html")
    summary = {"seconds": 12.0, "losses": {"total": 0.1, "lr": 0.001},
               "poses": {"frames": 6, "max_joint_change_deg_mean": 3.25,
                         "transl_change_mm_mean": 1.5}}
    line = stage_report("geometry", summary, run)
    assert "6 training poses refined" in line and "3.2 deg" in line
    assert str(tmp_path / "poses_report.html") in line
    assert "lr" not in line
    del summary["poses"]
    assert "poses_report" not in stage_report("geometry", summary, run)
