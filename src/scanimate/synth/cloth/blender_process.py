"""Cloth simulation in Blender, run as a process of its own: ``python blender_process.py IN OUT``.

This is the only module of scanimate that imports ``bpy`` (Blender as a Python module, GPL,
the optional ``sim`` extra). It imports nothing else from scanimate: inputs and outputs are
``.npz`` files, written by :mod:`scanimate.synth.cloth.simulate`.

Scene (world space of the subject: metres, y up, so the scene's gravity is set to
(0, -9.81, 0)):

* the **body**: a mesh of fixed topology (``body_faces``) whose vertices follow
  ``body_frames`` (T, Vb, 3) frame by frame through a Mesh Cache modifier reading a PC2 file
  (scene frame f shows sample f - 1), then a Collision modifier, so Blender sees a moving
  collider with velocities between frames;
* the **garment**: the rest-pose garment mesh whose base shape follows ``cloth_base`` (T, Vc, 3)
  (the garment skinned rigidly with the body) through a second Mesh Cache, then a Cloth
  modifier. Vertices in ``pin`` form the pin group: they follow the base shape (the waistband
  on the body); every other vertex starts from the base shape of frame 1 and then moves only
  under the solver (gravity, stretch/shear/bend springs, air drag, body collision,
  self-collision).

Frames 1..T are stepped in time order with ``scene.frame_set`` (the point cache spans exactly
that range), and after each the evaluated garment vertices are read. ``keep`` (K,) lists the
0-based frames to return. The output ``.npz`` has ``positions`` (K, Vc, 3) float32 metres,
``seconds`` (T,) wall time of each frame's step and ``blender`` (the version string); it is
written to a temporary name and renamed, so a reader never sees half a file.

Input ``.npz`` keys: ``body_frames`` (T, Vb, 3) float32, ``body_faces`` (Fb, 3) int,
``cloth_base`` (T, Vc, 3) float32, ``cloth_faces`` (Fc, 3) int, ``pin`` (P,) int, ``keep``
(K,) int, ``fps`` () float (simulated frames per second), ``params`` () JSON string with the
keys of :data:`PARAM_KEYS`.
"""

from __future__ import annotations

import json
import os
import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PARAM_KEYS = (
    "mass", "tension", "compression", "shear", "bending", "air_damping", "quality",
    "collision_quality", "distance", "self_collision", "self_distance", "friction",
    "pin_stiffness", "body_thickness",
)


def write_pc2(path: Path, frames: np.ndarray) -> None:
    """A PC2 point cache: (T, V, 3) float32 positions, start frame 0, one sample a frame."""
    frames = np.ascontiguousarray(frames, dtype="<f4")
    header = b"POINTCACHE2\0" + struct.pack("<iiffi", 1, frames.shape[1], 0.0, 1.0,
                                              frames.shape[0])
    with open(path, "wb") as handle:
        handle.write(header)
        handle.write(frames.tobytes())


def _mesh_object(bpy, name: str, vertices: np.ndarray, faces: np.ndarray):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(vertices, float).tolist(), [], np.asarray(faces, int).tolist())
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _mesh_cache(obj, path: Path) -> None:
    mod = obj.modifiers.new("cache", "MESH_CACHE")
    mod.cache_format = "PC2"
    mod.filepath = str(path)
    mod.time_mode = "FRAME"
    mod.play_mode = "SCENE"
    mod.frame_start = 1.0
    mod.interpolation = "LINEAR"


def simulate(inputs: dict, work: Path) -> dict:
    """Build the scene from ``inputs`` (the input ``.npz`` as a dict), step it, return outputs."""
    import bpy

    params = json.loads(str(inputs["params"]))
    body_frames, cloth_base = inputs["body_frames"], inputs["cloth_base"]
    n_frames = int(body_frames.shape[0])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.use_gravity = True
    scene.gravity = (0.0, -9.81, 0.0)
    fps = float(inputs["fps"])
    scene.render.fps = max(1, int(round(fps * 100)))
    scene.render.fps_base = 100.0
    scene.frame_start, scene.frame_end = 1, n_frames

    write_pc2(work / "body.pc2", body_frames)
    body = _mesh_object(bpy, "body", body_frames[0], inputs["body_faces"])
    _mesh_cache(body, work / "body.pc2")
    body.modifiers.new("collision", "COLLISION")
    body.collision.thickness_outer = float(params["body_thickness"])
    body.collision.cloth_friction = float(params["friction"])

    write_pc2(work / "cloth.pc2", cloth_base)
    cloth = _mesh_object(bpy, "garment", cloth_base[0], inputs["cloth_faces"])
    _mesh_cache(cloth, work / "cloth.pc2")
    group = cloth.vertex_groups.new(name="pin")
    group.add([int(i) for i in inputs["pin"]], 1.0, "REPLACE")
    mod = cloth.modifiers.new("cloth", "CLOTH")
    s = mod.settings
    s.vertex_group_mass = "pin"
    s.pin_stiffness = float(params["pin_stiffness"])
    s.mass = float(params["mass"])
    s.tension_stiffness = float(params["tension"])
    s.compression_stiffness = float(params["compression"])
    s.shear_stiffness = float(params["shear"])
    s.bending_stiffness = float(params["bending"])
    s.air_damping = float(params["air_damping"])
    s.quality = int(params["quality"])
    c = mod.collision_settings
    c.use_collision = True
    c.collision_quality = int(params["collision_quality"])
    c.distance_min = float(params["distance"])
    c.use_self_collision = bool(params["self_collision"])
    c.self_distance_min = float(params["self_distance"])
    mod.point_cache.frame_start = 1
    mod.point_cache.frame_end = n_frames

    keep = {int(k): i for i, k in enumerate(inputs["keep"])}
    n_v = int(cloth_base.shape[1])
    positions = np.zeros((len(keep), n_v, 3), dtype=np.float32)
    seconds = np.zeros(n_frames)
    buffer = np.zeros(n_v * 3, dtype=np.float32)
    for frame in range(1, n_frames + 1):
        start = time.perf_counter()
        scene.frame_set(frame)
        evaluated = cloth.evaluated_get(bpy.context.evaluated_depsgraph_get())
        evaluated.data.vertices.foreach_get("co", buffer)
        seconds[frame - 1] = time.perf_counter() - start
        if frame - 1 in keep:
            positions[keep[frame - 1]] = buffer.reshape(-1, 3)  # object at identity: world
    return {"positions": positions, "seconds": seconds,
            "blender": np.array(bpy.app.version_string)}


def main(argv: list[str]) -> int:
    """``blender_process.py IN.npz OUT.npz``; returns the exit code."""
    if len(argv) != 2:
        sys.stderr.write("usage: blender_process.py IN.npz OUT.npz\n")
        return 2
    src, dst = Path(argv[0]), Path(argv[1])
    with np.load(src, allow_pickle=False) as data:
        inputs = {k: data[k] for k in data.files}
    with tempfile.TemporaryDirectory(prefix="scanimate-cloth-") as tmp:
        out = simulate(inputs, Path(tmp))
    part = dst.with_name(dst.name + ".part.npz")
    np.savez(part, **out)
    os.replace(part, dst)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
