"""The compact .npz mesh: read back as written (float32 positions, uint8 colours), packed
exactly and small, refused with one line when broken, and taken for a scan only as
``<id>.mesh.npz``."""

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from scanimate.data.meshio import (
    READ_SUFFIXES,
    Mesh,
    pack_faces,
    pack_positions,
    read_mesh,
    scan_stem,
    unpack_faces,
    unpack_positions,
    write_mesh,
)
from scanimate.errors import InputError


def test_a_mesh_written_as_arrays_reads_back_to_float32_and_uint8(tmp_path):
    rng = np.random.default_rng(0)
    mesh = Mesh(rng.uniform(-1, 1, (50, 3)), rng.integers(0, 50, (80, 3)),
                rng.uniform(0, 1, (50, 3)))
    write_mesh(tmp_path / "m.npz", mesh)
    back = read_mesh(tmp_path / "m.npz")
    assert np.array_equal(back.faces, mesh.faces)
    assert np.array_equal(back.vertices, mesh.vertices.astype(np.float32).astype(np.float64))
    assert np.abs(back.colors - mesh.colors).max() <= 0.5 / 255 + 1e-7
    write_mesh(tmp_path / "plain.npz", Mesh(mesh.vertices, mesh.faces))
    assert read_mesh(tmp_path / "plain.npz").colors is None
    with np.load(tmp_path / "m.npz") as data:  # the stored types
        assert sorted(data.files) == ["color_planes", "face_steps", "vertex_bytes"]
        assert data["vertex_bytes"].dtype == np.uint8 and data["face_steps"].dtype == np.int32
        assert data["color_planes"].dtype == np.uint8
    assert ".npz" not in READ_SUFFIXES  # a scan folder's .npz is a body fit, not a scan


def test_arrays_written_before_the_packing_still_read(tmp_path):
    rng = np.random.default_rng(4)
    v, f = rng.uniform(-1, 1, (30, 3)).astype(np.float32), rng.integers(0, 30, (40, 3))
    c = rng.integers(0, 256, (30, 3)).astype(np.uint8)
    np.savez_compressed(tmp_path / "old.npz", vertices=v, faces=f.astype(np.int32), colors=c)
    back = read_mesh(tmp_path / "old.npz")
    assert np.array_equal(back.vertices, v.astype(np.float64))
    assert np.array_equal(back.faces, f)
    assert np.array_equal(np.round(back.colors * 255).astype(np.uint8), c)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 200), st.integers(0, 300), st.integers(0, 2**32 - 1))
def test_packing_is_exact_for_float32_positions_and_any_face_order(n_vertices, n_faces, seed):
    rng = np.random.default_rng(seed)
    v = (rng.standard_normal((n_vertices, 3)) * 10.0 ** rng.integers(-6, 6)).astype(np.float32)
    v[rng.random(v.shape) < 0.05] = -0.0
    assert np.array_equal(unpack_positions(pack_positions(v)).view(np.uint32),
                          v.view(np.uint32))  # bit for bit, signed zeros included
    faces = rng.integers(0, max(n_vertices, 1), (n_faces if n_vertices else 0, 3))
    assert np.array_equal(unpack_faces(pack_faces(faces)), faces)


def test_a_scan_with_sorted_faces_packs_to_well_under_its_float32_ply(tmp_path):
    from scanimate.mesh.topology import sort_faces

    rng = np.random.default_rng(5)
    sphere = trimesh.creation.icosphere(subdivisions=5)  # 10k vertices, 20k faces
    mesh = Mesh(sphere.vertices + rng.normal(0, 1e-3, sphere.vertices.shape),
                sphere.faces[rng.permutation(len(sphere.faces))],
                rng.uniform(0.4, 0.6, (len(sphere.vertices), 3)))
    write_mesh(tmp_path / "scan.ply", mesh, positions="float")
    write_mesh(tmp_path / "shuffled.npz", mesh)
    mesh.faces = sort_faces(mesh.faces)
    write_mesh(tmp_path / "sorted.npz", mesh)
    ply, shuffled, packed = ((tmp_path / n).stat().st_size
                             for n in ("scan.ply", "shuffled.npz", "sorted.npz"))
    assert packed < 0.5 * ply and packed < 0.8 * shuffled
    back = read_mesh(tmp_path / "sorted.npz")
    assert np.array_equal(back.faces, mesh.faces)


@pytest.mark.parametrize("name, stem", [
    ("walk_0001.ply", "walk_0001"), ("walk_0001.OBJ", "walk_0001"), ("a.glb", "a"),
    ("walk_0001.mesh.npz", "walk_0001"), ("walk_0001.npz", None), ("notes.txt", None),
    ("a.keep.npz", None), (".mesh.npz", None),
])
def test_scan_stem_names_the_frame_of_a_scan_file(name, stem):
    assert scan_stem(name) == stem


@pytest.mark.parametrize("arrays, message", [
    ({"vertices": np.zeros((3, 3))}, "need 'vertices' and 'faces'"),
    ({"vertices": np.zeros((3, 3)), "faces": np.array([[0, 1, 3]])}, "malformed"),
    ({"vertices": np.full((3, 3), np.nan), "faces": np.array([[0, 1, 2]])}, "non-finite"),
    ({"vertex_bytes": np.zeros((3, 3, 4), np.uint8), "faces": np.array([[0, 1, 2]])},
     "vertex bytes must be"),
    ({"vertices": np.zeros((3, 3)), "face_steps": np.zeros((2, 1), np.int32)},
     "face steps must be"),
    ({"vertices": np.zeros((3, 3)), "face_steps": np.array([[0], [1], [5]], np.int32)},
     "malformed"),
    ({"vertices": np.zeros((3, 3)), "faces": np.array([[0, 1, 2]]),
      "color_planes": np.zeros((3, 2), np.uint8)}, "malformed"),
    ({"vertices": np.full((3, 3), "1"), "faces": np.array([[0, 1, 2]])}, "malformed"),
    ({"vertices": np.zeros((3, 3)), "faces": np.array([[0.0, 1.0, 2.0]])}, "malformed"),
])
def test_broken_arrays_are_one_line_errors(tmp_path, arrays, message):
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(InputError, match=message):
        read_mesh(tmp_path / "bad.npz")
    (tmp_path / "cut.npz").write_bytes((tmp_path / "bad.npz").read_bytes()[:40])
    with pytest.raises(InputError, match="corrupt or unreadable"):
        read_mesh(tmp_path / "cut.npz")


def test_frames_sharing_a_topology_store_only_their_vertices(tmp_path):
    from scanimate.data.meshio import referenced_files

    rng = np.random.default_rng(1)
    faces, colors = rng.integers(0, 40, (70, 3)), rng.uniform(0, 1, (40, 3))
    write_mesh(tmp_path / "topology.npz", Mesh(rng.uniform(-1, 1, (40, 3)), faces, colors))
    frame = Mesh(rng.uniform(-1, 1, (40, 3)), faces, colors)
    write_mesh(tmp_path / "f1.npz", frame, topology="topology.npz")
    with np.load(tmp_path / "f1.npz") as data:
        assert sorted(data.files) == ["topology", "vertex_bytes"]
    back = read_mesh(tmp_path / "f1.npz")
    assert np.array_equal(back.faces, faces)
    assert np.array_equal(back.vertices, frame.vertices.astype(np.float32).astype(np.float64))
    assert np.abs(back.colors - colors).max() <= 0.5 / 255 + 1e-7
    assert referenced_files(tmp_path / "f1.npz") == [tmp_path / "topology.npz"]
    assert referenced_files(tmp_path / "topology.npz") == []
    assert referenced_files(tmp_path / "x.ply") == []
    with pytest.raises(InputError, match="bad topology file"):
        write_mesh(tmp_path / "f2.npz", frame, topology="../elsewhere.npz")
    (tmp_path / "topology.npz").unlink()
    with pytest.raises(InputError, match="topology.npz: mesh arrays file not found"):
        read_mesh(tmp_path / "f1.npz")


@pytest.mark.parametrize("topology, shared, message", [
    ("../up.npz", None, "bad topology file"),
    ("self.npz", None, "bad topology file"),
    ("t.npz", {"vertices": np.zeros((3, 3))}, "needs its own 'faces'"),
    ("t.npz", {"vertices": np.zeros((3, 3)), "faces": np.array([[0, 1, 2]]),
               "topology": np.array("u.npz")}, "needs its own 'faces'"),
    ("t.npz", {"vertices": np.zeros((2, 3)), "faces": np.array([[0, 1, 5]])}, "malformed"),
])
def test_broken_shared_topologies_are_one_line_errors(tmp_path, topology, shared, message):
    np.savez(tmp_path / "self.npz", vertices=np.zeros((3, 3)), topology=np.array(topology))
    if shared is not None:
        np.savez(tmp_path / topology, **shared)
    with pytest.raises(InputError, match=message):
        read_mesh(tmp_path / "self.npz")


_DTYPES = st.sampled_from(["u1", "i4", "i8", "f4", "f8", "?", "<U3"])


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(
    st.sampled_from(["vertices", "faces", "colors", "topology", "vertex_bytes", "face_steps",
                     "color_planes"]),
    st.tuples(_DTYPES, st.lists(st.integers(0, 5), min_size=0, max_size=3)), max_size=4),
    st.integers(0, 2**32 - 1))
def test_any_arrays_read_as_a_mesh_or_fail_with_one_line(tmp_path_factory, spec, seed):
    rng = np.random.default_rng(seed)
    arrays = {}
    for key, (dtype, shape) in spec.items():
        values = rng.integers(-3, 9, size=tuple(shape))
        arrays[key] = values.astype(str) if dtype == "<U3" else values.astype(dtype)
    path = tmp_path_factory.mktemp("fuzz") / "m.npz"
    np.savez(path, **arrays)
    try:
        mesh = read_mesh(path)
    except InputError as exc:
        assert "\n" not in str(exc) and "m.npz" in str(exc)
    else:
        assert mesh.vertices.shape[1] == 3 and mesh.faces.shape[1] == 3
