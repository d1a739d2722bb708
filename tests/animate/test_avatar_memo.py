"""The avatar's grid evaluation: the memo of pose-independent terms and the bf16 option give
the surface that the plain float32 SDF gives."""

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from pykdtree.kdtree import KDTree

from scanimate.animate.avatar import Avatar
from scanimate.mesh.extract import cubic_cells

OLD_RUN = Path(__file__).resolve().parents[1] / "fixtures" / "run_v0_1"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("memo") / "run"
    shutil.copytree(OLD_RUN, root)
    return root


def poses() -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    return [0.3 * rng.standard_normal(72) * (np.arange(72) >= 3) for _ in range(2)]


def test_memoised_grid_values_equal_the_plain_sdf_for_every_pose(run_dir, body_subject):
    avatar = Avatar(run_dir, subject_dir=body_subject)
    assert avatar.geometry.body_distance is not None  # the memo holds the body's distance too
    cells, _ = cubic_cells(avatar.box, 24, 12)
    memo = avatar.node_memo(cells)
    step = (avatar.box[1] - avatar.box[0]) / np.array(cells)
    ijk = np.stack(np.indices(np.array(cells) + 1).reshape(3, -1), axis=1)[::7]
    points = torch.as_tensor(avatar.box[0] + ijk * step, dtype=torch.float32)
    avatar.precision = None  # float32, to compare with the plain SDF
    for i, pose in enumerate(poses()):
        plain = avatar.sdf_function(pose)(points).detach()
        memoised = avatar.grid_values([pose], [points.numpy()], memo)[0]
        assert np.allclose(memoised, plain.numpy(), atol=1e-6)
        assert len(memo) == len(points)  # filled by the first pose, reused by the second
        assert memo.reused == i * len(points)
    # two poses in one batch: each gets its own pose's values
    both = avatar.grid_values(poses(), [points.numpy()[:50], points.numpy()[50:90]], memo)
    for pose, got, part in zip(poses(), both, (slice(0, 50), slice(50, 90)), strict=True):
        assert np.allclose(got, avatar.sdf_function(pose)(points[part]).detach().numpy(),
                           atol=1e-6)


def test_poses_extracted_together_give_the_meshes_of_one_at_a_time(run_dir, body_subject):
    avatar = Avatar(run_dir, subject_dir=body_subject, precision="float32")
    together = avatar.pose_meshes(poses(), [np.zeros(3), np.ones(3)], resolution=40,
                                  coarse=16)
    for pose, transl, mesh in zip(poses(), [np.zeros(3), np.ones(3)], together, strict=True):
        alone = avatar.pose_mesh(pose, transl, resolution=40, coarse=16)
        assert np.array_equal(alone.faces, mesh.faces)
        assert np.abs(alone.vertices - mesh.vertices).max() < 1e-5
        assert alone.stats.evaluations == mesh.stats.evaluations
    assert not np.array_equal(together[0].faces.shape, together[1].faces.shape) or not \
        np.allclose(together[0].canonical_vertices, together[1].canonical_vertices)


def test_pose_mesh_is_the_same_first_and_again_and_bf16_stays_on_the_surface(run_dir,
                                                                             body_subject):
    avatar = Avatar(run_dir, subject_dir=body_subject)
    pose = poses()[0]
    first = avatar.pose_mesh(pose, np.zeros(3), resolution=40, coarse=16)
    again = avatar.pose_mesh(pose, np.zeros(3), resolution=40, coarse=16)
    assert np.array_equal(first.faces, again.faces)
    assert np.abs(first.vertices - again.vertices).max() < 1e-6
    fresh = Avatar(run_dir, subject_dir=body_subject, precision="bf16")
    assert fresh.precision == torch.bfloat16
    half = fresh.pose_mesh(pose, np.zeros(3), resolution=40, coarse=16)
    dist, _ = KDTree(first.vertices).query(half.vertices)
    cell = float(np.min((avatar.box[1] - avatar.box[0]) / np.array(cubic_cells(
        avatar.box, 40, 16)[0])))
    # the projection in float32 puts the bf16 grid's vertices back on the float32 surface
    assert np.median(dist) < 0.05 * cell


def test_streamed_meshes_are_the_same_with_and_without_the_finishing_thread(run_dir,
                                                                            body_subject):
    avatar = Avatar(run_dir, subject_dir=body_subject, precision="float32")
    ps = [*poses(), poses()[0] * 0.5]
    ts = [np.zeros(3), np.ones(3), np.full(3, 0.5)]
    plain = list(avatar.stream_meshes(ps, ts, resolution=40, coarse=16, batch=2,
                                      overlap=False))
    threaded = list(avatar.stream_meshes(ps, ts, resolution=40, coarse=16, batch=2,
                                         overlap=True))
    assert len(plain) == len(threaded) == 3
    for a, b, pose, transl in zip(plain, threaded, ps, ts, strict=True):
        assert np.array_equal(a.faces, b.faces)
        assert np.abs(a.vertices - b.vertices).max() < 1e-6
        alone = avatar.pose_mesh(pose, transl, resolution=40, coarse=16)
        assert np.array_equal(alone.faces, b.faces)  # the poses stay in their order
        assert np.abs(alone.vertices - b.vertices).max() < 1e-5
