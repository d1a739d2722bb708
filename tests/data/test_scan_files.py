"""Real scan formats: textured OBJ (per-corner UVs), GLB / glTF, STL; units and up axis."""

from __future__ import annotations

import struct
import warnings

import numpy as np
import pytest
import torch
import trimesh
from PIL import Image

from scanimate.data.meshio import MeshWarning, linear_to_srgb, read_mesh, sample_texture
from scanimate.data.units import detect_units, detect_up_axis, rotation_to_y_up
from scanimate.errors import InputError

# 2 x 2 texture: top row red, green; bottom row blue, white (as an image, row 0 on top)
TEXTURE = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)
RED, GREEN, BLUE, WHITE = (np.array(c, float) for c in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]))

# a quad, two triangles; vertex 1 (OBJ index 1) has a different UV in each triangle (a seam):
# pixel centres: (0.25, 0.75) red, (0.75, 0.75) green, (0.25, 0.25) blue, (0.75, 0.25) white
QUAD_OBJ = """mtllib scan.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0.25 0.75
vt 0.75 0.75
vt 0.25 0.25
vt 0.75 0.25
vt 0.5 0.75
usemtl skin
f 1/1 2/2 3/4
f 1/3 3/4 4/5
"""


def write_textured_obj(folder, image="tex.png", write_image=True):
    (folder / "scan.obj").write_text(QUAD_OBJ)
    (folder / "scan.mtl").write_text(f"newmtl skin\nKd 1 1 1\nmap_Kd {image}\n")
    if write_image:
        Image.fromarray(TEXTURE).save(folder / image)
    return folder / "scan.obj"


def test_textured_obj_per_corner_uvs(tmp_path):
    mesh = read_mesh(write_textured_obj(tmp_path))
    assert mesh.n_vertices == 4 and mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    expected = np.stack([
        (RED + BLUE) / 2,  # corner samples red (face 1) and blue (face 2): a seam, mean
        GREEN,
        WHITE,  # both corners white
        (RED + GREEN) / 2,  # uv (0.5, 0.75): halfway between the top-row pixel centres
    ])
    np.testing.assert_allclose(mesh.colors, expected, atol=1e-6)


def test_sample_texture_bilinear_and_wrap():
    image = TEXTURE.astype(float) / 255
    uv = np.array([[0.25, 0.75], [0.5, 0.5], [1.25, 0.75], [0.0, 1.0]])
    out = sample_texture(image, uv)
    np.testing.assert_allclose(out[0], RED)
    np.testing.assert_allclose(out[1], (RED + GREEN + BLUE + WHITE) / 4)
    np.testing.assert_allclose(out[2], RED)  # u = 1.25 wraps to 0.25
    np.testing.assert_allclose(out[3], RED)  # the corner holds the edge pixel


def test_obj_missing_image_warns_and_reads_without_colour(tmp_path):
    path = write_textured_obj(tmp_path, image="nothere.png", write_image=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mesh = read_mesh(path)
    assert mesh.colors is None and mesh.n_faces == 2
    messages = [str(w.message) for w in caught if issubclass(w.category, MeshWarning)]
    assert len(messages) == 1 and "nothere.png" in messages[0] and "scan.obj" in messages[0]
    assert "\n" not in messages[0]


def test_obj_missing_mtl_warns(tmp_path):
    (tmp_path / "scan.obj").write_text(QUAD_OBJ)
    with pytest.warns(MeshWarning, match="scan.mtl"):
        assert read_mesh(tmp_path / "scan.obj").colors is None


def test_plain_obj_unchanged(tmp_path):
    (tmp_path / "p.obj").write_text("v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\n")
    mesh = read_mesh(tmp_path / "p.obj")
    np.testing.assert_allclose(mesh.colors, np.eye(3))


def box_with_colors():
    box = trimesh.creation.box()  # 8 vertices, 12 faces
    rgba = np.zeros((8, 4), np.uint8)
    rgba[:, 0] = np.arange(8) * 30
    rgba[:, 1], rgba[:, 3] = 200, 255
    box.visual.vertex_colors = rgba
    return box, rgba


def test_glb_vertex_colours_are_linear(tmp_path):
    box, rgba = box_with_colors()
    box.export(tmp_path / "c.glb")
    mesh = read_mesh(tmp_path / "c.glb")
    assert mesh.n_vertices == 8 and mesh.n_faces == 12
    np.testing.assert_allclose(mesh.vertices, box.vertices, atol=1e-7)
    np.testing.assert_allclose(mesh.colors, linear_to_srgb(rgba[:, :3] / 255.0), atol=1e-6)


def test_glb_node_transform_applied(tmp_path):
    box, _ = box_with_colors()
    scene = trimesh.Scene()
    shift = np.eye(4)
    shift[:3, 3] = (0, 0, 5)
    scene.add_geometry(box, transform=shift)
    scene.export(tmp_path / "s.glb")
    mesh = read_mesh(tmp_path / "s.glb")
    np.testing.assert_allclose(mesh.vertices.mean(axis=0), (0, 0, 5), atol=1e-6)


def test_glb_texture_merges_seam_vertices(tmp_path):
    textured = trimesh.load(write_textured_obj(tmp_path), process=False)
    assert len(textured.vertices) == 5  # trimesh splits the seam vertex (and reorders)
    textured.export(tmp_path / "t.glb")
    mesh = read_mesh(tmp_path / "t.glb")
    assert mesh.n_vertices == 4 and mesh.n_faces == 2  # merged back at the seam
    obj = read_mesh(tmp_path / "scan.obj")
    order = [int(np.argmin(np.linalg.norm(obj.vertices - p, axis=1))) for p in mesh.vertices]
    np.testing.assert_allclose(mesh.colors, obj.colors[order], atol=1e-6)


def test_stl_vertices_merged(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=1)
    sphere.export(tmp_path / "s.stl")
    mesh = read_mesh(tmp_path / "s.stl")
    assert (mesh.n_vertices, mesh.n_faces) == (42, 80)
    assert mesh.boundary_loops() == 0 and mesh.colors is None


def test_truncated_glb(tmp_path):
    box, _ = box_with_colors()
    box.export(tmp_path / "c.glb")
    data = (tmp_path / "c.glb").read_bytes()
    (tmp_path / "cut.glb").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="truncated") as info:
        read_mesh(tmp_path / "cut.glb")
    assert "cut.glb" in str(info.value) and "\n" not in str(info.value)
    # a header that claims the right length over a broken JSON chunk
    bad = bytearray(data)
    bad[20:24] = b"{{{{"
    (tmp_path / "bad.glb").write_bytes(bytes(bad))
    with pytest.raises(InputError, match="bad.glb: corrupt or unreadable GLB"):
        read_mesh(tmp_path / "bad.glb")
    (tmp_path / "v1.glb").write_bytes(b"glTF" + struct.pack("<II", 1, 20) + bytes(8))
    with pytest.raises(InputError, match="version 1"):
        read_mesh(tmp_path / "v1.glb")


def test_glb_without_faces_reads_as_zero_faces(tmp_path):
    cloud = trimesh.PointCloud(np.random.default_rng(0).random((10, 3)))
    trimesh.Scene(cloud).export(tmp_path / "points.glb")
    mesh = read_mesh(tmp_path / "points.glb")
    assert mesh.n_faces == 0


# ---------------------------------------------------------------------------- units, up axis


@pytest.fixture(scope="module")
def bodies():
    from scanimate.body import load_body_model

    body = load_body_model("anny24-small")
    arms_down = np.zeros(72)
    arms_down[16 * 3 + 2], arms_down[17 * 3 + 2] = -1.2, 1.2
    out = {}
    for name, pose in (("tpose", np.zeros(72)), ("arms_down", arms_down)):
        posed = body.forward(torch.as_tensor(pose, dtype=torch.float32)[None])
        out[name] = posed.vertices[0].double().numpy()
    turn = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # T-pose arms along the depth axis
    out["tpose_turned"] = out["tpose"] @ turn.T
    return out, body.faces


@pytest.mark.parametrize("up", ["y", "z", "-y", "-z"])
@pytest.mark.parametrize("unit,scale", [("m", 1.0), ("cm", 100.0), ("mm", 1000.0)])
def test_detect_units_and_up_axis(bodies, up, unit, scale):
    meshes, faces = bodies
    for name, v in meshes.items():
        raw = (v @ rotation_to_y_up(up)) * scale  # rotate y-up to `up`, then scale
        assert detect_up_axis(raw, faces) == up, name
        assert detect_up_axis(raw) == up, name
        assert detect_units(raw) == (unit, 1.0 / scale), name
        assert detect_units(raw, up=up) == (unit, 1.0 / scale), name
        back = raw @ rotation_to_y_up(up).T / scale
        np.testing.assert_allclose(back, v, atol=1e-9)


def test_rotations_are_proper():
    for up, vector in (("y", [0, 1, 0]), ("z", [0, 0, 1]), ("-y", [0, -1, 0]),
                       ("-z", [0, 0, -1])):
        rot = rotation_to_y_up(up)
        np.testing.assert_allclose(rot @ vector, [0, 1, 0])
        assert np.isclose(np.linalg.det(rot), 1.0)
    with pytest.raises(ValueError):
        rotation_to_y_up("x")


def test_detect_units_out_of_range():
    tiny = np.array([[0, 0, 0], [0, 0.6, 0]])  # a 0.6 m object stays metres
    assert detect_units(tiny) == ("m", 1.0)
    assert detect_units(tiny * 5000)[0] == "mm"  # 3,000 units: nearest is mm (3 m)
    with pytest.raises(ValueError):
        detect_units(np.zeros((3, 3)))
