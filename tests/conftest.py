"""Session fixtures: a tiny subject made directly from the small body (each "scan" is the posed
body pushed out by 1 cm along its normals, with a few triangles cut out; independent of the
scanner), and the synthetic tiny preset."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from scanimate.body import load_body_model
from scanimate.data.meshio import Mesh, write_mesh


def make_body_subject(root, num_frames=6, seed=0, pose_scale=0.25):
    body = load_body_model("anny24-small")
    rng = np.random.default_rng(seed)
    frames = root / "frames"
    frames.mkdir(parents=True)
    ids = []
    for i in range(num_frames):
        pose = np.zeros(72)
        pose[3:] = rng.normal(0, pose_scale, 69)
        pose[:3] = rng.normal(0, 0.2, 3)
        pose[16 * 3 + 2] -= 0.6 * i / num_frames  # left shoulder moves through the frames
        transl = rng.normal(0, 0.1, 3)
        out = body.forward(torch.as_tensor(pose, dtype=torch.float32)[None], None,
                           torch.as_tensor(transl, dtype=torch.float32)[None])
        verts = out.vertices[0].double().numpy()
        mesh = trimesh.Trimesh(verts, body.faces, process=False)
        verts = verts + 0.01 * mesh.vertex_normals
        keep = np.ones(len(body.faces), dtype=bool)
        keep[rng.choice(len(body.faces), 20, replace=False)] = False
        fid = f"seq_{i:04d}"
        ids.append(fid)
        colors = np.tile(np.array([[0.8, 0.5, 0.3]], dtype=np.float32), (len(verts), 1))
        write_mesh(frames / f"{fid}.ply", Mesh(verts, body.faces[keep], colors))
        np.savez(frames / f"{fid}.npz", pose=pose, transl=transl, betas=np.zeros(10))
    meta = {"name": "bodysubject", "body_model": "anny24-small", "betas": [0.0] * 10,
            "units": "m", "fps": 30.0,
            "split": {"train": ids, "interp": [], "extrap": []}}
    (root / "subject.json").write_text(json.dumps(meta))
    return root


@pytest.fixture(scope="session")
def body_subject(tmp_path_factory):
    return make_body_subject(tmp_path_factory.mktemp("bodysubject"))


@pytest.fixture(scope="session")
def tiny_subject(tmp_path_factory) -> Path:
    """``scanimate synth --preset tiny``, seed 0, with a preview, rendered inline (1 process)."""
    from scanimate.synth.subject import synthesize_subject

    out = tmp_path_factory.mktemp("synth") / "tiny"
    return synthesize_subject(out, preset="tiny", seed=0, preview=True, workers=1)
