"""A run whose surface sees the recent motion (``geometry.motion_lags``,
docs/method.md#recent-motion) trains every stage, and every later command poses it with the
motion of the frame or of the clip: eval and refit with the subject's fits before each frame,
animate and the viewer with the clip's own frames."""

import contextlib
import io
import json
import shutil

import numpy as np
import pytest

from scanimate.cli import main
from tests.train.test_colourless import TINY

LAGS = "geometry.motion_lags=[0.034,0.067]"
# the body subject's frames are random poses 1/30 s apart, far faster than a body turns:
# by default the run would find them no sequence and see the pose alone
NO_BREAKS = "geometry.motion_break_speed=1e9"


@pytest.fixture(scope="module")
def moving_subject(body_subject, tmp_path_factory):
    """The session's body subject (30 fps, one sequence), its last two frames held out."""
    subject = tmp_path_factory.mktemp("motion") / "subject"
    shutil.copytree(body_subject, subject)
    meta = json.loads((subject / "subject.json").read_text())
    ids = meta["split"]["train"]
    meta["split"] = {"train": ids[:4], "interp": ids[4:5], "extrap": ids[5:]}
    (subject / "subject.json").write_text(json.dumps(meta))
    return subject


@pytest.fixture(scope="module")
def moving_run(moving_subject, tmp_path_factory):
    run = tmp_path_factory.mktemp("motion_run") / "run"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["train", str(moving_subject), "--out", str(run), LAGS, NO_BREAKS,
                     "texture.iterations=10", "texture.widths=[16,16,16,16]",
                     "texture.skip_layer=2", *TINY])
    assert code == 0, out.getvalue()
    return run


def test_the_run_sees_each_frames_motion_from_the_fits_before_it(moving_subject, moving_run):
    import torch

    from scanimate.animate.avatar import Avatar
    from scanimate.data.dataset import SubjectDataset
    from scanimate.nets.motion_encoding import motion_features

    assert (moving_run / "checkpoints" / "texture.pt").is_file()
    avatar = Avatar(moving_run)
    assert avatar.motion_lags == (0.034, 0.067)
    frames = {f.id: f for f in SubjectDataset(moving_subject)}
    frame = frames["seq_0004"]
    motion = avatar.frame_motion(frame)
    # by hand, the first lag: at 30 fps frame 3 lies 1/30 s before frame 4, so 0.034 s back
    # is 2 % of the way on from frame 3 towards frame 2, slerped per joint
    from scipy.spatial.transform import Rotation, Slerp

    alpha = (0.034 - 1 / 30) * 30
    joints = []
    for j in range(24):
        rots = Rotation.from_rotvec([frames["seq_0003"].pose[3 * j:3 * j + 3],
                                     frames["seq_0002"].pose[3 * j:3 * j + 3]])
        joints.append(Slerp([0, 1], rots)([alpha]).as_rotvec()[0])
    past = np.concatenate(joints)
    past_t = (1 - alpha) * frames["seq_0003"].transl + alpha * frames["seq_0002"].transl
    expected = motion_features(torch.as_tensor(frame.pose[None], dtype=torch.float32),
                               torch.as_tensor(frame.transl[None], dtype=torch.float32),
                               torch.as_tensor(past[None, None], dtype=torch.float32),
                               torch.as_tensor(past_t[None, None], dtype=torch.float32))
    assert motion.shape == (2, 99) and np.abs(motion).max() > 0.01
    np.testing.assert_allclose(motion[0], expected[0, 0].numpy(), atol=2e-4)
    # the trained surface depends on it
    still = avatar.pose_mesh(frame.pose, frame.transl, resolution=24)
    moving = avatar.pose_mesh(frame.pose, frame.transl, resolution=24, motion=motion)
    assert len(moving.faces) > 0
    assert still.vertices.shape != moving.vertices.shape or not np.array_equal(
        still.vertices, moving.vertices)


def test_eval_refit_animate_and_view_work_on_a_run_that_sees_the_motion(moving_run,
                                                                        moving_subject,
                                                                        tmp_path):
    metrics = tmp_path / "metrics.json"
    assert main(["eval", str(moving_run), "--frames", "1", "--res", "24", "--points", "1000",
                 "--no-baselines", "--poses", "both", "--refit-setting", "iterations=3",
                 "--refit-setting", "avatar_points=300", "--refit-setting", "resolution=24",
                 "--json", str(metrics)]) == 0
    figures = json.loads(metrics.read_text())["splits"]
    for split in figures.values():
        assert np.isfinite(split["methods"]["ours"]["s2m_mm"])
    anim = tmp_path / "anim"
    assert main(["animate", str(moving_run), "--motion", "cmu_01_01", "--frames", "0:2",
                 "--res", "24", "--out", str(anim), "--quiet"]) == 0
    assert len(list(anim.glob("*.ply"))) == 2
    from scanimate.animate.avatar import Avatar
    from scanimate.export.animation import RigAnimation
    from scanimate.view.build import posed_surface

    avatar = Avatar(moving_run)
    poses = np.zeros((4, 72))
    poses[:, 3 * 4] = [0.0, 0.3, 0.6, 0.9]  # a knee bending at 10 fps
    clip = RigAnimation("bend", poses, np.zeros((4, 3)), 10.0)
    meshes, shown = posed_surface(avatar, clip, 2, 24)
    assert len(meshes) == 2 and shown.fps == 5.0
    direct = avatar.pose_mesh(poses[2], np.zeros(3), resolution=24,
                              motion=avatar.sequence_motions(poses, np.zeros((4, 3)), 10.0)[2])
    np.testing.assert_array_equal(meshes[1][0], direct.vertices)  # posed with its motion
    refit = tmp_path / "refit"
    assert main(["refit", str(moving_run), "--out", str(refit), "--split", "interp",
                 "--quiet", "iterations=3", "avatar_points=300", "resolution=24"]) == 0
    assert (refit / "subject.json").is_file()
