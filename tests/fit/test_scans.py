import numpy as np
import pytest

from scanimate.data.meshio import Mesh, write_mesh
from scanimate.errors import InputError
from scanimate.fit.scans import (
    DEFAULT_SEQUENCE,
    find_floor,
    find_scans,
    natural_key,
    resolve_world,
    simplify,
)
from tests.fit.conftest import true_poses, write_scans


def _touch(path):
    write_mesh(path, Mesh(np.eye(3), np.array([[0, 1, 2]])))


def test_natural_order_and_sequences(tmp_path):
    for name in ("jump_0010", "jump_0002", "walk_0001", "pose10", "pose2"):
        _touch(tmp_path / f"{name}.ply")
    scans = find_scans(tmp_path)
    assert [s.id for s in scans] == ["jump_0002", "jump_0010", "pose2", "pose10", "walk_0001"]
    assert [s.seq for s in scans] == ["jump", "jump", DEFAULT_SEQUENCE, DEFAULT_SEQUENCE, "walk"]
    assert natural_key("a2") < natural_key("a10")


def test_frames_subfolder_and_errors(tmp_path):
    with pytest.raises(InputError, match="no scans found"):
        find_scans(tmp_path)
    (tmp_path / "frames").mkdir()
    _touch(tmp_path / "frames" / "a_0001.ply")
    assert [s.id for s in find_scans(tmp_path)] == ["a_0001"]
    _touch(tmp_path / "frames" / "a_0001.obj")
    with pytest.raises(InputError, match="two scans named"):
        find_scans(tmp_path)
    with pytest.raises(InputError, match="not a directory"):
        find_scans(tmp_path / "missing")


@pytest.mark.parametrize(("scale", "up", "unit"), [(1.0, "y", "m"), (1000.0, "z", "mm"),
                                                   (100.0, "-z", "cm")])
def test_world_frame_detected(tmp_path, small_body, scale, up, unit):
    poses, transl = true_poses(1)
    write_scans(tmp_path, small_body, poses, transl, scale=scale, up=up, floor=True)
    from scanimate.data.meshio import read_mesh

    mesh = read_mesh(tmp_path / "walk_0000.ply")
    world, how = resolve_world(mesh)
    assert (world.units, world.up) == (unit, up) and how == {"units": "detected",
                                                             "up": "detected"}
    pts = world.apply(mesh.vertices)
    height = np.ptp(pts, axis=0)
    assert 1.0 < height[1] < 2.2 and height[1] > 1.5 * max(height[0], height[2]) * 0.5


def test_simplify_and_floor(small_body, tmp_path):
    poses, transl = true_poses(1)
    write_scans(tmp_path, small_body, poses, transl, floor=True)
    from scanimate.data.meshio import read_mesh
    from scanimate.mesh.normals import vertex_normals

    mesh = read_mesh(tmp_path / "walk_0000.ply")
    small = simplify(mesh, mesh.n_faces // 4)
    assert small.n_faces <= mesh.n_faces // 4 * 1.05 and small.colors is not None
    assert simplify(mesh, mesh.n_faces) is mesh
    n = vertex_normals(mesh.vertices, mesh.faces)
    floor = find_floor(mesh.vertices, n)
    assert floor is not None and abs(floor - mesh.vertices[:, 1].min()) < 0.02
    body_only = mesh.vertices[: small_body.num_vertices]
    assert find_floor(body_only, n[: small_body.num_vertices]) is None


def test_the_fitting_points_do_not_depend_on_the_files_face_order(small_body, tmp_path):
    from scanimate.data.meshio import read_mesh
    from scanimate.fit.scans import ScanFile, prepare_frame

    poses, transl = true_poses(1)
    write_scans(tmp_path, small_body, poses, transl)
    mesh = read_mesh(tmp_path / "walk_0000.ply")
    world, _ = resolve_world(mesh)
    rng = np.random.default_rng(2)
    shuffled = Mesh(mesh.vertices, np.roll(mesh.faces[rng.permutation(mesh.n_faces)], 1, axis=1),
                    mesh.colors)
    file = ScanFile(tmp_path / "walk_0000.ply", "walk_0000", "walk", 0)
    a, b = (prepare_frame(file, m, world, mesh.n_faces, mesh.n_faces // 3, 2000, 0)
            for m in (mesh, shuffled))
    assert np.array_equal(a.points, b.points) and np.array_equal(a.normals, b.normals)
    assert np.array_equal(a.mesh.faces, b.mesh.faces)
