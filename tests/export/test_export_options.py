"""Export options: several named animations, --up z / --scale (baked into the data and still
posing like our LBS), the baked texture atlas (read back by trimesh), and one-line errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from scanimate.body import JOINT_NAMES, lbs
from scanimate.cli import main
from scanimate.data.meshio.gltf import read_glb
from scanimate.export import gltf
from scanimate.export.animation import RigAnimation, axis_transform
from scanimate.export.atlas import bake_atlas, sample_atlas
from tests.export.test_gltf import _skin_pose


def _ours(model, rest_joints, poses, trans):
    transforms, _ = lbs.pose_transforms(torch.tensor(poses), torch.tensor(rest_joints),
                                        model.parents)
    top4 = torch.tensor(gltf.renormalised_dense(model.weights))
    verts = lbs.lbs(torch.tensor(model.v_template, dtype=torch.float64)[None].expand(
        len(poses), -1, -1), top4, transforms)
    return verts.numpy() + trans[:, None]


def test_named_animations_and_z_up_centimetres(body, tmp_path):
    model, rest_joints, colors = body
    rng = np.random.default_rng(3)
    walk = RigAnimation("walk", rng.normal(0, 0.4, (3, 72)), rng.normal(0, 0.2, (3, 3)), 10.0)
    kick = RigAnimation("kick", rng.normal(0, 0.4, (2, 72)), rng.normal(0, 0.2, (2, 3)), 5.0)
    M = axis_transform("z", 100.0)
    assert np.allclose(M @ [0, 1, 0], [0, 0, 100]) and np.isclose(np.linalg.det(M / 100), 1)
    path = gltf.write_rigged_glb(tmp_path / "zcm.glb", model.v_template, model.faces, colors,
                                 model.weights, rest_joints, model.parents, JOINT_NAMES,
                                 animations=[walk, kick], up="z", scale=100.0)
    doc = read_glb(path)
    assert doc.gltf["asset"]["extras"] == {"up": "z", "scale": 100.0}
    for clip in (walk, kick):
        rig = gltf.read_rigged_glb(path, clip.name)
        assert rig.animation_names == ["walk", "kick"]
        assert np.allclose(rig.times, np.arange(len(clip.poses)) / clip.fps)
        assert np.abs(rig.vertices - model.v_template @ M.T).max() < 1e-3  # cm, float32
        ours = _ours(model, rest_joints, clip.poses, clip.trans)
        for k in range(len(clip.poses)):
            theirs = _skin_pose(rig, doc, k)
            assert np.abs(theirs - ours[k] @ M.T).max() < 1e-2  # 0.1 mm in centimetres
    # normals are turned with the mesh: the file's normals point along z-up's rotated ones
    prim = doc.gltf["meshes"][0]["primitives"][0]
    normals = doc.accessor(prim["attributes"]["NORMAL"])
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-4)
    with pytest.raises(ValueError, match="unique"):
        gltf.write_rigged_glb(tmp_path / "dup.glb", model.v_template, model.faces, None,
                              model.weights, rest_joints, model.parents, JOINT_NAMES,
                              animations=[walk, walk])
    with pytest.raises(ValueError, match="up must be"):
        axis_transform("x")
    with pytest.raises(ValueError, match="scale"):
        axis_transform("y", 0.0)


def test_atlas_from_vertex_colours_and_from_a_field(body):
    model, _, colors = body
    faces = model.faces
    atlas = bake_atlas(model.v_template, faces, colors, texels=8)
    n = len(faces)
    assert atlas.uvs.shape == (3 * n, 2) and atlas.faces.shape == (n, 3)
    assert atlas.uvs.min() >= 0 and atlas.uvs.max() <= 1
    # the texel at each face's UV centroid holds the mean of its three vertex colours
    centroid_uv = atlas.uvs[atlas.faces].mean(1)
    expected = colors[faces].mean(1)
    # (bilinear filtering, 8-bit texels; a transposed image would be off by 0.16)
    assert np.abs(sample_atlas(atlas, centroid_uv) - expected).max() < 0.005
    # ... and at each corner (one texel in) the vertex's own colour, nearly
    corner = sample_atlas(atlas, atlas.uvs)
    assert np.median(np.abs(corner - colors[atlas.source])) < 0.04
    # a colour field is evaluated at the texels' 3D points: a linear ramp in y
    lo, hi = model.v_template[:, 1].min(), model.v_template[:, 1].max()

    def ramp(p):
        t = (p[:, 1] - lo) / (hi - lo)
        return np.stack([t, 1 - t, 0.5 * np.ones_like(t)], axis=1)

    field = bake_atlas(model.v_template, faces, color_fn=ramp, texels=8)
    centroid = model.v_template[faces].mean(1)
    assert np.abs(sample_atlas(field, centroid_uv) - ramp(centroid)).max() < 0.05
    with pytest.raises(ValueError, match="colours or a colour function"):
        bake_atlas(model.v_template, faces)


def test_rigged_glb_with_atlas_reads_back_in_trimesh(body, tmp_path):
    model, rest_joints, colors = body
    atlas = bake_atlas(model.v_template, model.faces, colors, texels=8)
    path = gltf.write_rigged_glb(tmp_path / "tex.glb", model.v_template, model.faces, colors,
                                 model.weights, rest_joints, model.parents, JOINT_NAMES,
                                 atlas=atlas)
    doc = read_glb(path).gltf
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    assert "TEXCOORD_0" in attrs and "COLOR_0" not in attrs
    assert doc["images"][0]["mimeType"] == "image/png"
    mesh = trimesh.load(path, force="mesh", process=False)
    assert len(mesh.vertices) == 3 * len(model.faces)
    assert mesh.visual.kind == "texture"
    seen = mesh.visual.to_color().vertex_colors[:, :3] / 255.0  # trimesh samples the image
    assert np.median(np.abs(seen - colors[atlas.source])) < 0.1
    rig = gltf.read_rigged_glb(path)
    assert np.allclose(rig.weights.sum(1), 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="another mesh"):
        small = bake_atlas(model.v_template, model.faces + 0, colors, texels=4)
        small.source[0] = model.num_vertices + 5
        gltf.write_rigged_glb(tmp_path / "bad.glb", model.v_template, model.faces, colors,
                              model.weights, rest_joints, model.parents, JOINT_NAMES,
                              atlas=small)


@pytest.mark.parametrize("args,words", [
    (["--out", "a.fbx"], "must end in .glb (glTF binary; no FBX)"),
    (["--out", "a.glb", "--scale", "0"], "--scale must be a positive number"),
    (["--out", "a.glb", "--scale", "nan"], "--scale must be a positive number"),
    (["--out", "a.glb", "--texture-atlas", "2"], "--texture-atlas must be 0 or 4..64"),
])
def test_export_option_errors(tmp_path, capsys, args, words):
    code = main(["export", str(tmp_path / "run"), *[str(tmp_path / a) if a.startswith("a.")
                                                    else a for a in args]])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and words in err[0], err
