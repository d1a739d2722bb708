"""Avatar.skin and Avatar.pose_mesh against closed-form references (tests/analytic.py): the
body model's own LBS, and a capsule carried rigidly by the left forearm."""

import numpy as np
import pytest
import torch
import trimesh

from scanimate.body import load_body_model
from tests.analytic import (
    ELBOW,
    RADIUS,
    NearestBodyWeights,
    analytic_avatar,
    canonical_forearm,
    capsule_sdf,
    elbow_motion,
    random_poses,
    write_capsule_subject,
)


@pytest.fixture(scope="module")
def subject(tmp_path_factory):
    return write_capsule_subject(tmp_path_factory.mktemp("capsule"), {"exact": 0.0}, 2)


@pytest.fixture(scope="module")
def avatar(subject, tmp_path_factory):
    return analytic_avatar(tmp_path_factory.mktemp("run"), subject)


def _skin_body(subject, root, hip_degrees):
    """(canonical body, avatar skinning it with the body's own weights, the body)."""
    body = load_body_model("anny24-small")
    overrides = (f"canonical.hip_degrees={hip_degrees}",)
    space = analytic_avatar(root, subject, overrides=overrides).space
    canonical = body.canonical(None, space.pose).vertices[0].numpy()
    avatar = analytic_avatar(root, subject, overrides=overrides,
                             forward_net=NearestBodyWeights(canonical, body.weights))
    return canonical, avatar, body


def _posed_body(body, pose, transl):
    out = body.forward(torch.as_tensor(pose, dtype=torch.float32)[None], None,
                       torch.as_tensor(transl, dtype=torch.float32)[None])
    return out.vertices[0].double().numpy()


def test_skin_with_the_body_weights_is_the_body_model_posed(subject, tmp_path):
    """Canonical pose = rest pose and g^c = the body's weights at its vertices: skinning the
    canonical body must give BodyModel.forward of the same pose, global rotation and
    translation included."""
    canonical, avatar, body = _skin_body(subject, tmp_path, 0)
    assert np.abs(canonical - body.v_template).max() < 1e-6
    poses, transl = random_poses(3, seed=1)
    for pose, t in zip(poses, transl, strict=True):
        skinned = avatar.skin(canonical, pose, t)
        assert np.abs(skinned - canonical).max() > 0.2  # a real motion
        assert np.abs(skinned - _posed_body(body, pose, t)).max() < 2e-5
        # weights the caller evaluated once give the same vertices; other weights do not
        weights = avatar.skinning_weights(torch.as_tensor(canonical))
        assert np.abs(avatar.skin(canonical, pose, t, weights) - skinned).max() < 1e-9
        wrong = torch.roll(weights, 1, dims=1)
        assert np.abs(avatar.skin(canonical, pose, t, wrong) - skinned).max() > 0.01


def test_skin_from_the_vitruvian_pose_is_exact_where_the_weights_move_rigidly(subject, tmp_path):
    """From the Vitruvian canonical pose, T_j = A_j(pose) A_j(canonical)^-1 re-skins exactly
    the vertices whose joints the canonical pose moves together (each leg; the rest of the
    body); vertices blending a hip with the pelvis are re-skinned only approximately."""
    canonical, avatar, body = _skin_body(subject, tmp_path, 25)
    legs = [[1, 4, 7, 10], [2, 5, 8, 11]]
    rest = [j for j in range(24) if j not in legs[0] + legs[1]]
    groups = [(body.weights[:, g].sum(1) > 1 - 1e-6) for g in (*legs, rest)]
    rigid = groups[0] | groups[1] | groups[2]
    assert 100 < (~rigid).sum() < 0.2 * len(rigid)
    poses, transl = random_poses(3, seed=1)
    for pose, t in zip(poses, transl, strict=True):
        err = np.abs(avatar.skin(canonical, pose, t) - _posed_body(body, pose, t)).max(1)
        assert err[rigid].max() < 2e-5
        assert err[~rigid].max() < 0.015  # measured up to 1 cm


def test_skin_with_a_one_hot_field_is_the_bones_rigid_motion(avatar):
    body = avatar.subject.body
    x = np.random.default_rng(0).uniform(avatar.box[0], avatar.box[1], (500, 3))
    poses, transl = random_poses(3, seed=2)
    for pose, t in zip(poses, transl, strict=True):
        rot, shift = elbow_motion(body, pose, t, avatar.space.pose)
        assert np.abs(avatar.skin(x, pose, t) - (x @ rot.T + shift)).max() < 2e-5


def test_pose_mesh_is_the_capsule_moved_with_the_forearm(avatar):
    body = avatar.subject.body
    a, b = canonical_forearm(body, avatar.space.pose)
    length = np.linalg.norm(b - a)
    poses, transl = random_poses(2, seed=3)
    for pose, t in zip(poses, transl, strict=True):
        posed = avatar.pose_mesh(pose, t, resolution=128, coarse=32)
        rot, shift = elbow_motion(body, pose, t, avatar.space.pose)
        # world vertices carried back by the reference motion lie on the canonical capsule
        back = (posed.vertices - shift) @ rot
        np.testing.assert_allclose(back, posed.canonical_vertices, atol=2e-5)
        d = capsule_sdf(torch.as_tensor(back), torch.as_tensor(a), torch.as_tensor(b), RADIUS)
        assert d.abs().max() < 1e-4  # Newton-projected onto the level set
        mesh = trimesh.Trimesh(posed.vertices, posed.faces, process=False)
        assert mesh.is_watertight
        true_area = 2 * np.pi * RADIUS * length + 4 * np.pi * RADIUS**2
        assert abs(mesh.area / true_area - 1) < 0.01
        assert abs(mesh.volume / (np.pi * RADIUS**2 * (length + 4 / 3 * RADIUS)) - 1) < 0.02
        # outward winding: each face normal points away from the (posed) forearm axis
        axis_a, axis_b = a @ rot.T + shift, b @ rot.T + shift
        centroid = mesh.triangles_center
        ab = axis_b - axis_a
        s = np.clip((centroid - axis_a) @ ab / ab.dot(ab), 0, 1)
        out = centroid - (axis_a + s[:, None] * ab)
        assert ((mesh.face_normals * out).sum(1) > 0).all()
    # the SDF saw the 92-d pose encoding of every point it was asked about
    assert {c[-1] for c in avatar.run.sdf_net.conds} == {92}


def test_capsule_weights_are_one_hot_on_the_elbow(avatar):
    w = avatar.forward_net(torch.zeros(1, 4, 3))
    assert torch.equal(w.argmax(-1), torch.full((1, 4), ELBOW)) and torch.all(w.sum(-1) == 1)
