"""A tiny subject trained from perturbed fits: the refined training poses end nearer the
truth than the perturbed fits they started from, and the run keeps them."""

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
                 "--stages", "skinning,geometry", "poses.enabled=always",
                 "skinning.pretrain.epochs=2", "skinning.joint.epochs=2",
                 "geometry.iterations=150"])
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
