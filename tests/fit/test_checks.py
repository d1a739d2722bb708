"""scanimate.fit.checks and the fitter's use of them: a scan far from its predecessor is not a
small step (fitted from the hypotheses, not smoothed against it); a fit with floating feet, or
that leaves a limb's scan unexplained, or whose pose jumps against both neighbours, is flagged
with its reason and left out."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from scanimate.config import FitConfig
from scanimate.fit.checks import (
    REGION_NAMES,
    judge,
    measure_fit,
    pose_jumps,
    sample_points,
    scan_step,
    surface_samples,
    vertex_regions,
)
from scanimate.fit.fitter import FitOptions, FrameFit, check_fits, fit_scans
from scanimate.fit.scans import find_scans, prepare_frame, read_scan, resolve_world
from tests.fit.conftest import quick_solver, true_poses, write_scans


def _far_pose(poses: np.ndarray) -> np.ndarray:
    """A pose far from the walk's: arms raised overhead, a knee lifted."""
    far = poses[0].copy()
    far[16 * 3 + 2] = 1.2  # left arm up instead of lowered
    far[17 * 3 + 2] = -1.2
    far[1 * 3] = -1.4  # left hip flexed
    far[4 * 3] = 1.4  # left knee bent
    return far


@pytest.fixture(scope="module")
def folder(tmp_path_factory, small_body):
    """Four scans: three frames of the walk, then one in a far pose and 0.4 m away."""
    poses, transl = true_poses(3)
    poses = np.concatenate([poses, _far_pose(poses)[None]])
    transl = np.concatenate([transl, transl[-1:] + [0.4, 0.0, 0.2]])
    root = tmp_path_factory.mktemp("sparse")
    write_scans(root, small_body, poses, transl)
    return root, poses, transl


@pytest.fixture(scope="module")
def prepared(folder):
    return _frames(folder[0])


def _frames(root):
    files = find_scans(root)
    world, _ = resolve_world(read_scan(files[0].path))
    return [prepare_frame(f, read_scan(f.path), world, 300_000, 20_000, 6000, seed=k)
            for k, f in enumerate(files)], world


def test_a_scan_far_from_its_predecessor_is_not_a_small_step(prepared):
    frames, _ = prepared
    steps = [scan_step(a.points, b.points) for a, b in zip(frames, frames[1:], strict=False)]
    limit = FitConfig().step
    assert steps[0] < limit and steps[1] < limit, steps  # the walk: small steps
    assert steps[2] > limit, steps  # the far pose
    assert scan_step(frames[0].points, frames[0].points) == 0.0


def test_the_fitter_starts_a_far_scan_from_the_hypotheses(folder, small_body):
    # what is started how does not need a good fit: few iterations and points
    tiny = quick_solver(shape_sequences=1, init_iterations=4, init_refine_iterations=4,
                        track_iterations=4, recover_iterations=2, refine_iterations=2,
                        body_points=300, scan_points=300, check_feet=9.0,
                        check_far_share=9.0, check_region_share=9.0, check_jump=9.0)
    options = FitOptions(solver=tiny, workers=1, pool_points=4000, fit_faces=5000,
                         reject_mm=1e9)
    result = fit_scans(folder[0], small_body, options)
    by_id = {f.file.id: f for f in result.fits}
    assert by_id["walk_0000"].fresh  # a first frame
    assert not by_id["walk_0001"].fresh and not by_id["walk_0002"].fresh  # tracked
    assert by_id["walk_0003"].fresh, [(f.file.id, f.step) for f in result.fits]
    assert by_id["walk_0003"].step > options.solver.step


def _true_fits(frames, poses, transl) -> list[FrameFit]:
    return [FrameFit(fr.file, p.astype(np.float64), t.astype(np.float64), 0.0, 0.0, 0.0)
            for fr, p, t in zip(frames, poses, transl, strict=True)]


def _checked(frames, fits, small_body, **changes):
    """check_fits without re-fitting (the solver is not called): (accepted ids, rejected),
    and the loose regions it found."""
    options = FitOptions(solver=quick_solver(check_refit=False, **changes))
    rejected: list[dict] = []
    accepted, loose = check_fits(None, small_body, fits, {f.file.id: f for f in frames}, {},
                                 np.ones(len(fits) - 1, dtype=bool),
                                 torch.zeros(1, small_body.num_betas), options,
                                 {f.file.id: 0.0 for f in frames}, rejected)
    return ([f.file.id for f in accepted], rejected), loose


def _check(frames, fits, small_body, **changes):
    """(accepted ids, rejected) of :func:`_checked`."""
    return _checked(frames, fits, small_body, **changes)[0]


def test_true_fits_pass_and_floating_feet_are_flagged(folder, prepared, small_body):
    _, poses, transl = folder
    frames, _ = prepared
    frames, poses, transl = frames[:3], poses[:3], transl[:3]
    (ok, rejected), loose = _checked(frames, _true_fits(frames, poses, transl), small_body)
    assert ok == ["walk_0000", "walk_0001", "walk_0002"] and rejected == []
    assert loose == frozenset()  # a body's own scans: no loose cloth anywhere
    lifted = transl.copy()
    lifted[1, 1] += 0.06  # the second body 6 cm above its scan
    ok, rejected = _check(frames, _true_fits(frames, poses, lifted), small_body)
    assert ok == ["walk_0000", "walk_0002"]
    assert [r["id"] for r in rejected] == ["walk_0001"]
    assert "feet float" in rejected[0]["reason"], rejected[0]["reason"]
    assert rejected[0]["checks"]["feet_gap_mm"] > 50
    sunk = transl.copy()
    sunk[2, 1] -= 0.06
    _, rejected = _check(frames, _true_fits(frames, poses, sunk), small_body)
    assert [r["id"] for r in rejected] == ["walk_0002"] and "sink" in rejected[0]["reason"]


def test_a_limb_outside_the_body_is_flagged(folder, prepared, small_body):
    """The scan of the far pose fitted with the walk's pose and the same root: the body lies
    inside the scan's torso, but the raised arms' and the lifted leg's scan stay far."""
    _, poses, transl = folder
    frames, _ = prepared
    idx, w, regions = surface_samples(small_body.faces,
                                      vertex_regions(np.asarray(small_body.weights)))
    with torch.no_grad():
        out = small_body.forward(torch.as_tensor(poses[[0, 0]], dtype=torch.float32), None,
                                 torch.as_tensor(transl[[3, 3]], dtype=torch.float32))
    wrong = measure_fit(sample_points(out.vertices[0].numpy(), idx, w), regions,
                        frames[3].points, None, 0.05)
    with torch.no_grad():
        out = small_body.forward(torch.as_tensor(poses[[3]], dtype=torch.float32), None,
                                 torch.as_tensor(transl[[3]], dtype=torch.float32))
    right = measure_fit(sample_points(out.vertices[0].numpy(), idx, w), regions,
                        frames[3].points, None, 0.05)
    assert right.far_share < 0.01 and wrong.far_share > right.far_share + 0.04
    usual = {r: 0.0 for r in REGION_NAMES}
    assert judge(right, 0.0, usual, FitConfig()) == []
    reasons = judge(wrong, 0.0, usual, FitConfig())
    assert any("of the scan lies farther than 50 mm from the body" in r for r in reasons)
    # only a region: the share in all under its threshold, the arm's over
    wrong.far_share, wrong.feet_gap = 0.0, 0.0
    wrong.region_far = {**usual, "left arm": 0.6}
    reasons = judge(wrong, 0.0, usual, FitConfig())
    assert len(reasons) == 1 and "left arm" in reasons[0], reasons


def test_pose_jumps_against_both_neighbours_of_a_sequence_only():
    rng = np.random.default_rng(0)
    base = rng.normal(0, 0.3, (24, 3))
    joints = np.stack([base + 0.005 * k for k in range(5)])
    joints[2, 7:12] += 0.4  # frame 2's legs elsewhere
    linked = np.ones(4, dtype=bool)
    jumps = pose_jumps(joints, linked)
    assert jumps[2] > FitConfig().check_jump and np.all(jumps[[0, 1, 3, 4]] == 0.0)
    linked[1] = False  # frames 1 and 2 are not neighbours (a large step between their scans)
    assert np.all(pose_jumps(joints, linked) == 0.0)
    # a motion that is fast but steady (each frame far from both neighbours, which are far
    # from each other too) is no jump
    steady = np.stack([base] * 5)
    steady[:, 7:12] += 0.1 * np.arange(5)[:, None, None]
    assert np.all(pose_jumps(steady, np.ones(4, dtype=bool)) == 0.0)


def _check_with(far_share, region_far):
    from scanimate.fit.checks import FitCheck

    return FitCheck(0.0, far_share, dict(region_far))


def test_a_skirt_swinging_out_is_no_misfit_but_an_arm_outside_its_scan_still_is():
    """A folder whose legs' scan lies far from the body in most frames (a skirt): a frame where
    the skirt swings out further passes, as long as each region stays within its own
    threshold, while the same frame with an arm out of its scan is still flagged."""
    from scanimate.fit.checks import loose_regions

    cfg = FitConfig()
    usual_region = {"left arm": 0.0, "right arm": 0.0, "left leg": 0.38, "right leg": 0.37,
                    "torso": 0.03}
    loose = loose_regions(usual_region, cfg.check_loose_share)
    assert loose == {"left leg", "right leg"}
    # the skirt of a turn, 31 % of the scan far against the folder's 20 %, the legs' 60 %
    check = _check_with(0.31, {**usual_region, "left leg": 0.6, "right leg": 0.6})
    assert judge(check, 0.2, usual_region, cfg) != []  # judged on the share in all: flagged
    assert judge(check, 0.2, usual_region, cfg, loose) == []
    # a lunge's cloth hanging from the hips shows near the torso, within its threshold
    assert judge(_check_with(0.18, {**usual_region, "torso": 0.27}), 0.2, usual_region, cfg,
                 loose) == []
    arm = _check_with(0.35, {**usual_region, "right arm": 0.7})
    reasons = judge(arm, 0.2, usual_region, cfg, loose)
    assert len(reasons) == 1 and "right arm" in reasons[0], reasons
    leg = _check_with(0.2, {**usual_region, "left leg": 0.75})  # beyond its own usual share
    reasons = judge(leg, 0.2, usual_region, cfg, loose)
    assert len(reasons) == 1 and "left leg" in reasons[0], reasons
    # a folder of tight clothes has no loose region, and the share in all is judged as before
    assert loose_regions({**usual_region, "left leg": 0.05, "right leg": 0.05},
                         cfg.check_loose_share) == frozenset()


def test_the_fitter_judges_a_skirts_folder_region_by_region(folder, prepared, small_body):
    """The walk's true fits with a skirt added to each scan (a ring of points around the
    thighs, 20 cm out); in the last frame it swings out wider and shows more. Judged on the
    share of the whole scan, that frame is a misfit; the folder's loose legs are found and it
    passes."""
    import dataclasses

    _, poses, transl = folder
    frames, _ = prepared
    frames, poses, transl = frames[:3], poses[:3], transl[:3]
    rng = np.random.default_rng(0)
    skirted = []
    for k, frame in enumerate(frames):
        with torch.no_grad():
            joints = small_body.forward(torch.as_tensor(poses[k:k + 1], dtype=torch.float32),
                                        None, torch.as_tensor(transl[k:k + 1],
                                                              dtype=torch.float32)).joints[0]
        pelvis, knee = joints[0].numpy(), joints[4].numpy()
        count, radius = (2800, 0.25) if k == 2 else (2000, 0.2)
        angle = rng.uniform(0, 2 * np.pi, count)
        ring = np.stack([pelvis[0] + radius * np.cos(angle),
                         rng.uniform(knee[1], pelvis[1] - 0.05, count),
                         pelvis[2] + radius * np.sin(angle)], axis=1)
        skirted.append(dataclasses.replace(
            frame, points=np.concatenate([frame.points, ring]).astype(np.float32)))
    fits = _true_fits(skirted, poses, transl)
    ok, rejected = _check(skirted, fits, small_body, check_loose_share=1.0)  # no loose region
    assert [r["id"] for r in rejected] == ["walk_0002"], rejected
    assert "of the scan lies farther than" in rejected[0]["reason"]
    ok, rejected = _check(skirted, fits, small_body)
    assert ok == ["walk_0000", "walk_0001", "walk_0002"] and rejected == [], rejected
    _, loose = _checked(skirted, fits, small_body)
    assert loose == {"left leg", "right leg"}
