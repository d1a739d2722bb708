"""GLB export for Blender and web viewers: coloured meshes, mesh sequences and skinned avatars.

* :func:`write_glb`: one mesh with per-vertex colours (``COLOR_0``) and smooth normals.
* :func:`write_animated_glb`: a sequence of meshes as one animated file. With one topology for
  all frames it uses morph targets (frame 0 is the base mesh, frame k > 0 is target k - 1) and a
  ``weights`` animation that blends linearly between consecutive frames. Frames of different
  topology (e.g. one marching-cubes mesh per pose, as ``scanimate animate`` writes) become one
  node per frame, shown in turn by a ``scale`` animation with STEP interpolation (scale 1 during
  the frame, 0 otherwise).
* :func:`write_rigged_glb`: the mesh skinned to the 24-joint SMPL skeleton (``JOINTS_0`` /
  ``WEIGHTS_0`` with the 4 largest weights renormalised, inverse bind matrices, one node per
  joint translated from its parent) and optionally one animation of axis-angle poses.
* :func:`read_rigged_glb` / :func:`read_glb_mesh`: read them back (for tests and round trips).

Colours: scanimate's colours are sRGB-encoded values in [0, 1] (as in PLY files). glTF defines
``COLOR_0`` as linear, so by default they are converted (exact sRGB curve) on writing and back
on reading; Blender then shows the same colours as a PLY viewer. ``srgb=False`` stores the
given values unchanged. Materials are non-metallic, rough and double-sided (scans have holes).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from scanimate.data.meshio.colour import linear_to_srgb, srgb_to_linear
from scanimate.data.meshio.gltf import read_glb_mesh
from scanimate.export.animation import RigAnimation, axis_transform, write_pose_animation
from scanimate.export.atlas import TextureAtlas
from scanimate.export.glb import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, GlbBuilder
from scanimate.export.gltf_read import RiggedGlb, read_rigged_glb
from scanimate.mesh.normals import vertex_normals

__all__ = [
    "RigAnimation", "RiggedGlb", "linear_to_srgb", "read_glb_mesh", "read_rigged_glb",
    "renormalised_dense", "same_topology", "srgb_to_linear", "top_weights",
    "write_animated_glb", "write_glb", "write_rigged_glb",
]

MeshTuple = tuple[np.ndarray, np.ndarray, "np.ndarray | None"]


# ------------------------------------------------------------------------------ pieces
def _check_mesh(vertices, faces, colors) -> MeshTuple:
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"faces index outside the {len(vertices)} vertices")
    if colors is not None:
        colors = np.asarray(colors, dtype=np.float64)
        if colors.dtype.kind in "iu" or colors.max(initial=0) > 1.0:
            colors = colors / 255.0
        colors = colors[:, :3]
        if colors.shape != (len(vertices), 3):
            raise ValueError(f"colors must be ({len(vertices)}, 3), got {colors.shape}")
    return vertices, faces, colors


def _normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals as float32; unreferenced vertices get +y (glTF needs unit length)."""
    n = vertex_normals(vertices, faces)
    n[np.linalg.norm(n, axis=1) < 0.5] = (0.0, 1.0, 0.0)
    return n.astype(np.float32)


def _material(builder: GlbBuilder) -> int:
    return builder.add("materials", {
        "name": "scanimate", "doubleSided": True,
        "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0],
                                 "metallicFactor": 0.0, "roughnessFactor": 0.9},
    })


def _textured_material(builder: GlbBuilder, png: bytes) -> int:
    """A material like :func:`_material` whose base colour is an embedded PNG (sRGB)."""
    image = builder.add("images", {"bufferView": builder.view(png), "mimeType": "image/png",
                                   "name": "atlas"})
    sampler = builder.add("samplers", {"magFilter": 9729, "minFilter": 9729,
                                       "wrapS": 33071, "wrapT": 33071})  # linear, clamped
    texture = builder.add("textures", {"source": image, "sampler": sampler})
    return builder.add("materials", {
        "name": "scanimate_atlas", "doubleSided": True,
        "pbrMetallicRoughness": {"baseColorTexture": {"index": texture},
                                 "metallicFactor": 0.0, "roughnessFactor": 0.9},
    })


def _primitive(builder: GlbBuilder, vertices, faces, colors, srgb: bool, material: int,
               extra: dict | None = None, normals: np.ndarray | None = None) -> dict:
    """A triangle primitive with POSITION, NORMAL (``normals`` or computed), optional COLOR_0
    and ``extra`` attributes."""
    if normals is None:
        normals = _normals(vertices, faces)
    attributes = {
        "POSITION": builder.accessor(vertices.astype(np.float32), target=ARRAY_BUFFER,
                                     bounds=True),
        "NORMAL": builder.accessor(np.asarray(normals, dtype=np.float32), target=ARRAY_BUFFER),
    }
    if colors is not None:
        stored = srgb_to_linear(colors) if srgb else colors
        attributes["COLOR_0"] = builder.accessor(stored.astype(np.float32), target=ARRAY_BUFFER)
    attributes.update(extra or {})
    index_type = np.uint16 if len(vertices) < 65535 else np.uint32
    indices = builder.accessor(faces.reshape(-1).astype(index_type), "SCALAR",
                               target=ELEMENT_ARRAY_BUFFER)
    return {"attributes": attributes, "indices": indices, "material": material, "mode": 4}


def _times(builder: GlbBuilder, count: int, fps: float) -> int:
    """Accessor of the key times k / fps, k = 0..count-1 (seconds)."""
    return builder.accessor((np.arange(count) / fps).astype(np.float32), bounds=True)


# ------------------------------------------------------------------------------ writers
def write_glb(path: str | Path, vertices: np.ndarray, faces: np.ndarray,
              colors: np.ndarray | None = None, srgb: bool = True, name: str = "mesh") -> Path:
    """One coloured mesh as a GLB.

    Args:
        path: destination ``.glb`` (written atomically).
        vertices: (V, 3) metres, y up; faces: (F, 3) counter-clockwise from outside.
        colors: (V, 3) RGB in [0, 1] (or 0..255 integers), or None.
        srgb: colours are sRGB-encoded and are linearised for ``COLOR_0`` (see module doc).
        name: node and mesh name.
    """
    vertices, faces, colors = _check_mesh(vertices, faces, colors)
    builder = GlbBuilder()
    prim = _primitive(builder, vertices, faces, colors, srgb, _material(builder))
    mesh = builder.add("meshes", {"name": name, "primitives": [prim]})
    builder.gltf["scenes"][0]["nodes"].append(builder.add("nodes", {"name": name, "mesh": mesh}))
    return builder.write(path)


def same_topology(meshes: Sequence[MeshTuple]) -> bool:
    """True when every mesh has the first one's vertex count and faces."""
    v0, f0 = len(meshes[0][0]), np.asarray(meshes[0][1])
    return all(len(v) == v0 and np.array_equal(np.asarray(f), f0) for v, f, _ in meshes[1:])


def write_animated_glb(path: str | Path, meshes: Sequence[MeshTuple], fps: float,
                       mode: str = "auto", srgb: bool = True) -> str:
    """A mesh sequence as one animated GLB (frame k shown at time k / fps seconds).

    Args:
        path: destination ``.glb``.
        meshes: (vertices (V_k, 3), faces (F_k, 3), colors (V_k, 3) or None) per frame.
        fps: frames per second.
        mode: "morph" (needs one topology; colours of frame 0 are used for all frames),
            "nodes" (one node per frame, scale-switched), or "auto" (morph when possible).
        srgb: as in :func:`write_glb`.

    Returns:
        the mode used, "morph" or "nodes".
    """
    if not len(meshes):
        raise ValueError("no meshes to write")
    if fps <= 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    meshes = [_check_mesh(*m) for m in meshes]
    if mode == "auto":
        mode = "morph" if same_topology(meshes) else "nodes"
    if mode == "morph" and not same_topology(meshes):
        raise ValueError("morph targets need every frame to have the same vertices and faces")
    if mode not in ("morph", "nodes"):
        raise ValueError(f"mode must be auto, morph or nodes, got {mode!r}")
    builder = GlbBuilder()
    material = _material(builder)
    if mode == "morph":
        _morph_sequence(builder, meshes, fps, srgb, material)
    else:
        _node_sequence(builder, meshes, fps, srgb, material)
    builder.write(path)
    return mode


def _morph_sequence(builder: GlbBuilder, meshes, fps: float, srgb: bool, material: int) -> None:
    base, faces, colors = meshes[0]
    prim = _primitive(builder, base, faces, colors, srgb, material)
    base_normals = _normals(base, faces)
    targets = []
    for vertices, _, _ in meshes[1:]:
        targets.append({
            "POSITION": builder.accessor((vertices - base).astype(np.float32),
                                         target=ARRAY_BUFFER, bounds=True),
            "NORMAL": builder.accessor(_normals(vertices, faces) - base_normals,
                                       target=ARRAY_BUFFER),
        })
    n_targets = len(targets)
    mesh_entry = {"name": "sequence", "primitives": [prim]}
    if n_targets:
        prim["targets"] = targets
        mesh_entry["weights"] = [0.0] * n_targets
        mesh_entry["extras"] = {"targetNames": [f"frame_{k:05d}" for k in range(1, len(meshes))]}
    mesh = builder.add("meshes", mesh_entry)
    node = builder.add("nodes", {"name": "sequence", "mesh": mesh})
    builder.gltf["scenes"][0]["nodes"].append(node)
    if not n_targets:
        return
    weights = np.zeros((len(meshes), n_targets), dtype=np.float32)
    weights[np.arange(1, len(meshes)), np.arange(n_targets)] = 1.0  # frame k -> target k-1
    sampler = {"input": _times(builder, len(meshes), fps), "interpolation": "LINEAR",
               "output": builder.accessor(weights.reshape(-1))}
    builder.add("animations", {"name": "sequence", "samplers": [sampler], "channels": [
        {"sampler": 0, "target": {"node": node, "path": "weights"}}]})


def _node_sequence(builder: GlbBuilder, meshes, fps: float, srgb: bool, material: int) -> None:
    n = len(meshes)
    nodes, samplers, channels = [], [], []
    for k, (vertices, faces, colors) in enumerate(meshes):
        prim = _primitive(builder, vertices, faces, colors, srgb, material)
        mesh = builder.add("meshes", {"name": f"frame_{k:05d}", "primitives": [prim]})
        node = builder.add("nodes", {"name": f"frame_{k:05d}", "mesh": mesh,
                                     "scale": [1.0, 1.0, 1.0] if k == 0 else [0.0, 0.0, 0.0]})
        nodes.append(node)
        if n == 1:
            continue
        keys = [(0, 1.0 if k == 0 else 0.0)]
        if k > 0:
            keys.append((k, 1.0))
        if k < n - 1:
            keys.append((k + 1, 0.0))
        times = np.array([t for t, _ in keys], dtype=np.float32) / np.float32(fps)
        scales = np.repeat(np.array([s for _, s in keys], dtype=np.float32)[:, None], 3, axis=1)
        samplers.append({"input": builder.accessor(times, bounds=True),
                         "interpolation": "STEP", "output": builder.accessor(scales)})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": node, "path": "scale"}})
    root = builder.add("nodes", {"name": "sequence", "children": nodes})
    builder.gltf["scenes"][0]["nodes"].append(root)
    if samplers:
        builder.add("animations", {"name": "sequence", "samplers": samplers,
                                   "channels": channels})


def top_weights(weights: np.ndarray, k: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest skinning weights per vertex, renormalised to sum to 1.

    Args:
        weights: (V, J) non-negative weights.

    Returns:
        indices: (V, k) int64 joint indices, largest weight first; values: (V, k) float64.
    """
    weights = np.clip(np.asarray(weights, dtype=np.float64), 0.0, None)
    order = np.argsort(-weights, axis=1, kind="stable")[:, :k]
    values = np.take_along_axis(weights, order, axis=1)
    total = values.sum(1, keepdims=True)
    values = np.where(total > 0, values / np.where(total > 0, total, 1.0), 0.0)
    values[total[:, 0] <= 0, 0] = 1.0  # a vertex without weights follows its first joint
    return order, values


def renormalised_dense(weights: np.ndarray, k: int = 4) -> np.ndarray:
    """(V, J) weights keeping only the top ``k`` per vertex, renormalised (what the GLB holds)."""
    order, values = top_weights(weights, k)
    dense = np.zeros(np.shape(weights))
    np.put_along_axis(dense, order, values, axis=1)
    return dense


def write_rigged_glb(
    path: str | Path,
    vertices: np.ndarray,
    faces: np.ndarray,
    colors: np.ndarray | None,
    weights: np.ndarray,
    joints: np.ndarray,
    parents: Sequence[int] | np.ndarray,
    joint_names: Sequence[str],
    poses: np.ndarray | None = None,
    trans: np.ndarray | None = None,
    fps: float = 30.0,
    srgb: bool = True,
    animations: Sequence[RigAnimation] = (),
    up: str = "y",
    scale: float = 1.0,
    atlas: TextureAtlas | None = None,
) -> Path:
    """A mesh skinned to a joint tree, optionally with animations.

    The rest pose is the given mesh; joint frames are aligned with the world at rest (as in
    :mod:`scanimate.body.lbs`), so joint j's node is translated by ``joints[j] -
    joints[parent]`` with no rotation and its inverse bind matrix is a translation by
    ``-joints[j]``. Posed, the file reproduces :func:`scanimate.body.lbs.lbs` with the top-4
    renormalised weights (see :func:`renormalised_dense`), converted by ``M`` of
    :func:`scanimate.export.animation.axis_transform` (``up``, ``scale``).

    Args:
        vertices: (V, 3) rest-pose vertices, metres, y up; faces: (F, 3); colors: (V, 3) or None.
        weights: (V, J) skinning weights (J = 24 for SMPL).
        joints: (J, 3) rest joint positions; parents: (J,) parent index, -1 for the root,
            parents before children; joint_names: (J,) node names.
        poses: (N, J*3) axis-angle per frame (radians, joint 0 = global orientation), or None:
            written as one animation named "pose" (before ``animations``).
        trans: (N, 3) root translation per frame (added in world space), or None.
        fps: key frames per second of that animation.
        srgb: as in :func:`write_glb`.
        animations: further named clips (names must be unique).
        up: "y" (glTF's own convention, what Blender and three.js expect) or "z".
        scale: length multiplier (100: centimetres).
        atlas: a baked texture (:func:`scanimate.export.atlas.bake_atlas`): the mesh is written
            with the atlas's split vertices, ``TEXCOORD_0`` and the image as base colour, and
            without ``COLOR_0`` (glTF multiplies the two, which would darken the colours).
    """
    vertices, faces, colors = _check_mesh(vertices, faces, colors)
    joints = np.asarray(joints, dtype=np.float64).reshape(-1, 3)
    parents = [int(p) for p in parents]
    n_joints = len(joints)
    if np.shape(weights) != (len(vertices), n_joints):
        raise ValueError(f"weights must be ({len(vertices)}, {n_joints}), "
                         f"got {np.shape(weights)}")
    if len(parents) != n_joints or len(joint_names) != n_joints:
        raise ValueError(f"need {n_joints} parents and joint names")
    if any(p >= j for j, p in enumerate(parents)) or parents[0] != -1:
        raise ValueError("parents must list each joint after its parent, root first")
    clips = list(animations)
    if poses is not None:
        clips.insert(0, RigAnimation("pose", poses, trans, fps))
    names = [c.name for c in clips]
    if len(set(names)) != len(names):
        raise ValueError(f"animation names must be unique, got {names}")
    M = axis_transform(up, scale)
    R = M / float(scale)
    normals = _normals(vertices, faces) @ R.T.astype(np.float32)
    vertices, joints = vertices @ M.T, joints @ M.T
    weights = np.asarray(weights, dtype=np.float64)
    uvs = None
    if atlas is not None:
        if len(atlas.source) and atlas.source.max() >= len(vertices):
            raise ValueError("the texture atlas was baked on another mesh")
        vertices, normals, weights = (vertices[atlas.source], normals[atlas.source],
                                      weights[atlas.source])
        colors = None  # glTF multiplies COLOR_0 into the base colour: the texture alone
        faces, uvs = atlas.faces, atlas.uvs
    order, values = top_weights(weights, 4)
    order[values == 0] = 0  # glTF: unused slots point at joint 0
    builder = GlbBuilder()
    extra = {
        "JOINTS_0": builder.accessor(order.astype(np.uint8 if n_joints < 256 else np.uint16),
                                     target=ARRAY_BUFFER),
        "WEIGHTS_0": builder.accessor(values.astype(np.float32), target=ARRAY_BUFFER),
    }
    if atlas is not None:
        extra["TEXCOORD_0"] = builder.accessor(uvs.astype(np.float32), target=ARRAY_BUFFER)
        material = _textured_material(builder, atlas.png())
    else:
        material = _material(builder)
    prim = _primitive(builder, vertices, faces, colors, srgb, material, extra, normals)
    mesh = builder.add("meshes", {"name": "body", "primitives": [prim]})
    first_joint = len(builder.gltf["nodes"]) + 1
    mesh_node = builder.add("nodes", {"name": "body", "mesh": mesh, "skin": 0})
    for j in range(n_joints):
        offset = joints[j] - (joints[parents[j]] if parents[j] >= 0 else 0.0)
        node = {"name": str(joint_names[j]), "translation": [float(x) for x in offset]}
        children = [first_joint + c for c in range(n_joints) if parents[c] == j]
        if children:
            node["children"] = children
        builder.add("nodes", node)
    inverse_bind = np.repeat(np.eye(4)[None], n_joints, axis=0)
    inverse_bind[:, :3, 3] = -joints
    builder.add("skins", {
        "name": "skeleton", "joints": list(range(first_joint, first_joint + n_joints)),
        "skeleton": first_joint,
        "inverseBindMatrices": builder.accessor(inverse_bind.astype(np.float32)),
    })
    builder.gltf["scenes"][0]["nodes"] += [mesh_node, first_joint]
    builder.gltf["asset"]["extras"] = {"up": up, "scale": float(scale)}
    for clip in clips:
        write_pose_animation(builder, clip, joints, first_joint, R, float(scale))
    return builder.write(path)
