"""GLB export: colours, mesh sequences and the skinned avatar, read back independently."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from scanimate.body import JOINT_NAMES, lbs
from scanimate.data.meshio.gltf import read_glb
from scanimate.export import gltf
from scanimate.export.glb import node_matrix


def _trimesh_colors(path) -> np.ndarray:
    mesh = trimesh.load(path, force="mesh", process=False, skip_materials=True)
    return mesh, mesh.visual.vertex_colors[:, :3] / 255.0


def test_glb_colours_and_vertices(body, tmp_path):
    model, _, colors = body
    path = gltf.write_glb(tmp_path / "a.glb", model.v_template, model.faces, colors)
    doc = read_glb(path).gltf
    assert "COLOR_0" in doc["meshes"][0]["primitives"][0]["attributes"]
    mesh, stored = _trimesh_colors(path)
    assert np.allclose(mesh.vertices, model.v_template, atol=1e-6)
    assert np.array_equal(mesh.faces, model.faces)
    # glTF's COLOR_0 is linear: sRGB colours are linearised on writing ...
    assert np.abs(stored - gltf.srgb_to_linear(colors)).max() <= 1 / 255
    # ... and our reader turns them back
    v, f, c = gltf.read_glb_mesh(path)
    assert np.abs(c - colors).max() < 1e-5 and np.array_equal(f, model.faces)
    raw = gltf.write_glb(tmp_path / "raw.glb", model.v_template, model.faces, colors, srgb=False)
    assert np.abs(_trimesh_colors(raw)[1] - colors).max() <= 1 / 255


def _frames(model, rest_joints, colors, n, seed=1):
    rng = np.random.default_rng(seed)
    poses = rng.normal(0.0, 0.3, (n, 72))
    transforms, _ = lbs.pose_transforms(torch.tensor(poses), torch.tensor(rest_joints),
                                        model.parents)
    weights = torch.tensor(model.weights, dtype=torch.float64)
    verts = lbs.lbs(torch.tensor(model.v_template, dtype=torch.float64), weights, transforms)
    return [(v.numpy(), model.faces, colors) for v in verts]


def test_animated_glb_morph_targets(body, tmp_path):
    model, rest_joints, colors = body
    frames = _frames(model, rest_joints, colors, 4)
    path = tmp_path / "seq.glb"
    assert gltf.write_animated_glb(path, frames, fps=8) == "morph"
    glb = read_glb(path)
    prim = glb.gltf["meshes"][0]["primitives"][0]
    base = glb.accessor(prim["attributes"]["POSITION"])
    assert len(prim["targets"]) == 3
    for k, (v, _, _) in enumerate(frames[1:]):
        delta = glb.accessor(prim["targets"][k]["POSITION"])
        assert np.abs(base + delta - v).max() < 1e-5
    sampler = glb.gltf["animations"][0]["samplers"][0]
    times = glb.accessor(sampler["input"])
    weights = glb.accessor(sampler["output"]).reshape(4, 3)
    assert np.allclose(times, np.arange(4) / 8)
    assert np.array_equal(weights, np.vstack([np.zeros(3), np.eye(3)]))
    loaded = trimesh.load(path, process=False)
    assert sum(len(g.vertices) for g in loaded.geometry.values()) == model.num_vertices


def test_animated_glb_nodes_for_changing_topology(body, tmp_path):
    model, rest_joints, colors = body
    frames = _frames(model, rest_joints, colors, 3)
    frames[1] = (frames[1][0], frames[1][1][:-10], None)  # a different topology
    path = tmp_path / "nodes.glb"
    assert gltf.write_animated_glb(path, frames, fps=5) == "nodes"
    glb = read_glb(path)
    animation = glb.gltf["animations"][0]
    shown = np.zeros((3, 3))  # shown[node, key frame]
    for channel in animation["channels"]:
        sampler = animation["samplers"][channel["sampler"]]
        assert sampler["interpolation"] == "STEP" and channel["target"]["path"] == "scale"
        times = np.round(glb.accessor(sampler["input"]) * 5).astype(int)
        scales = glb.accessor(sampler["output"])[:, 0]
        for t in range(3):  # STEP: the last key at or before t holds
            shown[channel["target"]["node"], t] = scales[times <= t][-1]
    assert np.array_equal(shown, np.eye(3))
    for k in range(3):
        v, f, _ = gltf.read_glb_mesh(path, mesh=k)
        assert np.abs(v - frames[k][0]).max() < 1e-6 and np.array_equal(f, frames[k][1])


def _skin_pose(rig: gltf.RiggedGlb, glb, frame: int) -> np.ndarray:
    """Pose the file's own skin: sum_i w_i jointWorld_i inverseBind_i applied to the vertex."""
    nodes, skin = glb.gltf["nodes"], glb.gltf["skins"][0]
    world = np.zeros((len(skin["joints"]), 4, 4))
    for j, node_id in enumerate(skin["joints"]):
        node = dict(nodes[node_id], rotation=list(rig.rotations[frame, j]))
        if j == 0 and rig.root_translation is not None:
            node["translation"] = list(rig.root_translation[frame])
        local = node_matrix(node)
        world[j] = local if rig.parents[j] < 0 else world[rig.parents[j]] @ local
    blended = np.einsum("vj,jab->vab", rig.weights, world @ rig.inverse_bind)
    return (blended[:, :3, :3] @ rig.vertices[..., None])[..., 0] + blended[:, :3, 3]


def test_rigged_glb_poses_like_our_lbs(body, tmp_path):
    model, rest_joints, colors = body
    rng = np.random.default_rng(2)
    poses, trans = rng.normal(0.0, 0.5, (2, 72)), rng.normal(0.0, 0.3, (2, 3))
    path = gltf.write_rigged_glb(tmp_path / "rig.glb", model.v_template, model.faces, colors,
                                 model.weights, rest_joints, model.parents, JOINT_NAMES,
                                 poses=poses, trans=trans, fps=10)
    rig = gltf.read_rigged_glb(path)
    assert len(rig.joint_names) == 24 and rig.joint_names == list(JOINT_NAMES)
    assert np.array_equal(rig.parents, model.parents)
    assert np.abs(rig.weights.sum(1) - 1).max() < 1e-6
    assert (np.count_nonzero(rig.weights, axis=1) <= 4).all()
    assert np.abs(rig.rest_joints - rest_joints).max() < 1e-6
    assert np.allclose(rig.inverse_bind[:, :3, 3], -rest_joints, atol=1e-6)
    assert np.abs(rig.colors - colors).max() < 1e-5
    assert np.allclose(rig.times, [0.0, 0.1])
    glb = read_glb(path)
    top4 = torch.tensor(gltf.renormalised_dense(model.weights))
    for frame in range(2):
        transforms, _ = lbs.pose_transforms(torch.tensor(poses[frame:frame + 1]),
                                            torch.tensor(rest_joints), model.parents)
        ours = lbs.lbs(torch.tensor(model.v_template, dtype=torch.float64), top4, transforms)
        ours = ours[0].numpy() + trans[frame]
        assert np.abs(_skin_pose(rig, glb, frame) - ours).max() < 1e-4
    # the top-4 weights are what the file holds
    assert np.abs(rig.weights - top4.numpy()).max() < 1e-6


def test_rigged_glb_without_animation_and_bad_input(body, tmp_path):
    model, rest_joints, _ = body
    path = gltf.write_rigged_glb(tmp_path / "rest.glb", model.v_template, model.faces, None,
                                 model.weights, rest_joints, model.parents, JOINT_NAMES)
    rig = gltf.read_rigged_glb(path)
    assert rig.times is None and rig.colors is None
    scene = trimesh.load(path, process=False)
    assert len(scene.geometry) == 1
    with pytest.raises(ValueError, match="weights"):
        gltf.write_rigged_glb(tmp_path / "bad.glb", model.v_template, model.faces, None,
                              model.weights[:, :10], rest_joints, model.parents, JOINT_NAMES)
    assert not (tmp_path / "bad.glb").exists()


def test_top_weights_renormalise():
    weights = np.array([[0.5, 0.2, 0.1, 0.1, 0.1], [0.0, 0.0, 0.0, 0.0, 0.0]])
    order, values = gltf.top_weights(weights)
    assert order[0, 0] == 0 and np.isclose(values[0].sum(), 1.0)
    assert np.isclose(values[0, 0], 0.5 / 0.9)
    assert values[1].tolist() == [1.0, 0.0, 0.0, 0.0]
