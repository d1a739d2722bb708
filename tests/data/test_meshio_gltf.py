"""The one glTF reader: the GLB container (JSON, accessors) and the scan reader agree on a
file, and both refuse a broken header."""

from __future__ import annotations

import struct

import numpy as np
import pytest
import trimesh

from scanimate.data.meshio import read_mesh
from scanimate.data.meshio.colour import linear_to_srgb
from scanimate.data.meshio.gltf import read_glb, read_glb_mesh
from scanimate.errors import InputError


def _coloured_box(path):
    box = trimesh.creation.box()
    rgba = np.zeros((len(box.vertices), 4), np.uint8)
    rgba[:, 0] = np.arange(len(box.vertices)) * 30
    rgba[:, 1], rgba[:, 3] = 200, 255
    box.visual.vertex_colors = rgba
    box.export(path)
    return box, rgba


def test_container_and_scan_reader_agree(tmp_path):
    box, rgba = _coloured_box(tmp_path / "c.glb")
    glb = read_glb(tmp_path / "c.glb")
    prim = glb.gltf["meshes"][0]["primitives"][0]
    positions = glb.accessor(prim["attributes"]["POSITION"])
    assert positions.shape == (len(box.vertices), 3)
    np.testing.assert_allclose(positions, box.vertices, atol=1e-6)
    vertices, faces, colors = read_glb_mesh(tmp_path / "c.glb")
    np.testing.assert_allclose(colors, linear_to_srgb(rgba[:, :3] / 255.0), atol=1e-6)
    _, _, linear = read_glb_mesh(tmp_path / "c.glb", srgb=False)
    np.testing.assert_allclose(linear, rgba[:, :3] / 255.0, atol=1e-6)
    scan = read_mesh(tmp_path / "c.glb")  # the whole scene, merged: the same box here
    np.testing.assert_allclose(scan.vertices, vertices, atol=0)
    assert np.array_equal(scan.faces, faces)
    np.testing.assert_allclose(scan.colors, colors, atol=1e-6)


def test_broken_headers_are_refused_by_both(tmp_path):
    _coloured_box(tmp_path / "c.glb")
    data = (tmp_path / "c.glb").read_bytes()
    cases = {
        "cut.glb": (data[: len(data) // 2], "truncated"),
        "v1.glb": (b"glTF" + struct.pack("<II", 1, 20) + bytes(8), "version 1"),
        "junk.glb": (b"PK\x03\x04" + bytes(40), "no glTF header"),
    }
    for name, (content, needle) in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(ValueError, match=needle):
            read_glb(tmp_path / name)
        with pytest.raises(InputError, match=f"{name}: corrupt or unreadable GLB.*{needle}"):
            read_mesh(tmp_path / name)
