import numpy as np
import pytest
import torch
import trimesh
from pykdtree.kdtree import KDTree

from scanimate.mesh.extract import (
    cubic_cells,
    extract_mesh,
    extract_mesh_dense,
    marching_cubes,
    project_to_level_set,
)

BOX = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
RES = 128
VOXEL = 2.0 / RES


def sphere(points: np.ndarray, center=(0.1, 0.0, 0.05), radius: float = 0.6) -> np.ndarray:
    return np.linalg.norm(points - np.asarray(center), axis=1) - radius


def torus(points: np.ndarray, major: float = 0.5, minor: float = 0.2) -> np.ndarray:
    ring = np.linalg.norm(points[:, [0, 2]], axis=1) - major
    return np.hypot(ring, points[:, 1]) - minor


def two_spheres(points: np.ndarray) -> np.ndarray:
    a = sphere(points, (-0.5, 0.0, 0.0), 0.3)
    b = sphere(points, (0.5, 0.1, 0.0), 0.2)
    return np.minimum(a, b)


def tiny_and_big(points: np.ndarray) -> np.ndarray:
    """A sphere smaller than a coarse cell, centred between coarse nodes, and a big one."""
    c = 1.0 / 32.0 * np.array([1.0, 1.0, 1.0]) - 0.5  # the centre of a 32^3 cell
    return np.minimum(sphere(points, c, 0.02), sphere(points, (0.4, 0.4, 0.4), 0.3))


def hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    d_ab, _ = KDTree(b).query(a)
    d_ba, _ = KDTree(a).query(b)
    return float(max(d_ab.max(), d_ba.max()))


class Counter:
    def __init__(self, fn):
        self.fn, self.calls, self.points = fn, 0, 0

    def __call__(self, points):
        self.calls += 1
        self.points += len(points)
        return self.fn(points)


@pytest.mark.parametrize("fn", [sphere, torus, two_spheres, tiny_and_big])
def test_coarse_to_fine_matches_dense(fn):
    counter = Counter(fn)
    v, f, stats = extract_mesh(counter, BOX, resolution=RES, coarse=32, chunk=50000)
    vd, fd, dense = extract_mesh_dense(fn, BOX, resolution=RES)
    assert counter.points == stats.evaluations and dense.evaluations == (RES + 1) ** 3
    assert stats.evaluations <= dense.evaluations / 10
    assert len(v) > 1000 and hausdorff(v, vd) <= VOXEL
    assert abs(len(f) - len(fd)) <= 0.01 * len(fd)
    mesh = trimesh.Trimesh(v, f, process=False)
    assert mesh.is_watertight and mesh.volume > 0  # closed, normals outwards
    n_parts = {sphere: 1, torus: 1, two_spheres: 2, tiny_and_big: 2}[fn]
    assert len(mesh.split(only_watertight=False)) == n_parts


def test_surface_is_where_the_sdf_is_zero():
    v, f, _ = extract_mesh(torus, BOX, resolution=RES, coarse=16)
    assert np.abs(torus(v)).max() < 0.5 * VOXEL
    mesh = trimesh.Trimesh(v, f, process=False)
    assert abs(mesh.volume - 2 * np.pi**2 * 0.5 * 0.2**2) < 0.01 * mesh.volume
    assert mesh.euler_number == 0  # genus 1


def test_world_coordinates_and_level():
    box = np.array([[1.0, 2.0, 3.0], [1.5, 2.6, 3.8]])
    center = box.mean(0)

    def fn(p):
        return np.linalg.norm(p - center, axis=1) - 0.1

    v, _, _ = extract_mesh(fn, box, resolution=64, coarse=16, level=0.05)
    radii = np.linalg.norm(v - center, axis=1)
    assert np.allclose(radii, 0.15, atol=0.005)


def test_torch_input_and_tensor_output():
    def fn(points: torch.Tensor) -> torch.Tensor:
        assert isinstance(points, torch.Tensor) and points.dtype == torch.float32
        return points.norm(dim=-1) - 0.5

    v, f, stats = extract_mesh(fn, torch.tensor(BOX), resolution=64, coarse=16, torch_input=True)
    assert len(f) > 0 and np.allclose(np.linalg.norm(v, axis=1), 0.5, atol=0.01)
    assert stats.fraction < 0.25 and stats.seconds > 0


def test_no_surface_gives_empty_mesh_and_bad_arguments_raise():
    v, f, stats = extract_mesh(lambda p: np.ones(len(p)), BOX, resolution=64, coarse=16)
    assert v.shape == (0, 3) and f.shape == (0, 3)
    assert stats.evaluations == 17**3  # nothing is refined
    with pytest.raises(ValueError):
        extract_mesh(sphere, BOX, resolution=96, coarse=32)
    with pytest.raises(ValueError):
        extract_mesh(sphere, BOX[::-1], resolution=64, coarse=16)
    with pytest.raises(ValueError):
        extract_mesh(lambda p: np.zeros(3), BOX, resolution=64, coarse=16)
    empty_v, _ = marching_cubes(np.zeros((4, 4, 4)), BOX)
    assert empty_v.shape == (0, 3)


def test_drop_floating_pieces_keeps_the_largest_piece():
    import trimesh

    from scanimate.mesh.extract import drop_floating_pieces

    big = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    small = trimesh.creation.icosphere(subdivisions=1, radius=0.05)
    verts = np.concatenate([np.asarray(small.vertices) + 2.0, np.asarray(big.vertices)])
    faces = np.concatenate([np.asarray(small.faces),
                            np.asarray(big.faces) + len(small.vertices)])
    v, f = drop_floating_pieces(verts, faces)
    assert len(f) == len(big.faces) and len(v) == len(big.vertices)
    assert np.allclose(v, big.vertices) and np.array_equal(f, big.faces)
    kept = trimesh.Trimesh(v, f, process=False)
    assert kept.is_watertight
    empty_v, empty_f = drop_floating_pieces(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    assert len(empty_f) == 0


def test_drop_floating_pieces_keeps_a_cavity_inside_the_surface():
    import trimesh

    from scanimate.mesh.extract import drop_floating_pieces

    big = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    cavity = trimesh.creation.icosphere(subdivisions=1, radius=0.1)  # inside, normals inward
    blob = trimesh.creation.icosphere(subdivisions=1, radius=0.05)  # outside, normals outward
    parts = [(np.asarray(big.vertices), np.asarray(big.faces)),
             (np.asarray(cavity.vertices) + [0.2, 0, 0], np.asarray(cavity.faces)[:, ::-1]),
             (np.asarray(blob.vertices) + 2.0, np.asarray(blob.faces))]
    verts, faces, offset = [], [], 0
    for pv, pf in parts:
        verts.append(pv)
        faces.append(pf + offset)
        offset += len(pv)
    v, f = drop_floating_pieces(np.concatenate(verts), np.concatenate(faces))
    assert len(f) == len(big.faces) + len(cavity.faces)
    kept = trimesh.Trimesh(v, f, process=False)
    assert kept.is_watertight
    assert kept.volume == pytest.approx(big.volume - cavity.volume)
    assert v[:, 0].max() < 1.0  # the blob at x = 2 is gone


@pytest.mark.parametrize("scale", [1.0, 2.5])
def test_projection_moves_marching_cubes_vertices_onto_the_surface(scale):
    # a torus meshed on a coarse grid: its vertices are off the surface by the chords' sagitta;
    # a scaled SDF (not a distance) needs more than one step, a true one hardly any
    def fn(p):
        ring = torch.linalg.norm(p[:, [0, 2]], dim=1) - 0.5
        return scale * (torch.hypot(ring, p[:, 1]) - 0.2)

    verts, _, _ = extract_mesh_dense(lambda p: scale * torus(p), BOX, resolution=16)
    before = np.abs(torus(verts))
    assert before.max() > 1e-3
    assert np.array_equal(project_to_level_set(verts, fn, steps=0), verts)
    one = np.abs(torus(project_to_level_set(verts, fn, steps=1)))
    assert one.max() < before.max() / 10
    three = project_to_level_set(verts, fn, steps=3, max_step=VOXEL)
    assert np.abs(torus(three)).max() < 1e-5
    # no vertex moves further than the limit per step
    capped = project_to_level_set(verts + 0.05, fn, steps=1, max_step=0.01)
    assert np.linalg.norm(capped - (verts + 0.05), axis=1).max() <= 0.01 + 1e-6


def test_cubic_cells_on_a_flat_box():
    # a body's canonical box: wide, tall, shallow
    box = np.array([[-1.27, -0.97, -0.16], [1.27, 1.36, 0.28]])
    fine, coarse = cubic_cells(box, 128, 32)
    size = box[1] - box[0]
    cell = size / np.array(fine)
    assert cell.max() / cell.min() < 1.1  # nearly cubes
    assert 0.9 < np.prod(fine) / 128**3 < 1.1  # about the budget of a 128^3 grid
    assert all(f == 4 * c for f, c in zip(fine, coarse, strict=True))  # 128 / 32
    assert cubic_cells(BOX, 128, 32) == ((128,) * 3, (32,) * 3)  # a cube: the usual grid
    fine, coarse = cubic_cells(box, 16, 32)  # finer coarse grid than the whole: one level
    assert fine == coarse


@pytest.mark.parametrize("fn", [torus, two_spheres])
def test_coarse_to_fine_matches_dense_with_cells_per_axis(fn):
    box = np.array([[-1.0, -0.5, -1.0], [1.0, 0.5, 1.0]])  # a slab: 2 x 1 x 2
    fine, coarse = cubic_cells(box, 100, 25)
    assert abs(fine[0] / fine[1] - 2) < 0.1
    v, f, stats = extract_mesh(fn, box, resolution=fine, coarse=coarse)
    vd, fd, dense = extract_mesh_dense(fn, box, resolution=fine)
    assert dense.evaluations == np.prod(np.array(fine) + 1) == stats.dense_evaluations
    assert stats.evaluations <= dense.evaluations / 5
    voxel = float(((box[1] - box[0]) / np.array(fine)).max())
    assert len(v) > 1000 and hausdorff(v, vd) <= voxel
    assert trimesh.Trimesh(v, f, process=False).is_watertight
    with pytest.raises(ValueError, match="power of 2"):
        extract_mesh(fn, box, resolution=(64, 32, 48), coarse=(16, 16, 16))
