"""The compact .npz mesh: read back as written (float32 positions, uint8 colours), refused
with one line when broken, and not taken for a scan."""

import numpy as np
import pytest

from scanimate.data.meshio import READ_SUFFIXES, Mesh, read_mesh, write_mesh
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
        assert data["vertices"].dtype == np.float32 and data["faces"].dtype == np.int32
        assert data["colors"].dtype == np.uint8
    assert ".npz" not in READ_SUFFIXES  # a scan folder's .npz is a body fit, not a scan


@pytest.mark.parametrize("arrays, message", [
    ({"vertices": np.zeros((3, 3))}, "need 'vertices' and 'faces'"),
    ({"vertices": np.zeros((3, 3)), "faces": np.array([[0, 1, 3]])}, "malformed"),
    ({"vertices": np.full((3, 3), np.nan), "faces": np.array([[0, 1, 2]])}, "non-finite"),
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
        assert sorted(data.files) == ["topology", "vertices"]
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
