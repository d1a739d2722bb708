"""Simulating a garment on a moving body: the solver's inputs, its process, the cache.

For one motion clip (:mod:`scanimate.synth.cloth.schedule` gives its T solver frames):

* body collider, frame t: the clothed body of :mod:`scanimate.synth.deform` (formula garments
  with their folds) posed with theta_t and placed in the world with t_t, restricted to the
  body model's own vertices and faces (the first ``collider_vertices`` of the subdivided
  surface, which keeps the original vertices first): (T, Vb, 3) metres;
* garment base shape, frame t: the template skinned rigidly,
  x = LBS(x_rest, W_template, A(theta_t)) + t_t, A the rest -> posed transforms with the root
  rotation included: (T, Vc, 3). Only its pinned vertices and its frame 0 reach the solution;
* the solver (:mod:`scanimate.synth.cloth.blender_process`) runs as a separate process with a
  Python that has ``bpy`` (:func:`blender_python`), inputs and outputs through ``.npz`` files.

Results are cached under ``cache_dir`` as ``<sha256>.npz``, the hash taken over every input
array (dtype, shape, bytes), the solver parameters and the solver module's source, so the same
subject is simulated once whatever calls for it.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from scanimate.body import lbs, lbs_numpy
from scanimate.body.skeleton import PARENTS
from scanimate.errors import ConfigError, InputError
from scanimate.synth.cloth.schedule import Timeline
from scanimate.synth.cloth.templates import ClothTemplate
from scanimate.synth.deform import DeformModel, local_transforms, posed_surface
from scanimate.utils.io import atomic_save_npz

SOLVER = Path(__file__).with_name("blender_process.py")
"""The solver script, run by path in its own process (never imported here)."""
SCHEDULE_KEYS = ("substeps", "ramp", "hold", "lead_in")


@dataclass(frozen=True)
class ClothParams:
    """Blender cloth settings (SI units: kg, metres; stiffnesses in Blender's own units).

    Attributes:
        mass: vertex mass, kg. tension, compression, shear, bending: spring stiffnesses.
        air_damping: air drag. quality: solver steps per frame. collision_quality: collision
        passes per step. distance: cloth-body collision distance, metres. self_collision,
        self_distance (metres): cloth-cloth collisions. friction: cloth-body friction.
        pin_stiffness: spring of the pinned vertices to their base positions. body_thickness:
        the collider's outer thickness, metres. substeps: solver frames per clip frame.
        ramp, hold: solver frames from the rest pose to the first pose, then of settling.
        lead_in: periods of a looping (procedural) clip simulated before its first kept frame,
            so that the cloth enters the kept frames swinging as it would in a motion that has
            been going on (:mod:`scanimate.synth.cloth.schedule`); clips from motion files,
            which do not loop, get none.
    """

    mass: float = 0.02
    tension: float = 15.0
    compression: float = 15.0
    shear: float = 5.0
    bending: float = 0.1
    air_damping: float = 1.0
    quality: int = 6
    collision_quality: int = 2
    distance: float = 0.006
    self_collision: bool = True
    self_distance: float = 0.004
    friction: float = 5.0
    pin_stiffness: float = 5.0
    body_thickness: float = 0.004
    substeps: int = 3
    ramp: int = 15
    hold: int = 15
    lead_in: float = 0.0

    def solver_params(self) -> dict:
        """The solver's settings (``PARAM_KEYS`` of the solver script): all but the time line."""
        return {k: v for k, v in asdict(self).items() if k not in SCHEDULE_KEYS}


def blender_python() -> str | None:
    """A Python interpreter that can import ``bpy``, or None.

    Looked for in order: ``$SCANIMATE_BPY_PYTHON``; this interpreter (``pip install
    scanimate[sim]``); ``<venv>/bpy/bin/python``, a separate environment inside this one (which
    the Makefile creates so that bpy's pinned numpy stays out of the main environment).
    """
    env = os.environ.get("SCANIMATE_BPY_PYTHON")
    if env:
        return env
    if importlib.util.find_spec("bpy") is not None:
        return sys.executable
    nested = Path(sys.prefix) / "bpy" / "bin" / "python"
    return str(nested) if nested.exists() else None


def default_cache_dir() -> Path:
    """``$SCANIMATE_CACHE/cloth``, default ``~/.cache/scanimate/cloth``."""
    root = os.environ.get("SCANIMATE_CACHE") or Path.home() / ".cache" / "scanimate"
    return Path(root) / "cloth"


def input_key(inputs: dict) -> str:
    """sha256 (hex) of the solver inputs (arrays and strings) and the solver's source."""
    digest = hashlib.sha256(SOLVER.read_bytes())
    for name in sorted(inputs):
        value = np.ascontiguousarray(inputs[name])
        digest.update(f"{name}|{value.dtype.str}|{value.shape}|".encode())
        digest.update(value.tobytes())
    return digest.hexdigest()


def run_solver(inputs: dict, cache_dir: Path | None, timeout: float = 3600.0) -> dict:
    """Positions (K, Vc, 3) float32, seconds (T,), blender (str), cached (bool) of one solve.

    Raises:
        ConfigError: no Python with ``bpy`` (the optional ``sim`` extra).
        InputError: the solver failed or returned non-finite positions.
    """
    cache = None if cache_dir is None else Path(cache_dir) / f"{input_key(inputs)}.npz"
    if cache is not None and cache.is_file():
        with np.load(cache, allow_pickle=False) as data:
            return {"positions": data["positions"], "seconds": data["seconds"],
                    "blender": str(data["blender"]), "cached": True}
    python = blender_python()
    if python is None:
        raise ConfigError("simulated garments need Blender's bpy: pip install 'scanimate[sim]' "
                          "(or set SCANIMATE_BPY_PYTHON to a Python that has it)")
    with tempfile.TemporaryDirectory(prefix="scanimate-cloth-") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(src, **inputs)
        env = dict(os.environ, PYTHONNOUSERSITE="1")
        proc = subprocess.run([python, str(SOLVER), str(src), str(dst)], capture_output=True,
                              text=True, timeout=timeout, env=env)
        if proc.returncode != 0 or not dst.is_file():
            last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
            raise InputError(f"cloth solver failed (exit {proc.returncode}): {last}", SOLVER)
        with np.load(dst, allow_pickle=False) as data:
            out = {"positions": data["positions"], "seconds": data["seconds"],
                   "blender": str(data["blender"])}
    if not np.isfinite(out["positions"]).all():
        raise InputError("cloth solver returned non-finite positions", SOLVER)
    if cache is not None:
        atomic_save_npz(cache, positions=out["positions"], seconds=out["seconds"],
                        blender=np.array(out["blender"]))
    return out | {"cached": False}


def body_frames(model: DeformModel, canonical: np.ndarray, rest_joints: np.ndarray,
                canonical_pose: np.ndarray, line: Timeline, collider_vertices: int) -> np.ndarray:
    """(T, Vb, 3) float32 world-space collider vertices along a time line (module docstring)."""
    transforms = local_transforms(line.poses, rest_joints, canonical_pose)
    out = np.empty((len(line.poses), collider_vertices, 3), dtype=np.float32)
    for t in range(len(line.poses)):
        world = posed_surface(model, canonical, transforms[t], line.poses[t, :3], rest_joints[0],
                              line.trans[t])
        out[t] = world[:collider_vertices]
    return out


def template_frames(template: ClothTemplate, rest_joints: np.ndarray, line: Timeline
                    ) -> np.ndarray:
    """(T, Vc, 3) float32 base shapes of the garment: rigidly skinned template + translation."""
    pose = torch.as_tensor(line.poses, dtype=torch.float64)
    transforms, _ = lbs.pose_transforms(pose, torch.as_tensor(rest_joints, dtype=torch.float64),
                                        PARENTS)
    posed = lbs_numpy.lbs(template.vertices, template.weights, transforms.numpy())
    return (posed + line.trans[:, None, :]).astype(np.float32)


def simulate_clip(template: ClothTemplate, body: np.ndarray, body_faces: np.ndarray,
                  base: np.ndarray, line: Timeline, params: ClothParams,
                  cache_dir: Path | None) -> dict:
    """Simulate the garment over one time line; returns :func:`run_solver`'s dict (positions
    at ``line.keep``) plus ``wall`` (seconds, this call) and ``frames`` (T)."""
    start = time.perf_counter()
    inputs = {
        "body_frames": np.asarray(body, dtype=np.float32),
        "body_faces": np.asarray(body_faces, dtype=np.int32),
        "cloth_base": np.asarray(base, dtype=np.float32),
        "cloth_faces": np.asarray(template.faces, dtype=np.int32),
        "pin": np.asarray(template.pin, dtype=np.int32),
        "keep": np.asarray(line.keep, dtype=np.int32),
        "fps": np.array(line.fps),
        "params": np.array(json.dumps(params.solver_params(), sort_keys=True)),
    }
    out = run_solver(inputs, cache_dir)
    return out | {"wall": time.perf_counter() - start, "frames": int(len(line.poses))}
