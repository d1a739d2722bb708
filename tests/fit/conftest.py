"""Scan folders made from the small body: each "scan" is the posed body pushed out along its
normals (clothing), a few triangles cut out, written in any unit and up axis."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from scanimate.body import load_body_model
from scanimate.config import FitConfig
from scanimate.data.meshio import Mesh, write_mesh
from scanimate.data.units import rotation_to_y_up

QUICK = {"init_iterations": 25, "init_refine_iterations": 60, "track_iterations": 20,
         "recover_iterations": 10, "refine_iterations": 15, "body_points": 800,
         "scan_points": 800}
"""Solver settings small enough for tests (a fit of a few frames in seconds)."""


def quick_solver(**changes) -> FitConfig:
    return FitConfig(**{**QUICK, **changes})


def quick_overrides() -> list[str]:
    return [f"{k}={v}" for k, v in QUICK.items()]


@pytest.fixture(scope="session")
def small_body():
    return load_body_model("anny24-small")


def true_poses(count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(count, 72) poses of a walk-like motion (small, smooth changes) and (count, 3)
    translations, metres."""
    rng = np.random.default_rng(seed)
    base = rng.normal(0, 0.08, 72)
    base[:3] = 0.0
    poses, transl = [], []
    for i in range(count):
        p = base.copy()
        phase = 0.5 * i
        p[1 * 3] = -0.3 * np.sin(phase)  # left hip flexion
        p[2 * 3] = 0.3 * np.sin(phase)
        p[4 * 3] = 0.3 + 0.2 * np.sin(phase)  # knees
        p[16 * 3 + 2] = -1.1  # arms lowered
        p[17 * 3 + 2] = 1.1
        poses.append(p)
        transl.append([0.02 * i, 0.0, 0.01 * i])
    return np.asarray(poses), np.asarray(transl)


def write_scans(root: Path, body, poses: np.ndarray, transl: np.ndarray, *, betas=None,
                scale: float = 1.0, up: str = "y", yaw: float = 0.0, names=None,
                floor: bool = False, offset: float = 0.01, seed: int = 0) -> list[str]:
    """Write one PLY per pose: the posed body pushed out by ``offset`` m, in ``scale`` units
    (1000 = mm) with ``up`` as its up axis, turned by ``yaw`` about the vertical, optionally
    standing on a floor square. Returns the frame ids."""
    import trimesh

    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    to_file = rotation_to_y_up(up).T  # y-up world -> the file's axes
    cy, sy = np.cos(yaw), np.sin(yaw)
    turn = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    ids = []
    for i, (p, t) in enumerate(zip(poses, transl, strict=True)):
        with torch.no_grad():
            out = body.forward(torch.as_tensor(p[None], dtype=torch.float32),
                               None if betas is None else torch.as_tensor(betas).float(),
                               torch.as_tensor(np.asarray(t)[None], dtype=torch.float32))
        v = out.vertices[0].double().numpy()
        v = v + offset * trimesh.Trimesh(v, body.faces, process=False).vertex_normals
        v = v @ turn.T
        faces = body.faces.copy()
        keep = np.ones(len(faces), dtype=bool)
        keep[rng.choice(len(faces), 10, replace=False)] = False
        faces = faces[keep]
        if floor:
            y0 = v[:, 1].min()
            g = np.linspace(-0.8, 0.8, 9)
            gx, gz = np.meshgrid(g, g)
            fv = np.stack([gx.ravel(), np.full(gx.size, y0), gz.ravel()], 1)
            quads = [(r * 9 + c, r * 9 + c + 9, r * 9 + c + 1) for r in range(8) for c in range(8)]
            quads += [(r * 9 + c + 1, r * 9 + c + 9, r * 9 + c + 10) for r in range(8)
                      for c in range(8)]
            faces = np.concatenate([faces, np.asarray(quads) + len(v)])
            v = np.concatenate([v, fv])
        v = (v @ to_file.T) * scale
        fid = names[i] if names else f"walk_{i:04d}"
        colors = np.tile([[0.7, 0.4, 0.3]], (len(v), 1))
        write_mesh(root / f"{fid}.ply", Mesh(v, faces, colors))
        ids.append(fid)
    return ids
