"""Mesh reading / writing, boundary loops, atomic writes, and fuzzing of the PLY reader."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scanimate.data import meshio
from scanimate.data.meshio import Mesh, read_mesh, write_mesh
from scanimate.errors import InputError
from scanimate.utils.io import (
    atomic_save_npz,
    atomic_write,
    atomic_write_json,
    atomic_write_text,
)
from tests.data.conftest import icosphere

ASCII_PLY = """ply
format ascii 1.0
element vertex 4
property float x
property float y
property float z
property {ctype} red
property {ctype} green
property {ctype} blue
element face 1
property list uchar int vertex_indices
end_header
0 0 0 {c0}
1 0 0 {c1}
1 1 0 {c0}
0 1 0 {c1}
4 0 1 2 3
"""


def sphere_mesh(colors=True, normals=True) -> Mesh:
    tm = icosphere(subdivisions=2)
    rng = np.random.default_rng(1)
    return Mesh(
        tm.vertices,
        tm.faces,
        rng.random((len(tm.vertices), 3)) if colors else None,
        tm.vertex_normals if normals else None,
    )


@pytest.mark.parametrize("name,binary", [("m.ply", True), ("m.ply", False), ("m.obj", True)])
def test_roundtrip(tmp_path, name, binary):
    mesh = sphere_mesh()
    write_mesh(tmp_path / name, mesh, binary=binary)
    back = read_mesh(tmp_path / name)
    assert back.vertices.dtype == np.float64 and back.faces.dtype == np.int64
    assert back.colors.dtype == np.float32
    np.testing.assert_allclose(back.vertices, mesh.vertices, atol=1e-12)
    np.testing.assert_array_equal(back.faces, mesh.faces)
    np.testing.assert_allclose(back.colors, mesh.colors, atol=1 / 255 + 1e-6)
    np.testing.assert_allclose(back.normals, mesh.normals, atol=1e-6)


@pytest.mark.parametrize("name", ["m.ply", "m.obj"])
def test_roundtrip_plain(tmp_path, name):
    mesh = sphere_mesh(colors=False, normals=False)
    write_mesh(tmp_path / name, mesh)
    back = read_mesh(tmp_path / name)
    assert back.colors is None and back.normals is None
    assert back.n_vertices == mesh.n_vertices and back.n_faces == mesh.n_faces


@pytest.mark.parametrize(
    "ctype,c0,c1,expected",
    [("uchar", "255 0 0", "0 0 51", [1.0, 0.0, 0.0]), ("float", "1 0 0", "0 0 0.2", [1, 0, 0])],
)
def test_colours_to_float(tmp_path, ctype, c0, c1, expected):
    path = tmp_path / "c.ply"
    path.write_text(ASCII_PLY.format(ctype=ctype, c0=c0, c1=c1))
    mesh = read_mesh(path)
    assert mesh.colors.dtype == np.float32
    np.testing.assert_allclose(mesh.colors[0], expected, atol=1e-6)
    np.testing.assert_allclose(mesh.colors[1], [0, 0, 0.2], atol=1e-6)
    assert mesh.n_faces == 2  # the quad is triangulated
    assert mesh.face_areas().sum() == pytest.approx(1.0)


def test_trimesh_conversion_keeps_vertices():
    tm = icosphere()
    verts = np.concatenate([tm.vertices, tm.vertices[:1]])  # a duplicate, unreferenced vertex
    mesh = Mesh(verts, tm.faces, np.ones((len(verts), 3)))
    out = mesh.to_trimesh()
    assert len(out.vertices) == len(verts) and len(out.faces) == len(tm.faces)
    back = Mesh.from_trimesh(out)
    np.testing.assert_allclose(back.vertices, verts)
    np.testing.assert_allclose(back.colors, 1.0)
    assert mesh.scaled(2.0).diagonal() == pytest.approx(2 * mesh.diagonal())


def test_boundary_loops():
    mesh = icosphere(subdivisions=2)
    faces = mesh.faces

    def loops(f):
        return Mesh(mesh.vertices, f).boundary_loops()

    assert loops(faces) == 0
    assert loops(faces[1:]) == 1
    # two faces far apart -> two holes
    far = int(np.argmax(mesh.triangles_center @ mesh.triangles_center[0]))
    near_opposite = int(np.argmin(mesh.triangles_center @ mesh.triangles_center[0]))
    keep = np.setdiff1d(np.arange(len(faces)), [far, near_opposite])
    assert loops(faces[keep]) == 2


@pytest.mark.parametrize(
    "name,content,needle",
    [
        ("missing.ply", None, "not found"),
        ("m.fbx", b"solid x", "unsupported"),
        ("m.stl", b"solid x", "no vertex"),
        ("empty.ply", b"", "empty"),
        ("junk.ply", b"\x00\x01garbage", "corrupt"),
        ("noend.ply", b"ply\nformat ascii 1.0\nelement vertex 1\n", "end_header"),
        ("huge.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999999\n"
         b"property float x\nproperty float y\nproperty float z\nend_header\n\x00", "truncated"),
        ("badidx.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "corrupt"),
    ],
)
def test_read_errors(tmp_path, name, content, needle):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(InputError, match=needle) as info:
        read_mesh(path)
    assert name in str(info.value) and "\n" not in str(info.value)


def test_read_directory_and_truncated_binary(tmp_path):
    (tmp_path / "d.ply").mkdir()
    with pytest.raises(InputError, match="directory"):
        read_mesh(tmp_path / "d.ply")
    write_mesh(tmp_path / "t.ply", sphere_mesh())
    data = (tmp_path / "t.ply").read_bytes()
    (tmp_path / "t.ply").write_bytes(data[: len(data) - 50])
    with pytest.raises(InputError, match="t.ply"):
        read_mesh(tmp_path / "t.ply")


def test_write_unsupported_suffix(tmp_path):
    with pytest.raises(InputError, match="m.stl"):
        write_mesh(tmp_path / "m.stl", sphere_mesh())


@pytest.mark.parametrize("name", ["m.fbx", "m.ply.bak", "noext", "m.3ds"])
def test_dispatch_refuses_unknown_suffixes_in_one_line(tmp_path, name):
    path = tmp_path / name
    write_mesh(tmp_path / "m.ply", sphere_mesh())
    path.write_bytes((tmp_path / "m.ply").read_bytes())  # a valid PLY under another name
    with pytest.raises(InputError, match="unsupported mesh format") as info:
        read_mesh(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    assert all(suffix in message for suffix in meshio.READ_SUFFIXES)
    with pytest.raises(InputError, match="cannot write mesh format") as info:
        write_mesh(path, sphere_mesh())
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_dispatch_goes_by_suffix_in_any_case(tmp_path):
    mesh = sphere_mesh(normals=False)
    write_mesh(tmp_path / "m.PLY", mesh)
    assert (tmp_path / "m.PLY").read_bytes().startswith(b"ply")
    np.testing.assert_allclose(read_mesh(tmp_path / "m.PLY").vertices, mesh.vertices)
    write_mesh(tmp_path / "m.Obj", mesh)
    assert b"\nf " in (tmp_path / "m.Obj").read_bytes()
    # the suffix, not the content, picks the reader: an OBJ's text read as a PLY
    (tmp_path / "obj.ply").write_bytes((tmp_path / "m.Obj").read_bytes())
    with pytest.raises(InputError, match="corrupt or unreadable PLY file"):
        read_mesh(tmp_path / "obj.ply")
    assert sorted(meshio._READERS) == sorted(meshio.READ_SUFFIXES)


def test_atomic_write_failure_leaves_destination(tmp_path, monkeypatch):
    dest = tmp_path / "scan.ply"
    write_mesh(dest, sphere_mesh(colors=False))
    before = dest.read_bytes()

    def half_then_crash(handle, mesh, binary, positions="double"):
        handle.write(b"ply\nformat binary_little_endian 1.0\n")
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(meshio.ply, "_write_ply", half_then_crash)
    with pytest.raises(RuntimeError, match="disk on fire"):
        write_mesh(dest, sphere_mesh())
    assert dest.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["scan.ply"]
    # a new destination stays absent
    with pytest.raises(RuntimeError):
        write_mesh(tmp_path / "new.ply", sphere_mesh())
    assert sorted(os.listdir(tmp_path)) == ["scan.ply"]


def test_float_positions_halve_the_vertex_bytes(tmp_path):
    mesh = sphere_mesh()
    write_mesh(tmp_path / "d.ply", mesh)
    write_mesh(tmp_path / "f.ply", mesh, positions="float")
    write_mesh(tmp_path / "fa.ply", mesh, binary=False, positions="float")
    header = (tmp_path / "f.ply").read_bytes().split(b"end_header")[0]
    assert b"property float x" in header and b"double" not in header
    saved = (tmp_path / "d.ply").stat().st_size - (tmp_path / "f.ply").stat().st_size
    assert saved == 12 * mesh.n_vertices + 3  # and "double" -> "float" in three header lines
    for name in ("f.ply", "fa.ply"):
        back = read_mesh(tmp_path / name)
        assert np.array_equal(back.vertices, mesh.vertices.astype(np.float32))
        assert np.array_equal(back.faces, mesh.faces)
    with pytest.raises(ValueError, match="positions"):
        write_mesh(tmp_path / "x.ply", mesh, positions="half")


def test_atomic_helpers(tmp_path):
    atomic_write_json(tmp_path / "a" / "x.json", {"v": np.arange(3), "f": np.float32(0.5)})
    assert json.loads((tmp_path / "a" / "x.json").read_text()) == {"v": [0, 1, 2], "f": 0.5}
    atomic_write_text(tmp_path / "t.txt", "hello\n")
    assert (tmp_path / "t.txt").read_text() == "hello\n"
    atomic_save_npz(tmp_path / "z.npz", {"a": np.ones(3)}, b=np.zeros(2))
    with np.load(tmp_path / "z.npz") as z:
        assert sorted(z.files) == ["a", "b"]
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]
    with pytest.raises(ValueError), atomic_write(tmp_path / "t.txt", "w") as handle:
        handle.write("partial")
        raise ValueError("boom")
    assert (tmp_path / "t.txt").read_text() == "hello\n"
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


# ------------------------------------------------------------------------------------ fuzzing


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module")
def valid_plys(fuzz_dir):
    out = []
    for binary in (True, False):
        path = fuzz_dir / f"valid_{binary}.ply"
        write_mesh(path, sphere_mesh(), binary=binary)
        out.append(path.read_bytes())
    return out


def _read_or_input_error(path, data: bytes) -> None:
    path.write_bytes(data)
    try:
        mesh = read_mesh(path)
    except InputError as exc:
        assert "\n" not in str(exc) and path.name in str(exc)
        return
    assert isinstance(mesh, Mesh)
    assert mesh.vertices.shape[1] == 3 and mesh.faces.shape[1] == 3


FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


@FUZZ
@given(data=st.binary(max_size=400),
       suffix=st.sampled_from([".ply", ".obj", ".glb", ".stl"]))
def test_fuzz_random_bytes(fuzz_dir, data, suffix):
    _read_or_input_error(fuzz_dir / f"random{suffix}", data)


@FUZZ
@given(
    which=st.integers(0, 1),
    edits=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)), min_size=1, max_size=6),
    cut=st.floats(0.05, 1.0),
    header_bytes=st.booleans(),
)
def test_fuzz_mutated_ply(fuzz_dir, valid_plys, which, edits, cut, header_bytes):
    data = bytearray(valid_plys[which])
    span = data.index(b"end_header") + 11 if header_bytes else len(data)
    for pos, value in edits:
        data[min(int(pos * span), len(data) - 1)] = value
    _read_or_input_error(fuzz_dir / "mutated.ply", bytes(data[: max(1, int(cut * len(data)))]))
