"""The canonical pose chosen for cloth that hangs between the legs (skirts, dresses)."""

import json

import numpy as np
import pytest
import torch
import trimesh

from scanimate.body import load_body_model
from scanimate.body.skeleton import JOINT_INDEX, vitruvian_pose
from scanimate.config import RunConfig
from scanimate.data.meshio import Mesh, write_mesh
from scanimate.data.subject import Subject
from scanimate.errors import InputError
from scanimate.models.canonical import (
    CanonicalSpace,
    bridged_fraction,
    legs_bridged,
    thigh_masks,
)
from scanimate.models.trained_run import TrainedRun
from scanimate.train.run import geometry_schedule


def _ring_points(centre_x, radius, heights, n=48):
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.concatenate([np.stack([centre_x + radius * np.cos(phi), np.full(n, y),
                                     radius * np.sin(phi)], 1) for y in heights])


def test_cloth_around_each_leg_does_not_bridge_but_a_skirt_does():
    heights = np.linspace(-0.5, -0.1, 9)
    legs = np.concatenate([_ring_points(-0.1, 0.06, heights), _ring_points(0.1, 0.06, heights)])
    left = np.arange(len(legs)) < len(legs) // 2
    trousers = np.concatenate([_ring_points(-0.1, 0.075, heights),
                               _ring_points(0.1, 0.075, heights)])
    skirt = _ring_points(0.0, 0.22, heights, n=96)
    assert bridged_fraction(trousers, legs, left, ~left) == 0.0
    share = bridged_fraction(np.concatenate([legs + 0.001, skirt]), legs, left, ~left)
    # the skirt's front and back panels span the gap between the legs: over the default
    # threshold, though most points (the legs, the skirt's sides) do not count
    assert RunConfig().canonical.bridged_threshold < share < 0.5
    # nothing near the legs: nothing to judge
    far = skirt + np.array([0.0, 2.0, 0.0])
    assert bridged_fraction(far, legs + np.array([5.0, 0, 0]), left, ~left) == 0.0


def test_thigh_masks_split_the_body_into_two_legs():
    body = load_body_model("anny24-small")
    left, right = thigh_masks(body.weights)
    assert left.any() and right.any() and not (left & right).any()
    rest = body.shape(None)[0][0].numpy()
    # the model's left leg is on +x, its right on -x
    assert rest[left, 0].mean() > 0.05 > -0.05 > rest[right, 0].mean()
    assert rest[left, 1].mean() < body.shape(None)[1][0, JOINT_INDEX["pelvis"], 1].item()


def _subject(root, skirt: bool, num_frames=3):
    """Scans of the small body (pushed out by 1 cm), standing, with a tube around both legs
    from the hips to the knees when ``skirt``."""
    body = load_body_model("anny24-small")
    (root / "frames").mkdir(parents=True)
    ids = []
    for i in range(num_frames):
        pose = np.zeros(72)
        pose[3 * JOINT_INDEX["left_shoulder"] + 2] = -0.2 * i
        out = body.forward(torch.as_tensor(pose, dtype=torch.float32)[None])
        verts = out.vertices[0].double().numpy()
        mesh = trimesh.Trimesh(verts, body.faces, process=False)
        verts = verts + 0.01 * mesh.vertex_normals
        faces = body.faces
        if skirt:
            joints = out.joints[0].numpy()
            top = joints[JOINT_INDEX["pelvis"], 1]
            knee = joints[JOINT_INDEX["left_knee"], 1]
            tube = trimesh.creation.cylinder(radius=0.2, height=top - knee, sections=64)
            tube.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
            tube = tube.subdivide().subdivide()
            tube.apply_translation([joints[0, 0], (top + knee) / 2, joints[0, 2]])
            faces = np.concatenate([faces, tube.faces + len(verts)])
            verts = np.concatenate([verts, tube.vertices])
        fid = f"seq_{i:04d}"
        ids.append(fid)
        write_mesh(root / "frames" / f"{fid}.ply", Mesh(verts, faces))
        np.savez(root / "frames" / f"{fid}.npz", pose=pose, transl=np.zeros(3),
                 betas=np.zeros(10))
    meta = {"name": "s", "body_model": "anny24-small", "betas": [0.0] * 10, "units": "m",
            "split": {"train": ids, "interp": [], "extrap": []}}
    (root / "subject.json").write_text(json.dumps(meta))
    return root


@pytest.mark.parametrize("skirt", [False, True])
def test_the_run_picks_straight_legs_for_a_skirt_only(tmp_path, skirt):
    root = _subject(tmp_path / "subject", skirt)
    subject = Subject.load(root)
    bridged, shares = legs_bridged(subject.frames, subject.body, subject.betas,
                                   RunConfig().canonical.bridged_threshold)
    assert bridged is skirt and len(shares) == 3
    cfg = RunConfig()
    cfg.canonical.bridged_hip_degrees = 0.0
    space = TrainedRun(tmp_path / "run", cfg, root).canonical_space(subject)
    want = vitruvian_pose(0.0 if skirt else cfg.canonical.hip_degrees)
    np.testing.assert_allclose(space.pose, want)
    # the box is the one of the body in the pose chosen
    body = subject.canonical_body(want).numpy()
    assert np.all(space.box[0] < body.min(0)) and np.all(space.box[1] > body.max(0))
    # the choice is saved with the space, and gives a skirt its longer geometry schedule
    assert space.bridged is skirt
    space.save(tmp_path / "space.json")
    assert CanonicalSpace.load(tmp_path / "space.json").bridged is skirt
    cfg.geometry.bridged_iterations = 3 * cfg.geometry.iterations
    steps = geometry_schedule(cfg.geometry, space).iterations
    assert steps == (3 if skirt else 1) * cfg.geometry.iterations
    # refined training poses: at least refined_iterations (a skirt keeps its longer schedule)
    cfg.geometry.refined_iterations = 2 * cfg.geometry.iterations
    steps = geometry_schedule(cfg.geometry, space, refined=True).iterations
    assert steps == (3 if skirt else 2) * cfg.geometry.iterations
    assert geometry_schedule(cfg.geometry, space).iterations == \
        (3 if skirt else 1) * cfg.geometry.iterations
    # and, with bridged_pose_encoding, its surface is built (for training and inference
    # alike) with that encoding
    from scanimate.nets.pose_encoding import GlobalPoseEncoding, LocalPoseEncoding

    cfg.geometry.bridged_pose_encoding = "global"
    run = TrainedRun(tmp_path / "run", cfg, root)
    assert run.geometry_config(space).pose_encoding == ("global" if skirt else "local")
    built = run.build_geometry(subject, space).pose_encoding
    assert isinstance(built, GlobalPoseEncoding if skirt else LocalPoseEncoding)
    # the near-surface term's weight likewise, and the training schedule reads it
    cfg.geometry.bridged_near_surface = 0.5
    assert run.geometry_config(space).near_surface == (0.5 if skirt else 0.0)
    cfg.geometry.bridged_gap_share = 0.25  # and the share drawn between the legs
    assert run.geometry_config(space).gap_share == (0.25 if skirt else 0.0)
    # the log names what a skirt gets
    assert run.bridged_settings() == ("global pose encoding, near-surface distances at "
                                      "weight 0.5, 0.25 of E_LS's points between the legs, "
                                      "30000 geometry steps")
    # and the recent motion: the surface built sees it
    cfg.geometry.bridged_motion_lags = [0.2, 0.4]
    assert run.geometry_config(space).motion_lags == ((0.2, 0.4) if skirt else ())
    assert run.build_geometry(subject, space).motion_lags == ((0.2, 0.4) if skirt else ())
    # likewise the skinning nets with bridged_prior_field, the legs field at its own margin
    cfg.skinning.net.forward_prior = "body"
    cfg.skinning.net.bridged_prior_field = "legs"
    net = run.skinning_config(space)
    assert net.prior_field == ("legs" if skirt else "nearest")
    assert net.prior_diffusion_margin == (cfg.skinning.net.prior_legs_margin if skirt
                                          else cfg.skinning.net.prior_diffusion_margin)
    model = run.build_skinning(subject, space, 3)
    assert model.prior_field == net.prior_field and model.prior_margin == pytest.approx(
        net.prior_diffusion_margin)
    # the paper's setting never changes the pose
    cfg.canonical.bridged_hip_degrees = None
    space = TrainedRun(tmp_path / "run2", cfg, root).canonical_space(subject)
    np.testing.assert_allclose(space.pose, vitruvian_pose(cfg.canonical.hip_degrees))
    assert not space.bridged
    assert geometry_schedule(cfg.geometry, space).iterations == cfg.geometry.iterations


def test_spaces_saved_before_the_choice_was_recorded_read_as_not_bridged(tmp_path):
    path = tmp_path / "space.json"
    path.write_text(json.dumps({"pose": [0.0] * 72, "box": [[-1, -1, -1], [1, 1, 1]]}))
    assert CanonicalSpace.load(path).bridged is False
    path.write_text(json.dumps({"pose": [0.0] * 72, "box": [[-1, -1, -1], [1, 1, 1]],
                                "bridged": "yes"}))
    with pytest.raises(InputError, match="bridged must be true or false"):
        CanonicalSpace.load(path)



def test_shorts_on_the_synthetic_subject_are_not_a_skirt(tiny_subject):
    subject = Subject.load(tiny_subject)
    threshold = RunConfig().canonical.bridged_threshold
    bridged, shares = legs_bridged(subject.frames, subject.body, subject.betas, threshold)
    assert not bridged and max(shares) < threshold / 2


def test_a_tie_among_few_scans_does_not_decide_a_dress(monkeypatch):
    """A long dress's shares straddle the threshold from frame to frame: judged on 8 scans,
    4 over and 4 under is no majority, and the dress was trained with spread legs. The run
    judges on 24 (``canonical.bridged_frames``), where the dress's majority shows."""
    from types import SimpleNamespace

    from scanimate.body import load_body_model
    from scanimate.models import canonical

    body = load_body_model("anny24-small")
    under = {0, 7, 14, 21}  # four of the eight frames an 8-scan sample reads
    frames = [SimpleNamespace(pose=np.zeros(72), transl=np.zeros(3), scan=SimpleNamespace(
        vertices=np.full((6, 3), 0.0 if i in under else 0.1))) for i in range(51)]
    monkeypatch.setattr(canonical, "bridged_fraction", lambda points, *a, **k: float(points[0, 0]))
    few, shares = legs_bridged(frames, body, np.zeros(10), 0.05, max_frames=8)
    assert not few and sorted(shares) == [0.0] * 4 + [0.1] * 4
    many, shares = legs_bridged(frames, body, np.zeros(10), 0.05)
    assert many and len(shares) == RunConfig().canonical.bridged_frames == 24


def test_a_run_learns_the_recent_motion_only_from_scans_that_are_a_sequence(tmp_path, caplog):
    """The three frames, 1/30 s apart, raise one shoulder smoothly: a sequence. Once their
    fits are separate random poses (a booth's scans named as a sequence), the run sees the
    pose alone."""
    import logging

    root = _subject(tmp_path / "subject", skirt=False)
    subject = Subject.load(root)
    cfg = RunConfig()
    run = TrainedRun(tmp_path / "run", cfg, root)
    assert run.canonical_space(subject).motion is None  # no lags: nothing asked
    cfg.geometry.motion_lags = [0.04]
    space = run.canonical_space(subject)
    assert space.motion is True and tuple(run.geometry_config(space).motion_lags) == (0.04,)
    rng = np.random.default_rng(0)
    for frame in subject.frames:
        pose = np.zeros(72)
        pose[3:] = rng.normal(0, 0.3, 69)
        np.savez(root / "frames" / f"{frame.id}.npz", pose=pose, transl=np.zeros(3),
                 betas=np.zeros(10))
    with caplog.at_level(logging.INFO, logger="scanimate.models.trained_run"):
        space = run.canonical_space(subject)
    assert space.motion is False
    assert "recent motion off: 0 of 3 training frames" in caplog.text
    assert run.geometry_config(space).motion_lags == ()
    assert run.build_geometry(subject, space).motion_lags == ()
    # the finding is saved with the space, so every later command builds the same surface
    space.save(tmp_path / "space.json")
    assert CanonicalSpace.load(tmp_path / "space.json").motion is False
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"pose": [0.0] * 72, "box": [[-1, -1, -1], [1, 1, 1]],
                                "motion": 1}))
    with pytest.raises(InputError, match="motion must be true, false or null"):
        CanonicalSpace.load(path)


def test_a_skirts_log_line_says_when_its_scans_are_no_sequence(tmp_path, caplog):
    import logging

    root = _subject(tmp_path / "subject", skirt=True)
    subject = Subject.load(root)
    cfg = RunConfig()
    cfg.canonical.bridged_hip_degrees = 0.0
    cfg.geometry.bridged_motion_lags = [0.04]
    with caplog.at_level(logging.INFO, logger="scanimate.models.trained_run"):
        assert TrainedRun(tmp_path / "run", cfg, root).canonical_space(subject).motion is True
    assert "recent motion over 0.04 s" in caplog.text and "recent motion off" not in caplog.text
    caplog.clear()
    cfg.geometry.motion_break_speed = 1e-6  # every frame turned faster: none follows on
    with caplog.at_level(logging.INFO, logger="scanimate.models.trained_run"):
        space = TrainedRun(tmp_path / "run", cfg, root).canonical_space(subject)
    assert space.bridged and space.motion is False
    assert "the pose alone (the scans are not a sequence)" in caplog.text
    assert "recent motion over" not in caplog.text and "recent motion off" in caplog.text
