"""Tiny subject directories for the data-loading tests (independent of the synthetic scanner)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh


def icosphere(radius: float = 0.3, subdivisions: int = 1) -> trimesh.Trimesh:
    """A closed sphere mesh (42 vertices, 80 faces at subdivision 1), metres."""
    return trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)


def build_subject(
    root: Path,
    n_frames: int = 4,
    seq: str = "walk",
    with_json: bool = True,
    scale: float = 1.0,
    colors: bool = False,
    gt: bool = False,
    minimal: bool = True,
    frames_dir: bool = True,
    split: dict | None = None,
    meta: dict | None = None,
    seed: int = 0,
) -> Path:
    """Write a subject of ``n_frames`` icosphere scans with random poses; returns ``root``.

    Args:
        scale: multiply scan vertices and translations (1000 gives a millimetre subject).
        split: subject.json split (default: all but the last two train, then 1 interp,
            1 extrap).
        meta: extra subject.json keys.
    """
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    fdir = root / "frames" if frames_dir else root
    fdir.mkdir(exist_ok=True)
    ids = [f"{seq}_{i:04d}" for i in range(n_frames)]
    for i, frame_id in enumerate(ids):
        transl = np.array([0.1 * i, 0.9, 0.0])
        mesh = icosphere()
        mesh.apply_translation(transl)
        mesh.apply_scale(scale)
        if colors:
            mesh.visual.vertex_colors = rng.integers(0, 255, (len(mesh.vertices), 4), np.uint8)
        mesh.export(fdir / f"{frame_id}.ply")
        np.savez(
            fdir / f"{frame_id}.npz",
            pose=rng.normal(0.0, 0.1, 72),
            transl=transl * scale,
            betas=rng.normal(0.0, 1.0, 10),
        )
        if gt:
            (root / "gt").mkdir(exist_ok=True)
            mesh.export(root / "gt" / f"{frame_id}.ply")
    if gt:
        canon = icosphere()
        canon.export(root / "gt" / "canonical.ply")
        weights = rng.random((len(canon.vertices), 24)).astype(np.float32)
        np.save(root / "gt" / "weights.npy", weights / weights.sum(1, keepdims=True))
    if minimal:
        icosphere(0.25).export(root / "minimal_body.ply")
    if with_json:
        if split is None:
            n_train = max(n_frames - 2, 1)
            split = {"train": ids[:n_train], "interp": ids[n_train : n_train + 1],
                     "extrap": ids[n_train + 1 :]}  # fmt: skip
        data = {
            "name": "tiny",
            "body_model": "anny24-small",
            "betas": [0.0] * 10,
            "units": "m",
            "garments": ["shirt"],
            "noise": {},
            "seed": seed,
            "motions": {seq: {"frames": n_frames}},
            "fps": 30.0,
            "split": split,
        }
        data.update(meta or {})
        (root / "subject.json").write_text(json.dumps(data))
    return root


@pytest.fixture
def make_subject(tmp_path):
    """Factory: ``make_subject(name="subject", **build_subject_kwargs) -> Path``."""

    def factory(name: str = "subject", **kwargs) -> Path:
        return build_subject(tmp_path / name, **kwargs)

    return factory
