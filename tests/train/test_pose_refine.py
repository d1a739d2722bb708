"""Poses refined inside training: the pieces (neighbours, corrections, row-wise Adam, the
movable scans' canonicalisation) against plain references."""

import dataclasses

import numpy as np
import pytest
import torch
from torch import nn

from scanimate.body import lbs
from scanimate.config import PoseRefineConfig, load_config
from scanimate.errors import ConfigError
from scanimate.mesh.distance import MeshDistance
from scanimate.models.frame_poses import FramePoses
from scanimate.train.pose_refine import (
    JointOptimizer,
    MovableScan,
    PoseCorrections,
    PoseRefiner,
    RowAdam,
    refinement_wanted,
    sequence_neighbours,
)


def test_sequence_neighbours_pairs_close_frames_of_one_sequence():
    ids = ["walk_0002", "walk_0000", "walk_0009", "squat_0001", "squat_0003", "odd-name"]
    pairs = {tuple(p) for p in sequence_neighbours(ids, gap=4)}
    # walk 0 and 2 are neighbours, 2 and 9 are too far apart; squat 1 and 3 are neighbours
    assert pairs == {(0, 1), (3, 4)}
    assert len(sequence_neighbours(ids, gap=10)) == 3
    assert sequence_neighbours(["a", "b"], gap=4).shape == (0, 2)


def test_refinement_wanted_follows_the_setting_and_the_subject():
    assert refinement_wanted(PoseRefineConfig(enabled="auto"), fitted=True)
    assert not refinement_wanted(PoseRefineConfig(enabled="auto"), fitted=False)
    assert refinement_wanted(PoseRefineConfig(enabled="always"), fitted=False)
    assert not refinement_wanted(PoseRefineConfig(enabled="never"), fitted=True)
    with pytest.raises(ConfigError, match="poses.enabled"):
        refinement_wanted(PoseRefineConfig(enabled="on"), fitted=True)
    with pytest.raises(ConfigError, match="poses.method"):
        refinement_wanted(PoseRefineConfig(enabled="always", method="both"), fitted=True)
    with pytest.raises(ConfigError, match="poses.refit_at"):
        refinement_wanted(PoseRefineConfig(enabled="always", method="refit", refit_at=(1.0,)),
                          fitted=True)
    with pytest.raises(ConfigError, match="poses.refit_at"):
        refinement_wanted(PoseRefineConfig(enabled="always", method="refit", refit_at=()),
                          fitted=True)


def test_refit_rounds_run_at_their_shares_of_the_stage():
    corrections = PoseCorrections(torch.zeros(1, 72), torch.zeros(1, 3), np.zeros((0, 2)))
    scan = MovableScan(torch.zeros(3, 3), torch.full((3, 24), 1 / 24),
                       torch.tensor([[0, 1, 2]]))

    def at(cfg):
        return PoseRefiner(corrections, [scan], torch.zeros(24, 3), list(range(-1, 23)),
                           torch.zeros(72), cfg).refit_iterations(450)

    assert at(PoseRefineConfig(method="refit", refit_at=(0.6, 0.3, 0.3))) == [135, 270]
    assert at(PoseRefineConfig(method="refit", refit_at=(0.0,))) == [0]
    assert at(PoseRefineConfig()) == [135, 270]  # the default: two rounds
    assert at(PoseRefineConfig(method="gradient")) == []


def test_fast_preset_refines_fitted_bodies_and_the_paper_keeps_its_fits():
    fast = load_config("fast").poses
    assert (fast.enabled, fast.method) == ("auto", "refit")
    assert refinement_wanted(fast, fitted=True) and not refinement_wanted(fast, fitted=False)
    assert load_config("paper").poses.enabled == "never"
    assert load_config("fast", ["poses.enabled=never"]).poses.enabled == "never"


def test_a_run_written_before_the_method_existed_reads_as_the_gradient_method():
    from scanimate.config import from_yaml, to_yaml

    text = to_yaml(load_config("fast", ["poses.enabled=always"]))
    old = "\n".join(line for line in text.splitlines() if "method:" not in line)
    assert "method:" in text and "method:" not in old
    assert from_yaml(old).poses.method == "gradient"
    assert from_yaml(text).poses.method == "refit"


def test_row_adam_moves_only_the_chosen_rows():
    param = torch.nn.Parameter(torch.zeros(4, 3))
    opt = RowAdam(param, torch.full((3,), 0.1))
    param.grad = torch.ones(4, 3)
    opt.step(torch.tensor([1, 3]))
    assert torch.all(param[[0, 2]] == 0)
    # Adam's first step moves by the step size against the gradient's sign
    assert torch.allclose(param[[1, 3]], torch.full((2, 3), -0.1), atol=1e-6)
    param.grad = torch.ones(4, 3)
    opt.step(torch.tensor([0]))
    assert torch.allclose(param[0], torch.full((3,), -0.1), atol=1e-6)  # its own first step
    assert torch.all(opt.t == torch.tensor([1, 1, 0, 1]))


def test_corrections_penalty_pulls_to_the_fit_and_between_neighbours():
    fit = torch.zeros(3, 72)
    c = PoseCorrections(fit, torch.zeros(3, 3), np.array([[0, 1]]))
    rows = torch.tensor([0, 1, 2])
    assert c.penalty(rows, 1.0, 1.0).item() == 0.0
    with torch.no_grad():
        c.delta[0, 5] = 0.1
    # stay: 0.01 on one of three rows (mean); smooth: the (0, 1) pair differs by 0.1
    assert c.penalty(rows, 1.0, 0.0).item() == pytest.approx(0.01 / 3)
    assert c.penalty(rows, 0.0, 1.0).item() == pytest.approx(0.01 / 3)
    assert c.penalty(torch.tensor([2]), 0.0, 1.0).item() == 0.0  # 2 has no neighbour
    pose, _ = c(torch.tensor([0]))
    assert pose[0, 5].item() == pytest.approx(0.1)


def test_movable_scan_at_zero_correction_is_the_skinning_stage_canonical_scan(body_subject):
    """The refiner carries a scan to canonical space exactly as canonicalisation does with the
    same weights; a correction then moves it."""
    from tests.runs import skinning_setup

    cfg = load_config("fast")
    _, subject, space, scans = skinning_setup(body_subject, cfg)
    frame, posed = subject.frames[0], scans[0]
    weights = posed.nearest_body_weights(subject.body.tensor("weights"), posed.vertices)
    expected = lbs.inverse_lbs(posed.vertices[None], weights[None], posed.transforms[None])[0]
    movable = MovableScan(torch.as_tensor(frame.scan.vertices, dtype=torch.float32), weights,
                          posed.faces)
    fit_pose = torch.as_tensor(np.stack([frame.pose]), dtype=torch.float32)
    fit_transl = torch.as_tensor(np.stack([frame.transl]), dtype=torch.float32)
    refiner = PoseRefiner(PoseCorrections(fit_pose, fit_transl, np.zeros((0, 2))), [movable],
                          subject.rest_joints(), subject.body.parents,
                          torch.as_tensor(space.pose, dtype=torch.float32), cfg.poses)
    got = refiner.canonical_vertices(0)
    assert torch.allclose(got, expected, atol=1e-5)
    with torch.no_grad():
        refiner.corrections.delta[0, 72] = 0.01  # 1 cm along x: the canonical scan follows
    moved = refiner.canonical_vertices(0)
    assert (moved - got).norm(dim=-1).mean().item() > 0.005
    moved.sum().backward()  # differentiable in the correction
    assert refiner.corrections.delta.grad[0].abs().sum() > 0


def test_frame_poses_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    poses = FramePoses(["a_0000", "a_0001"], rng.normal(size=(2, 72)), rng.normal(size=(2, 3)),
                       np.zeros((2, 72)), np.zeros((2, 3)))
    path = tmp_path / "poses.npz"
    poses.save(path)
    back = FramePoses.load(path)
    assert back.ids == poses.ids
    assert np.allclose(back.pose, poses.pose) and np.allclose(back.transl, poses.transl)
    pose, transl = back.get("a_0001")
    assert np.allclose(pose, poses.pose[1]) and back.get("b_0000") is None
    assert back.translation_change_mm()[0] == pytest.approx(
        1000 * np.linalg.norm(poses.transl[0]))
    with pytest.raises(ValueError, match="pose must be"):
        FramePoses(["a"], np.zeros((2, 72)), np.zeros((1, 3)), np.zeros((1, 72)),
                   np.zeros((1, 3)))
    assert back.betas is None and back.fit_betas is None
    shaped = FramePoses(poses.ids, poses.pose, poses.transl, poses.fit_pose, poses.fit_transl,
                        np.arange(10.0), np.zeros(10))
    shaped.save(path)
    back = FramePoses.load(path)
    assert np.array_equal(back.betas, np.arange(10.0)) and np.array_equal(back.fit_betas,
                                                                          np.zeros(10))
    with pytest.raises(ValueError, match="together"):
        FramePoses(poses.ids, poses.pose, poses.transl, poses.fit_pose, poses.fit_transl,
                   np.zeros(10))


def test_joint_optimizer_saves_and_restores_its_kept_tensors():
    """The skeleton's shape correction rides in the geometry stage's optimiser state, so a run
    resumed after a round skins with the skeleton that round found."""
    param = nn.Parameter(torch.zeros(3, 4))
    shape = torch.zeros(5)
    opt = JointOptimizer(torch.optim.Adam([nn.Parameter(torch.zeros(2))]),
                         RowAdam(param, torch.full((4,), 0.1)), {"skeleton": shape})
    shape.copy_(torch.arange(5.0))
    state = opt.state_dict()
    shape.zero_()
    opt.load_state_dict(state)
    assert torch.equal(shape, torch.arange(5.0))
    older = {k: v for k, v in state.items() if k != "kept"}  # a checkpoint from before
    shape.zero_()
    opt.load_state_dict(older)
    assert torch.equal(shape, torch.zeros(5))


class ExactAvatar(nn.Module):
    """The body subject's own surface as a 'geometry model': the canonical minimal body
    pushed out by 1 cm (its scans are the posed body pushed out by 1 cm)."""

    def __init__(self, body_vertices, faces, margin=0.15):
        super().__init__()
        self.dist = MeshDistance(body_vertices.double().numpy(), faces)
        lo, hi = body_vertices.min(0).values - margin, body_vertices.max(0).values + margin
        self.register_buffer("box", torch.stack([lo, hi]))

    def sdf(self, x, features, forward_net, motion=None):
        return self.dist(x.double()).float() - 0.01


class NearestWeights(nn.Module):
    def __init__(self, body_vertices, weights):
        super().__init__()
        self.v, self.w = body_vertices, weights

    def forward(self, x):
        return self.w[torch.cdist(x[0], self.v).argmin(1)][None]


def test_refit_round_brings_perturbed_fits_towards_the_truth(tmp_path):
    """A "refit" round fits each frame's pose to its scan with the avatar's posed surface: with
    the subject's exact surface as the avatar, perturbed fits come back near the truth."""
    from tests.conftest import make_body_subject
    from tests.runs import skinning_setup

    body_subject = make_body_subject(tmp_path / "s", pose_scale=0.1)  # plausible poses

    cfg = load_config("fast", ["poses.method=refit", "poses.refit_iterations=150",
                               "poses.refit_resolution=64"])
    _, subject, space, scans = skinning_setup(body_subject, cfg)
    canon = subject.canonical_body(space.pose)
    faces = np.asarray(subject.body.faces)
    weights = subject.body.tensor("weights")
    rng = np.random.default_rng(1)
    truth = np.stack([f.pose for f in subject.frames])
    truth_t = np.stack([f.transl for f in subject.frames])
    fit = truth + np.concatenate([rng.normal(0, 0.02, (len(truth), 3)),
                                  rng.normal(0, 0.08, (len(truth), 69))], axis=1)
    fit_t = truth_t + rng.normal(0, 0.01, truth_t.shape)
    movable = [MovableScan(torch.as_tensor(f.scan.vertices, dtype=torch.float32),
                           s.nearest_body_weights(weights, s.vertices), s.faces, None,
                           torch.as_tensor(np.asarray(f.scan.faces)))
               for f, s in zip(subject.frames, scans, strict=True)]
    refiner = PoseRefiner(PoseCorrections(torch.as_tensor(fit, dtype=torch.float32),
                                          torch.as_tensor(fit_t, dtype=torch.float32),
                                          np.zeros((0, 2))), movable, subject.rest_joints(),
                          subject.body.parents, torch.as_tensor(space.pose, dtype=torch.float32),
                          cfg.poses)
    figures = refiner.refit_round(ExactAvatar(canon, faces), NearestWeights(canon, weights))
    pose, transl = refiner.corrections.refined()

    def joints(p, t):  # (N, 24, 3) posed joints, metres
        out = subject.body.forward(torch.as_tensor(p, dtype=torch.float32), None,
                                   torch.as_tensor(t, dtype=torch.float32))
        return out.joints.double().numpy()

    true_joints = joints(truth, truth_t)

    def mpjpe(p, t):  # mm
        return 1000 * np.linalg.norm(joints(p, t) - true_joints, axis=-1).mean()

    assert figures["kept"] == len(truth)
    assert figures["after_mm"] < 0.3 * figures["before_mm"]
    assert mpjpe(pose, transl) < 0.5 * mpjpe(fit, fit_t)


def test_skeleton_round_moves_wrong_rest_joints_towards_the_true_ones(tmp_path):
    """With ``poses.skeleton`` a round first fits one shape correction shared by the frames:
    skinned with the rest joints of a wrong shape (thighs and shins of other lengths), the
    subject's exact surface meets its scans again only where the true joints are, so the
    fitted joints come much nearer to them; without the setting they stay where they were."""
    from tests.conftest import make_body_subject
    from tests.runs import skinning_setup

    body_subject = make_body_subject(tmp_path / "s", num_frames=6, pose_scale=0.3)
    cfg = load_config("fast", ["poses.method=refit", "poses.refit_iterations=20",
                               "poses.refit_resolution=48", "poses.refit_points=1000",
                               "poses.skeleton=true", "poses.skeleton_frames=6",
                               "poses.skeleton_iterations=60", "poses.skeleton_points=800",
                               "poses.skeleton_stay=0.0001"])
    _, subject, space, scans = skinning_setup(body_subject, cfg)
    body = subject.body
    canon = subject.canonical_body(space.pose)
    faces = np.asarray(body.faces)
    weights = body.tensor("weights")
    wrong = np.zeros(body.num_betas)
    wrong[:3] = [0.3, -0.3, 0.2]
    wrong = wrong * body.betas_std
    true_joints = subject.rest_joints()
    wrong_joints = body.shape(wrong)[1][0]
    shape_joints = torch.einsum("jv,vck->kjc", body.tensor("J_regressor"),
                                body.tensor("shapedirs"))
    # the truth lies in the correction's reach: base + sum_k s_k basis_k at s = -wrong
    assert torch.allclose(wrong_joints - torch.einsum("k,kjc->jc", torch.as_tensor(
        wrong, dtype=torch.float32), shape_joints), true_joints, atol=1e-5)
    truth = np.stack([f.pose for f in subject.frames])
    truth_t = np.stack([f.transl for f in subject.frames])
    movable = [MovableScan(torch.as_tensor(f.scan.vertices, dtype=torch.float32),
                           s.nearest_body_weights(weights, s.vertices), s.faces, None,
                           torch.as_tensor(np.asarray(f.scan.faces)))
               for f, s in zip(subject.frames, scans, strict=True)]

    def refiner_for(skeleton: bool) -> PoseRefiner:
        c = dataclasses.replace(cfg.poses, skeleton=skeleton)
        return PoseRefiner(PoseCorrections(torch.as_tensor(truth, dtype=torch.float32),
                                           torch.as_tensor(truth_t, dtype=torch.float32),
                                           np.zeros((0, 2))), movable, wrong_joints,
                           body.parents, torch.as_tensor(space.pose, dtype=torch.float32), c,
                           shape_joints, body.betas_std)

    def error_mm(joints):  # mean rest-joint distance from the truth
        return 1000 * (joints - true_joints).norm(dim=-1).mean().item()

    before = error_mm(wrong_joints)
    assert before > 10
    fixed = refiner_for(False)
    fixed.refit_round(ExactAvatar(canon, faces), NearestWeights(canon, weights))
    assert error_mm(fixed.rest_joints) == pytest.approx(before)
    moved = refiner_for(True)
    moved.refit_round(ExactAvatar(canon, faces), NearestWeights(canon, weights))
    assert moved.skeleton_rounds[0]["kept"]
    assert error_mm(moved.rest_joints) < 0.5 * before
