"""Scans: holes, a new topology per frame, vertices within the noise of the GT surface."""

import igl
import numpy as np

from scanimate.data.meshio import read_mesh
from scanimate.mesh.boundary import boundary_edges, boundary_loop_count
from scanimate.mesh.normals import face_normals
from scanimate.mesh.subdivide import subdivide
from scanimate.synth.scanner import ScannerConfig, cancel_duplicates, cluster


def test_scans_have_holes_and_new_topology(tiny_subject):
    a = read_mesh(tiny_subject / "frames" / "walk_0000.mesh.npz")
    b = read_mesh(tiny_subject / "frames" / "walk_0001.mesh.npz")
    for scan in (a, b):
        assert len(boundary_edges(scan.faces)) > 0
        assert boundary_loop_count(scan.faces) >= 3  # soles, crotch, ...
    assert a.n_vertices != b.n_vertices or not np.array_equal(a.faces, b.faces)
    gt = read_mesh(tiny_subject / "gt" / "walk_0000.npz")
    assert a.n_vertices != gt.n_vertices


def _sole_area(mesh, floor: float) -> float:
    """Area of faces near the floor that face down (m^2)."""
    fn = face_normals(mesh.vertices, mesh.faces, unit=False)
    area = 0.5 * np.linalg.norm(fn, axis=1)
    down = fn[:, 1] < -0.8 * 2 * area
    low = mesh.vertices[mesh.faces, 1].max(1) < floor + 0.01
    return float(area[down & low].sum())


def test_soles_are_holes(tiny_subject):
    for frame in ("arms_0000", "walk_0001"):
        scan = read_mesh(tiny_subject / "frames" / f"{frame}.mesh.npz")
        gt = read_mesh(tiny_subject / "gt" / f"{frame}.npz")
        floor = gt.vertices[:, 1].min()
        assert _sole_area(gt, floor) > 0.005
        assert _sole_area(scan, floor) < 0.1 * _sole_area(gt, floor)


def test_scan_within_noise_of_gt(tiny_subject):
    for frame in ("walk_0002", "arms_0001", "kick_0001"):
        scan = read_mesh(tiny_subject / "frames" / f"{frame}.mesh.npz")
        gt = read_mesh(tiny_subject / "gt" / f"{frame}.npz")
        sq, _, _ = igl.point_mesh_squared_distance(scan.vertices, gt.vertices, gt.faces)
        dist = np.sqrt(sq)
        assert 0.0004 < np.median(dist) < 0.0012  # |N(0, 1 mm)|: median 0.67 mm
        assert dist.max() < 0.008


def test_cluster_keeps_a_closed_surface_closed():
    import trimesh

    sphere = trimesh.creation.icosphere(5, radius=0.2)
    faces, s = subdivide(np.asarray(sphere.faces), len(sphere.vertices))
    points = s @ np.asarray(sphere.vertices)
    verts, _, out = cluster(points, np.zeros_like(points), faces, 0.02, np.array([0.003] * 3))
    assert len(verts) < len(points) / 5
    assert len(boundary_edges(out)) == 0
    norms = np.linalg.norm(verts, axis=1)
    assert np.abs(norms - 0.2).max() < 0.002


def test_cancel_duplicates_by_orientation():
    faces = np.array([[0, 1, 2], [1, 2, 0], [2, 1, 0], [0, 1, 3], [0, 3, 1], [1, 1, 2]])
    out = cancel_duplicates(faces, 4)
    assert out.tolist() == [[0, 1, 2]]


class _NothingInTheWay:
    """An occluder that blocks no ray: visibility then depends on the cameras alone."""

    def blocked(self, origins, directions, distances):
        return np.zeros(len(origins), dtype=bool)


def test_scanner_cameras_see_every_direction_but_down_at_the_floor():
    """Small balls of outward normals at heights along the body: from the cameras'
    rings every direction within 64 degrees of horizontal is seen at every height, nearly
    all directions at mid-height, and none facing the floor at the soles (they are holes)."""
    import trimesh

    from scanimate.body import load_body_model
    from scanimate.synth.scanner import camera_positions, visible

    cfg = ScannerConfig()
    body = load_body_model("anny24-small").v_template.astype(np.float64)
    cameras = camera_positions(body, cfg)
    assert len(cameras) == cfg.n_cameras
    n = np.asarray(trimesh.creation.icosphere(4).vertex_normals)
    lo, hi = body.min(0), body.max(0)
    for f in np.linspace(0.0, 1.0, 6):
        centre = np.array([0.0, lo[1] + f * (hi[1] - lo[1]), 0.0])
        seen = visible(centre + 0.1 * n, n, _NothingInTheWay(), cameras, cfg)
        assert seen[np.abs(n[:, 1]) < 0.9].all()
        if 0.4 < f < 0.9:
            assert seen[n[:, 1] > -0.98].all()
        if f < 0.1:
            assert not seen[n[:, 1] < -0.93].any()
