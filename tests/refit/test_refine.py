"""Refitting a pose with an analytic avatar (a capsule carried by the left forearm): started
off the true pose, the refit brings the capsule back onto a scan of it."""

import numpy as np
import pytest
import torch

from scanimate.animate.refine import sample_avatar_surface
from scanimate.config import RefitConfig
from scanimate.data.meshio import Mesh
from scanimate.fit.surface_refine import pose_samples
from scanimate.refit.refine import Refitter
from tests.analytic import (
    ELBOW,
    analytic_avatar,
    canonical_forearm,
    elbow_motion,
    random_poses,
    write_capsule_subject,
)


@pytest.fixture(scope="module")
def avatar(tmp_path_factory):
    subject = write_capsule_subject(tmp_path_factory.mktemp("capsule"), {"exact": 0.0}, 1)
    return analytic_avatar(tmp_path_factory.mktemp("run"), subject)


def _endpoint_error(avatar, pose, transl, true_pose, true_transl) -> float:
    """Largest distance (m) between the capsule's segment ends posed by the two poses."""
    body = avatar.subject.body
    a, b = canonical_forearm(body, avatar.space.pose)
    ends = np.stack([a, b])
    r1, t1 = elbow_motion(body, pose, transl, avatar.space.pose)
    r0, t0 = elbow_motion(body, true_pose, true_transl, avatar.space.pose)
    return float(np.linalg.norm(ends @ r1.T + t1 - (ends @ r0.T + t0), axis=1).max())


def test_posed_samples_match_the_avatar_skin(avatar):
    poses, transl = random_poses(1, seed=3)
    samples = sample_avatar_surface(avatar, poses[0], 400, resolution=128)
    world, normals = pose_samples(samples, torch.as_tensor(poses, dtype=torch.float32),
                                  torch.as_tensor(transl, dtype=torch.float32),
                                  avatar.rest_joints.float(), avatar.subject.body.parents,
                                  avatar.canonical_pose)
    ref = avatar.skin(samples.points.numpy(), poses[0], transl[0])
    assert np.abs(world[0].numpy() - ref).max() < 1e-5
    assert torch.allclose(normals.norm(dim=-1), torch.ones(1, 400), atol=1e-5)
    # the samples lie on the capsule (the avatar's zero level set)
    a, b = (torch.as_tensor(p, dtype=torch.float32)
            for p in canonical_forearm(avatar.subject.body, avatar.space.pose))
    x = samples.points
    s = ((x - a) @ (b - a) / (b - a).dot(b - a)).clamp(0, 1)
    dist = (x - (a + s[:, None] * (b - a))).norm(dim=1)
    assert (dist - 0.04).abs().max() < 2e-3


def test_refit_brings_a_perturbed_pose_back(avatar):
    poses, transl = random_poses(1, seed=5)
    true_pose, true_transl = poses[0], transl[0]
    scan_mesh = avatar.pose_mesh(true_pose, true_transl, resolution=128)
    scan = Mesh(scan_mesh.vertices, scan_mesh.faces)
    start = true_pose.copy()
    start[3 * ELBOW + 1] += 0.3  # the elbow bent 17 degrees less
    start_t = true_transl + np.array([0.02, -0.01, 0.015])
    cfg = RefitConfig(avatar_points=1500, scan_points=1500, iterations=150, resolution=128,
                      w_stay=0.0, w_prior=0.0, sigma=0.02)
    res = Refitter(avatar, cfg).refit_frame(scan, start, start_t)
    before = _endpoint_error(avatar, start, start_t, true_pose, true_transl)
    after = _endpoint_error(avatar, res.pose, res.transl, true_pose, true_transl)
    assert before > 0.04
    assert res.kept and after < 0.006, (before, after)
    assert res.after_mm < 0.5 * res.before_mm


def test_refit_keeps_the_start_when_nothing_improves(avatar):
    poses, transl = random_poses(1, seed=5)
    scan_mesh = avatar.pose_mesh(poses[0], transl[0], resolution=128)
    cfg = RefitConfig(avatar_points=500, scan_points=500, iterations=0, resolution=32)
    res = Refitter(avatar, cfg).refit_frame(Mesh(scan_mesh.vertices, scan_mesh.faces),
                                            poses[0], transl[0])
    assert not res.kept
    np.testing.assert_array_equal(res.pose, poses[0])
    np.testing.assert_array_equal(res.transl, transl[0])
    assert res.after_mm == res.before_mm


def test_each_pass_draws_the_surface_again_at_the_pose_the_last_one_reached(avatar):
    from scanimate.animate.refine import avatar_refiner

    poses, transl = random_poses(1, seed=5)
    true_pose, true_transl = poses[0], transl[0]
    scan_mesh = avatar.pose_mesh(true_pose, true_transl, resolution=128)
    start = true_pose.copy()
    start[3 * ELBOW + 1] += 0.3
    drawn = []
    results = {}
    for passes in (1, 2):
        cfg = RefitConfig(avatar_points=800, scan_points=800, iterations=40, resolution=64,
                          w_stay=0.0, w_prior=0.0, sigma=0.02, passes=passes)
        refiner = avatar_refiner(avatar, cfg)
        draw = refiner.samples_for

        def counted(pose, draw=draw):
            drawn.append(np.array(pose))
            return draw(pose)

        refiner.samples_for = counted
        drawn.clear()
        results[passes] = refiner.refine(Mesh(scan_mesh.vertices, scan_mesh.faces), start,
                                         true_transl)
        assert len(drawn) == passes
        np.testing.assert_allclose(drawn[0], start, atol=1e-6)
    one, two = results[1], results[2]
    np.testing.assert_allclose(drawn[1], one.pose, atol=1e-6)  # the second from the first's
    assert two.before_mm == pytest.approx(one.before_mm)
    assert two.kept and two.after_mm <= one.after_mm + 1e-6
    err = [_endpoint_error(avatar, r.pose, r.transl, true_pose, true_transl)
           for r in (one, two)]
    assert err[1] < err[0], err


def test_refit_settings_say_what_is_wrong():
    assert RefitConfig().problem() is None
    assert "passes >= 1" in RefitConfig(passes=0).problem()
    assert RefitConfig(resolution=8).problem() is not None


def test_refine_best_keeps_the_start_that_ends_with_least_energy(avatar):
    from scanimate.animate.refine import avatar_refiner

    poses, transl = random_poses(1, seed=5)
    true_pose, true_transl = poses[0], transl[0]
    scan = Mesh(*(lambda m: (m.vertices, m.faces))(avatar.pose_mesh(true_pose, true_transl,
                                                                    resolution=128)))
    far = true_pose.copy()
    far[3 * ELBOW + 1] += 1.2  # the elbow 69 degrees off: no refinement brings it back
    cfg = RefitConfig(avatar_points=800, scan_points=800, iterations=30, resolution=64,
                      w_stay=0.0, w_prior=0.0, passes=1)
    refiner = avatar_refiner(avatar, cfg)
    alone = [refiner.refine(scan, p, true_transl) for p in (far, true_pose)]
    best = refiner.refine_best(scan, [(far, true_transl), (true_pose, true_transl)])
    assert alone[1].energy < alone[0].energy
    assert best.start == 1 and best.energy == pytest.approx(alone[1].energy)
    np.testing.assert_allclose(best.pose, alone[1].pose)
    assert best.before_mm == pytest.approx(alone[0].before_mm)  # the first start's
    with pytest.raises(ValueError, match="no starting pose"):
        refiner.refine_best(scan, [])


def test_a_result_without_an_energy_is_still_strict_json():
    import json

    from scanimate.fit.surface_refine import RefineResult

    res = RefineResult(np.zeros(72), np.zeros(3), 2.0, 1.0, True, 0.5)
    assert res.to_json()["energy"] is None
    json.dumps(res.to_json(), allow_nan=False)
    assert RefineResult(np.zeros(72), np.zeros(3), 2.0, 1.0, True, 0.5,
                        0.25).to_json()["energy"] == 0.25
