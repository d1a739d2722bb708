"""Ground truth: posed GT = LBS(canonical + displacement), weights, displacement behaviour."""

import json

import numpy as np
import pytest
import torch

from scanimate.body import lbs, load_body_model
from scanimate.body.skeleton import JOINT_INDEX, PARENTS, vitruvian_pose
from scanimate.data.meshio import read_mesh
from scanimate.synth import deform as D
from scanimate.synth.clothed import build_clothed


@pytest.fixture(scope="module")
def small_body():
    return load_body_model("anny24-small")


@pytest.fixture(scope="module")
def dressed(small_body):
    return build_clothed(small_body, np.zeros(10), ["longsleeve", "trousers"], seed=3)


def test_gt_posed_is_lbs_of_canonical_plus_displacement(tiny_subject, small_body):
    meta = json.loads((tiny_subject / "subject.json").read_text())
    clothed = build_clothed(small_body, np.array(meta["betas"]), meta["garments"], seed=0)
    canonical = read_mesh(tiny_subject / "gt" / "canonical.ply")
    assert np.allclose(canonical.vertices, clothed.canonical_vertices, atol=1e-12)
    weights = torch.as_tensor(np.load(tiny_subject / "gt" / "weights.npy"), dtype=torch.float64)
    model = D.deform_model(clothed)
    with np.load(tiny_subject / "gt" / "poses.npz") as truth:
        ids, poses, transl = list(truth["ids"]), truth["pose"], truth["transl"]
    _, rest_joints = small_body.shape(np.array(meta["betas"]), dtype=torch.float64)
    for frame in ("walk_0001", "arms_0003", "kick_0000"):
        i = ids.index(frame)
        local = D.local_transforms(poses[i][None], rest_joints[0].numpy(), vitruvian_pose())[0]
        delta = D.pose_displacement(model, local)
        full = lbs.bone_transforms(torch.as_tensor(poses[i])[None], rest_joints, PARENTS,
                                   torch.as_tensor(vitruvian_pose()))
        x = torch.as_tensor(canonical.vertices + delta)[None]
        posed = lbs.lbs(x, weights, full)[0].numpy() + transl[i]
        gt = read_mesh(tiny_subject / "gt" / f"{frame}.npz")
        assert np.abs(gt.vertices - posed).max() < 2e-5  # weights stored as float32


def test_weights_sum_to_one_and_follow_the_body(dressed):
    w = dressed.weights
    assert w.shape == (dressed.num_vertices, 24)
    assert np.allclose(w.sum(1), 1.0) and (w >= 0).all()
    skin = dressed.cloth < 1e-6
    assert skin.sum() > 100
    assert np.abs(w[skin] - dressed.body_weights[skin]).max() < 1e-6  # (renormalised)
    cloth = dressed.cloth > 0.5
    assert np.abs(w[cloth] - dressed.body_weights[cloth]).sum(1).mean() < 0.15


def _elbow_pose(degrees: float) -> np.ndarray:
    pose = np.zeros((24, 3))
    pose[JOINT_INDEX["left_elbow"], 1] = -np.deg2rad(degrees)
    return pose.reshape(-1)


def test_displacement_zero_at_rest_and_canonical(dressed):
    model = D.deform_model(dressed)
    for pose in (np.zeros(72), vitruvian_pose()):
        local = D.local_transforms(pose[None], dressed.rest_joints, dressed.canonical_pose)[0]
        assert np.abs(D.pose_displacement(model, local)).max() < 1e-12


def test_displacement_grows_with_elbow_angle(dressed):
    model = D.deform_model(dressed)
    elbow = dressed.canonical_joints[JOINT_INDEX["left_elbow"]]
    near = np.linalg.norm(dressed.canonical_vertices - elbow, axis=1) < 0.2
    sizes = []
    for degrees in (0, 30, 60, 90):
        local = D.local_transforms(_elbow_pose(degrees)[None], dressed.rest_joints,
                                   dressed.canonical_pose)[0]
        delta = D.pose_displacement(model, local)
        sizes.append(np.linalg.norm(delta[near], axis=1).max())
        far = np.linalg.norm(delta[~near], axis=1).max()
        assert far < 1e-5  # only the elbow moves
    assert sizes[0] < 1e-12
    assert sizes[1] < sizes[2] < sizes[3] <= 0.015
    assert sizes[3] > 0.005


def test_skirt_subject_builds(small_body, tmp_path):
    from scanimate.synth.subject import synthesize_subject

    skirt = build_clothed(small_body, np.zeros(10), ["tshirt", "skirt"])
    tube = skirt.hang > 0
    assert tube.sum() > 500 and np.allclose(skirt.weights.sum(1), 1.0)
    hem = tube & (skirt.hang > skirt.hang.max() - 0.02) & (np.abs(skirt.rest_vertices[:, 0]) < 0.03)
    left = skirt.weights[hem][:, [1, 4, 7]].sum(1)
    right = skirt.weights[hem][:, [2, 5, 8]].sum(1)
    assert (left > 0.1).all() and (right > 0.1).all()  # the front/back hem blends both legs
    out = synthesize_subject(tmp_path / "skirt", preset="tiny", garments="tshirt,skirt",
                             motions="kick:1", extrap_motions="")
    scan = read_mesh(out / "frames" / "kick_0000.mesh.npz")
    assert scan.n_faces > 1000
    meta = json.loads((out / "subject.json").read_text())
    assert meta["garments"] == ["tshirt", "skirt"]
