"""The skinned avatars of :mod:`scanimate.export.gltf`, read back: skeleton, skin weights and
animations, over the data layer's glTF reader (:mod:`scanimate.data.meshio.gltf`, which parses
the container and reads the meshes)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanimate.data.meshio.gltf import read_glb, read_glb_mesh


@dataclass
class RiggedGlb:
    """What :func:`read_rigged_glb` finds in a skinned GLB (arrays as float64 / int64).

    Attributes:
        vertices (V, 3), faces (F, 3), colors (V, 3) sRGB or None;
        joint_indices (V, 4), joint_weights (V, 4), weights (V, J) dense;
        joint_names (J,), parents (J,) (-1 for the root), translations (J, 3) node offsets,
        rest_joints (J, 3) world joint positions at rest, inverse_bind (J, 4, 4) row-major;
        times (N,) seconds, rotations (N, J, 4) quaternions (x, y, z, w) and root_translation
        (N, 3) (the root node's translation keys: rest root joint + trans) of the chosen
        animation, or None where absent; animation_names: the names of every animation.
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    weights: np.ndarray
    joint_names: list[str]
    parents: np.ndarray
    translations: np.ndarray
    rest_joints: np.ndarray
    inverse_bind: np.ndarray
    times: np.ndarray | None = None
    rotations: np.ndarray | None = None
    root_translation: np.ndarray | None = None
    animation_names: list[str] | None = None


def read_rigged_glb(path: str | Path, animation: int | str = 0) -> RiggedGlb:
    """Read the first skinned mesh, its skeleton and one animation (index or name; the first
    by default) from a GLB."""
    glb = read_glb(path)
    gltf = glb.gltf
    mesh_node = next(n for n in gltf["nodes"] if "skin" in n)
    skin = gltf["skins"][mesh_node["skin"]]
    vertices, faces, colors = read_glb_mesh(path, mesh_node["mesh"])
    attrs = gltf["meshes"][mesh_node["mesh"]]["primitives"][0]["attributes"]
    indices = glb.accessor(attrs["JOINTS_0"]).astype(np.int64)
    values = glb.accessor(attrs["WEIGHTS_0"]).astype(np.float64)
    node_ids = skin["joints"]
    slot = {node: j for j, node in enumerate(node_ids)}
    parents = np.full(len(node_ids), -1, dtype=np.int64)
    for j, node in enumerate(node_ids):
        for child in gltf["nodes"][node].get("children", []):
            if child in slot:
                parents[slot[child]] = j
    translations = np.array([gltf["nodes"][n].get("translation", [0, 0, 0]) for n in node_ids],
                            dtype=np.float64)
    rest = np.zeros_like(translations)
    for j in range(len(node_ids)):  # rest nodes carry no rotation, so offsets add up
        rest[j] = translations[j] + (rest[parents[j]] if parents[j] >= 0 else 0.0)
    dense = np.zeros((len(vertices), len(node_ids)))
    np.add.at(dense, (np.arange(len(vertices))[:, None], indices), values)
    out = RiggedGlb(vertices, faces, colors, indices, values, dense,
                    [gltf["nodes"][n].get("name", "") for n in node_ids], parents, translations,
                    rest, glb.accessor(skin["inverseBindMatrices"]).astype(np.float64))
    animations = gltf.get("animations", [])
    out.animation_names = [a.get("name", f"animation_{k}") for k, a in enumerate(animations)]
    if animations:
        if isinstance(animation, str):
            if animation not in out.animation_names:
                raise ValueError(f"no animation {animation!r}; the file has "
                                 f"{', '.join(out.animation_names)}")
            animation = out.animation_names.index(animation)
        animation = animations[animation]
        rotations = np.tile([0.0, 0.0, 0.0, 1.0], (1, len(node_ids), 1))
        for channel in animation["channels"]:
            sampler = animation["samplers"][channel["sampler"]]
            node, target = channel["target"].get("node"), channel["target"]["path"]
            if node not in slot:
                continue
            keys = glb.accessor(sampler["output"]).astype(np.float64)
            if out.times is None:
                out.times = glb.accessor(sampler["input"]).astype(np.float64)
                rotations = np.repeat(rotations, len(out.times), axis=0)
            if target == "rotation":
                rotations[:, slot[node]] = keys
            elif target == "translation" and slot[node] == 0:
                out.root_translation = keys
        out.rotations = rotations
    return out
