"""The shipped open body model: structure, conventions, and agreement with anny's own skinning."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from scanimate.body import JOINT_NAMES, load_body_model
from scanimate.body.loaders import ASSET_DIR
from scanimate.body.skeleton import JOINT_INDEX

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


@pytest.fixture(scope="module", params=["anny24", "anny24-small"])
def body(request):
    return load_body_model(request.param)


def test_assets_are_small():
    total = sum(p.stat().st_size for p in ASSET_DIR.glob("*.npz"))
    assert total < 20e6
    assert (ASSET_DIR / "ATTRIBUTION.md").is_file()


def test_structure(body):
    assert body.weights.shape == (body.num_vertices, 24)
    assert np.allclose(body.weights.sum(1), 1.0, atol=1e-5)
    assert (body.weights >= 0).all()
    assert body.num_betas == 10
    mesh = body.to_trimesh()
    assert mesh.is_watertight
    assert body.faces.min() == 0 and body.faces.max() == body.num_vertices - 1
    expected = {"anny24": 13348, "anny24-small": 1229}[body.name]
    assert body.num_vertices == expected


def test_axes_and_t_pose(body):
    _, joints = body.shape()
    j = {n: joints[0, i].numpy() for i, n in enumerate(JOINT_NAMES)}
    assert j["head"][1] > j["neck"][1] > j["pelvis"][1] > j["left_knee"][1] > j["left_ankle"][1]
    assert j["left_hip"][0] > 0 > j["right_hip"][0]  # subject's left is +x
    assert j["left_foot"][2] > j["left_ankle"][2]  # toes point forward (+z)
    for side in ("left", "right"):
        arm = j[f"{side}_wrist"] - j[f"{side}_shoulder"]
        # T-pose: arm horizontal along x
        assert abs(arm[1]) < 0.01 and abs(arm[2]) < 0.01 and abs(arm[0]) > 0.4
    height = body.v_template[:, 1].max() - body.v_template[:, 1].min()
    assert 1.5 < height < 2.0


def test_rest_pose_reproduces_template(body):
    out = body.forward(torch.zeros(1, 72))
    assert torch.equal(out.vertices[0], torch.as_tensor(body.v_template))


def test_betas_change_build_and_height(body):
    heights = []
    for k in range(3):
        betas = np.zeros(10)
        betas[k] = 2.0
        v, _ = body.shape(betas)
        heights.append(float(v[0, :, 1].max() - v[0, :, 1].min()))
        assert (v[0].numpy() - body.v_template).std() > 1e-3
    assert max(heights) - min(heights) > 0.01


def test_variants_share_shape_space():
    """Same betas -> same joints (within a few mm) on both topologies."""
    full, small = load_body_model("anny24"), load_body_model("anny24-small")
    betas = np.random.default_rng(0).normal(size=(4, 10))
    _, jf = full.shape(betas)
    _, js = small.shape(betas)
    assert (jf - js).norm(dim=-1).max() < 0.015


def test_collar_dominates_no_vertex(body):
    for side in ("left", "right"):
        assert body.weights[:, JOINT_INDEX[f"{side}_collar"]].max() < 0.6


def test_matches_anny_skinning_of_merged_rig():
    """Fixture from scripts/build_anny24.py: anny's own forward kinematics (over the merged
    24-joint chain) and its skinning (104 bones, each moved by its joint) of a T-posed Anny.
    Our joints come from our regressor, our weights from the merged asset."""
    ref = np.load(FIXTURES / "anny_reference_small.npz")
    body = load_body_model("anny24-small")
    body = dataclasses.replace(body, v_template=ref["rest_vertices"].astype(np.float32))
    _, joints = body.shape()
    assert (joints[0].numpy() - ref["rest_joints"]).__abs__().max() < 2e-3
    out = body.forward(torch.as_tensor(ref["poses"], dtype=torch.float64))
    err = np.linalg.norm(out.vertices.numpy() - ref["posed_vertices"], axis=-1)
    assert err.max() < 1e-3
    # the reference poses are far from rest (elbow bent by ~70 degrees etc.)
    assert np.linalg.norm(ref["posed_vertices"] - ref["rest_vertices"], axis=-1).max() > 0.3


def test_joint_shapedirs_move_the_rest_joints_as_the_betas_do(body):
    """J(beta) is linear in the betas, so the rest joints of any shape are the template's plus
    the joint shape directions times the betas."""
    betas = np.random.default_rng(0).normal(size=body.num_betas) * body.betas_std
    _, template = body.shape(None, torch.float64)
    _, shaped = body.shape(torch.as_tensor(betas), torch.float64)
    dirs = body.joint_shapedirs()
    assert dirs.shape == (24, 3, body.num_betas)
    expected = template[0].numpy() + np.einsum("jck,k->jc", dirs, betas)
    assert np.allclose(shaped[0].numpy(), expected, atol=1e-9)
