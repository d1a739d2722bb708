"""Per-method poses (docs/method.md#per-method-poses): each method scored in poses refined for
its own surface, next to the shared poses (the fit's).

The analytic case (tests/analytic.py): a capsule carried by the left forearm, its GT and its
scan the capsule in the true pose, the subject's fit the true pose with the elbow bent 17
degrees less and the body moved 2 cm. The analytic avatar and a baseline whose surface is the
same capsule skinned to the elbow are exact, so in the shared (perturbed) pose they miss by
centimetres and in their own refined poses they meet the GT; the naked body is scored in the
fit in both tables. The rigged scan's own refinement is checked on posed bodies.
"""

import json

import numpy as np
import pytest
import torch

from scanimate.body import lbs, load_body_model
from scanimate.body.skeleton import JOINT_INDEX
from scanimate.config import RefitConfig
from scanimate.data.dataset import SubjectDataset
from scanimate.data.meshio import Mesh, read_mesh, write_mesh
from scanimate.eval.baselines import REGISTRY, Baseline, RiggedScan, TriMesh
from scanimate.eval.surface import (
    PER_METHOD,
    SHARED,
    TABLE_TITLES,
    evaluate_split,
    format_report,
    frame_metrics,
    reference_mesh,
)
from scanimate.fit.surface_refine import SurfaceRefiner, pose_samples, sample_skinned_mesh
from tests.analytic import (
    ELBOW,
    RADIUS,
    analytic_avatar,
    canonical_forearm,
    capsule_mesh,
    elbow_motion,
    load_canonical_pose,
    write_capsule_subject,
)
from tests.eval.test_surface import make_split_subject

pytestmark = pytest.mark.filterwarnings("ignore:.*scans look")  # a capsule has no up

REFIT = RefitConfig(avatar_points=1500, scan_points=1500, iterations=150, resolution=64,
                    w_stay=0.0, w_prior=0.0, sigma=0.02)
"""Settings that bring a 17-degree elbow error back (as tests/refit/test_refine.py's)."""
ELBOW_ERROR = 0.3  # radians
SHIFT = np.array([0.02, -0.01, 0.015])  # metres


class ExactCapsule(Baseline):
    """A baseline whose surface is exact: the canonical capsule skinned wholly to the left
    elbow, posed by the body's LBS; refined with its own skinned surface."""

    name = "exact_capsule"
    label = "exact capsule"
    pose_note = "refined with the capsule's own skinned surface"

    def __init__(self, body, canonical_pose, refit):
        a, b = canonical_forearm(body, canonical_pose)
        mesh = capsule_mesh(a, b, RADIUS)
        self.vertices = torch.as_tensor(np.asarray(mesh.vertices), dtype=torch.float32)
        self.faces = np.asarray(mesh.faces, dtype=np.int64)
        self.weights = torch.zeros(len(self.vertices), 24)
        self.weights[:, ELBOW] = 1.0
        self.body = body
        self.canonical_pose = torch.as_tensor(canonical_pose, dtype=torch.float32)
        self.rest = body.forward(torch.zeros(1, 72)).rest_joints[0]
        samples = sample_skinned_mesh(self.vertices, torch.as_tensor(self.faces), self.weights,
                                      refit.avatar_points, refit.seed)
        self.refiner = SurfaceRefiner(lambda _pose: samples, self.rest, body.parents,
                                      self.canonical_pose, refit)

    @classmethod
    def build(cls, inputs):
        return cls(inputs.body, inputs.avatar.space.pose, inputs.refit)

    @torch.no_grad()
    def posed_mesh(self, frame, pose, transl):
        world, _ = lbs.canonical_to_world(
            self.vertices[None], self.weights, torch.as_tensor(pose, dtype=torch.float32)[None],
            torch.as_tensor(transl, dtype=torch.float32)[None], self.rest, self.body.parents,
            self.canonical_pose)
        return TriMesh(world[0].double().numpy(), self.faces)

    def refine(self, frame, scan, pose, transl):
        return self.refiner.refine(scan, pose, transl)


def _perturb_fits(subject, split: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Make each frame of ``split`` scan its GT capsule and its fit a perturbed pose; returns
    the true (pose, transl) by frame id."""
    truth = {}
    for fid in json.loads((subject / "subject.json").read_text())["split"][split]:
        gt = read_mesh(subject / "gt" / f"{fid}.ply")
        write_mesh(subject / "frames" / f"{fid}.ply", Mesh(gt.vertices, gt.faces))
        path = subject / "frames" / f"{fid}.npz"
        with np.load(path) as fit:
            pose, transl, betas = fit["pose"].copy(), fit["transl"].copy(), fit["betas"]
        truth[fid] = (pose.copy(), transl.copy())
        pose[3 * ELBOW + 1] += ELBOW_ERROR
        np.savez(path, pose=pose, transl=transl + SHIFT, betas=betas)
    return truth


@pytest.fixture(scope="module")
def capsule(tmp_path_factory):
    """(subject, truth, avatar, the split's figures with both tables)."""
    subject = write_capsule_subject(tmp_path_factory.mktemp("capsule"), {"interp": 0.0},
                                    num_frames=2)
    truth = _perturb_fits(subject, "interp")
    avatar = analytic_avatar(tmp_path_factory.mktemp("run"), subject)
    mp = pytest.MonkeyPatch()
    mp.setitem(REGISTRY, ExactCapsule.name, ExactCapsule)
    try:
        res = evaluate_split(avatar, subject, "interp", resolution=96, num_points=4000,
                             baselines=("exact_capsule", "naked_body"), poses="both",
                             refit=REFIT)
    finally:
        mp.undo()
    return subject, truth, avatar, res


@pytest.mark.parametrize("name", ["exact_capsule", "ours"])
def test_an_exact_surface_scores_better_in_its_own_refined_pose(capsule, name):
    _, _, _, res = capsule
    own = res["methods"][name]
    shared = res["shared_poses"]["methods"][name]
    # 17 degrees at the elbow and 2.7 cm of translation: centimetres off in the fit's pose
    assert shared["s2m_mm"] > 10.0
    assert own["s2m_mm"] < 0.15 * shared["s2m_mm"], (own["s2m_mm"], shared["s2m_mm"])
    assert own["s2m_mm"] < 2.0
    refined = res["pose_refinement"][name]
    assert refined["kept"] == 2 and set(refined["per_frame"]) == set(res["frames"])
    for frame in refined["per_frame"].values():
        assert frame["after_mm"] < 0.5 * frame["before_mm"]


def test_the_refined_pose_is_the_true_one(capsule):
    """The exact surfaces' refined poses carry the forearm back onto the truth (the
    refinement moved the pose, not only the figure; the twist about the forearm, which a
    capsule does not show, is free)."""
    _, truth, avatar, res = capsule
    body, canonical = avatar.subject.body, avatar.space.pose
    ends = np.stack(canonical_forearm(body, canonical))

    def ends_error(pose, transl, true_pose, true_transl) -> float:
        """Largest distance (m) between the capsule's segment ends posed by two poses."""
        r1, t1 = elbow_motion(body, np.asarray(pose), np.asarray(transl), canonical)
        r0, t0 = elbow_motion(body, true_pose, true_transl, canonical)
        return float(np.linalg.norm(ends @ r1.T + t1 - (ends @ r0.T + t0), axis=1).max())

    for name in ("exact_capsule", "ours"):
        for fid, frame in res["pose_refinement"][name]["per_frame"].items():
            pose, transl = truth[fid]
            fitted = pose.copy()
            fitted[3 * ELBOW + 1] += ELBOW_ERROR
            assert ends_error(fitted, transl + SHIFT, pose, transl) > 0.04
            assert ends_error(frame["pose"], frame["transl"], pose, transl) < 0.006


def test_the_naked_body_is_scored_in_the_fit_in_both_tables(capsule):
    _, _, _, res = capsule
    naked = res["pose_refinement"]["naked_body"]
    assert "per_frame" not in naked and "no refinement" in naked["poses"]
    assert res["methods"]["naked_body"] == res["shared_poses"]["methods"]["naked_body"]


def test_both_tables_carry_their_titles_in_the_json_and_the_report(capsule):
    _, _, _, res = capsule
    assert res["poses"] == PER_METHOD and res["title"] == TABLE_TITLES[PER_METHOD]
    assert res["shared_poses"]["poses"] == SHARED
    assert res["shared_poses"]["title"] == TABLE_TITLES[SHARED]
    json.dumps(res)  # JSON-able
    text = format_report({"interp": res})
    per_method, shared = (text.index(TABLE_TITLES[k]) for k in (PER_METHOD, SHARED))
    assert per_method < shared  # the headline first
    rows = text.splitlines()
    ours = [r for r in rows if r.startswith("| ours |")]
    assert len(ours) == 2
    first = float(ours[0].split("|")[2])
    second = float(ours[1].split("|")[2])
    assert first == pytest.approx(res["methods"]["ours"]["s2m_mm"], abs=0.006)
    assert second == pytest.approx(res["shared_poses"]["methods"]["ours"]["s2m_mm"], abs=0.006)
    assert "pose refinement per frame: ours" in text


def test_shared_only_and_per_method_only(capsule):
    subject, _, avatar, both = capsule
    shared = evaluate_split(avatar, subject, "interp", resolution=96, num_points=4000,
                            baselines=("naked_body",), poses="shared")
    assert shared["poses"] == SHARED and "shared_poses" not in shared
    assert "pose_refinement" not in shared
    assert shared["methods"]["ours"]["s2m_mm"] == pytest.approx(
        both["shared_poses"]["methods"]["ours"]["s2m_mm"])
    cheap = RefitConfig(avatar_points=500, scan_points=500, iterations=0, resolution=32)
    own = evaluate_split(avatar, subject, "interp", resolution=96, num_points=4000,
                         baselines=(), poses="per-method", refit=cheap)
    assert own["poses"] == PER_METHOD and "shared_poses" not in own
    # no iteration: nothing kept, so ours is scored in the fit
    assert own["pose_refinement"]["ours"]["kept"] == 0
    assert own["methods"]["ours"]["s2m_mm"] == pytest.approx(shared["methods"]["ours"]["s2m_mm"])


def test_the_rigged_scan_refines_with_its_own_skinned_surface(tmp_path):
    """A rigged body scan (the body 1 cm out, as tests/eval/test_surface.py's subject):
    its samples posed by the refinement's LBS lie on its own posed mesh, and a perturbed
    pose refined with them scores better against the frame's GT than the perturbed one."""
    subject = make_split_subject(tmp_path / "subject")
    body = load_body_model("anny24-small")
    train = SubjectDataset(subject, split="train")
    rig = RiggedScan(body, train[0], load_canonical_pose(), refit=RefitConfig(
        avatar_points=2000, scan_points=2000, iterations=150, sigma=0.01, w_stay=0.0))
    frame = SubjectDataset(subject, split="interp")[0]
    refiner = rig._refiner(None)
    samples = refiner.samples_for(frame.pose)
    world, _ = pose_samples(samples, torch.as_tensor(frame.pose, dtype=torch.float32)[None],
                            torch.as_tensor(frame.transl, dtype=torch.float32)[None],
                            refiner.rest, body.parents, refiner.canonical_pose)
    from scanimate.mesh.distance import closest_points

    posed = rig.posed_mesh(frame, frame.pose, frame.transl)
    assert closest_points(world[0].double().numpy(), posed.vertices, posed.faces)[0].max() < 1e-4

    reference, _ = reference_mesh(frame)
    start = frame.pose.copy()
    start[3 * ELBOW + 1] += 0.35
    knee = JOINT_INDEX["left_knee"]
    start[3 * knee:3 * knee + 3] += [0.2, 0.0, 0.1]
    result = rig.refine(frame, frame.scan, start, frame.transl + SHIFT)
    before = frame_metrics(reference, rig.posed_mesh(frame, start, frame.transl + SHIFT), 3000)
    after = frame_metrics(reference, rig.posed_mesh(frame, result.pose, result.transl), 3000)
    exact = frame_metrics(reference, posed, 3000)
    assert result.kept
    assert after["s2m_mm"] < 0.5 * before["s2m_mm"], (before, after, exact)
    assert after["s2m_mm"] < exact["s2m_mm"] + 2.0
