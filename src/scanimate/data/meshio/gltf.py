"""glTF 2.0 meshes, the one reader of them: scans (GLB / glTF, every mesh node of the scene,
through trimesh's parser) for :func:`scanimate.data.meshio.read_mesh`, and the binary container
itself (:func:`read_glb`: the JSON document and typed accessors) for the files that
:mod:`scanimate.export` writes and reads back.

glTF's ``COLOR_0`` is linear; both readers return sRGB colours
(:func:`scanimate.data.meshio.colour.linear_to_srgb`). Matrices are stored column-major, as
glTF requires, and returned row-major (so ``m @ p`` works) by :meth:`Glb.accessor`.

Specification: https://registry.khronos.org/glTF/specs/2.0/glTF-2.0.html
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanimate.data.meshio.colour import image_array, linear_to_srgb, sample_texture
from scanimate.data.meshio.mesh import Mesh, merge_duplicates
from scanimate.errors import InputError

MAGIC = 0x46546C67  # b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
COMPONENT = {  # numpy dtype -> glTF componentType
    np.dtype(np.int8): 5120, np.dtype(np.uint8): 5121, np.dtype(np.int16): 5122,
    np.dtype(np.uint16): 5123, np.dtype(np.uint32): 5125, np.dtype(np.float32): 5126,
}
DTYPE = {v: k for k, v in COMPONENT.items()}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
"""Components per element of each accessor type."""

MeshTuple = tuple[np.ndarray, np.ndarray, "np.ndarray | None"]


# ---------------------------------------------------------------------------- the container


def _glb_problem(data: bytes) -> str | None:
    """What is wrong with a GLB's 12-byte header (magic, version 2, total length), or None:
    catches truncation before any chunk is read."""
    if len(data) < 20 or struct.unpack_from("<I", data, 0)[0] != MAGIC:
        return "no glTF header"
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        return f"glTF version {version}, expected 2"
    if length > len(data):
        return f"truncated: {len(data)} of {length} bytes"
    return None


@dataclass
class Glb:
    """A parsed GLB: the JSON document and the binary chunk."""

    gltf: dict
    blob: bytes

    def accessor(self, index: int) -> np.ndarray:
        """Accessor ``index`` as an array: (N,) for SCALAR, (N, k) for VECk, (N, 4, 4) row-major
        for MAT4; normalized integer data is returned as float32 in [0, 1] (or [-1, 1])."""
        acc = self.gltf["accessors"][index]
        dtype = DTYPE[acc["componentType"]].newbyteorder("<")
        width, count = WIDTH[acc["type"]], acc["count"]
        view = self.gltf["bufferViews"][acc["bufferView"]]
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        stride = view.get("byteStride", dtype.itemsize * width)
        if count:
            out = np.array(np.ndarray((count, width), dtype, buffer=self.blob, offset=start,
                                      strides=(stride, dtype.itemsize)))
        else:
            out = np.zeros((0, width), dtype)
        if acc.get("normalized"):
            out = out.astype(np.float32) / np.float32(np.iinfo(dtype).max)
        if acc["type"] == "SCALAR":
            return out[:, 0]
        if acc["type"] == "MAT4":
            return out.reshape(count, 4, 4).transpose(0, 2, 1)
        return out


def read_glb(path: str | Path) -> Glb:
    """Parse a .glb file: one JSON chunk and (optionally) one binary chunk, plain accessors.

    Raises:
        OSError: the file cannot be read.
        ValueError: not a complete version-2 GLB, or one without a JSON chunk.
    """
    data = Path(path).read_bytes()
    problem = _glb_problem(data)
    if problem is not None:
        raise ValueError(f"not a glTF 2.0 binary file ({problem})")
    total = struct.unpack_from("<I", data, 8)[0]
    offset, gltf, blob = 12, None, b""
    while offset + 8 <= total:
        length, kind = struct.unpack_from("<II", data, offset)
        chunk = data[offset + 8: offset + 8 + length]
        if kind == CHUNK_JSON:
            gltf = json.loads(chunk.decode("utf-8"))
        elif kind == CHUNK_BIN:
            blob = chunk
        offset += 8 + length
    if gltf is None:
        raise ValueError("GLB has no JSON chunk")
    return Glb(gltf, blob)


def read_glb_mesh(path: str | Path, mesh: int = 0, srgb: bool = True) -> MeshTuple:
    """(vertices (V, 3) float64, faces (F, 3) int64, colors (V, 3) float64 or None) of one
    mesh's first primitive of a GLB, as stored (no node transform, no merging); ``COLOR_0``
    converted back to sRGB when ``srgb``, else linear as stored."""
    glb = read_glb(path)
    prim = glb.gltf["meshes"][mesh]["primitives"][0]
    attrs = prim["attributes"]
    vertices = glb.accessor(attrs["POSITION"]).astype(np.float64)
    faces = glb.accessor(prim["indices"]).astype(np.int64).reshape(-1, 3)
    colors = None
    if "COLOR_0" in attrs:
        colors = glb.accessor(attrs["COLOR_0"])[:, :3].astype(np.float64)
        colors = linear_to_srgb(colors) if srgb else colors
    return vertices, faces, colors


# ------------------------------------------------------------------------------------ scans


def read_gltf(data: bytes, path: Path, notes: list[str]) -> Mesh:
    """Every triangle mesh of a GLB / glTF scene (``path``'s suffix says which), transformed
    to world space and concatenated; colours from ``COLOR_0`` or the base-colour texture.
    glTF duplicates vertices at UV seams, so vertices at exactly the same position are merged
    (:func:`scanimate.data.meshio.mesh.merge_duplicates`).

    Args:
        data: the file's bytes (a ``.gltf`` reads its buffers from ``path``'s folder).
        path: the file.
        notes: warnings to raise once the parser's own are silenced.

    Raises:
        InputError: a GLB with a bad or truncated header, face indices out of range.
    """
    import trimesh

    kind = "glb" if path.suffix.lower() == ".glb" else "gltf"
    if kind == "glb" and (problem := _glb_problem(data)) is not None:
        raise InputError(f"corrupt or unreadable GLB file ({problem})", path)
    scene = trimesh.load(str(path), file_type=kind, process=False, force="scene")
    verts, faces, colors = [], [], []
    offset = 0
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        geom = scene.geometry.get(name)
        if geom is None or not hasattr(geom, "vertices"):
            continue
        v = np.asarray(geom.vertices, dtype=np.float64).reshape(-1, 3)
        v = v @ np.asarray(transform)[:3, :3].T + np.asarray(transform)[:3, 3]
        f = np.asarray(getattr(geom, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
        if np.linalg.det(np.asarray(transform)[:3, :3]) < 0:
            f = f[:, ::-1]  # a mirroring node flips the winding
        verts.append(v)
        faces.append(f + offset)
        colors.append(_gltf_colors(geom, len(v), notes))
        offset += len(v)
    if not verts:
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    if all(c is None for c in colors):
        color = None
    else:
        color = np.concatenate([np.full((len(v), 3), 0.5) if c is None else c
                                for v, c in zip(verts, colors, strict=True)])
    vertices = np.concatenate(verts)
    faces_all = np.concatenate(faces)
    if faces_all.size and (faces_all.min() < 0 or faces_all.max() >= len(vertices)):
        raise InputError("face index out of range", path)
    return merge_duplicates(Mesh(vertices, faces_all, color))


def _gltf_colors(geom, n: int, notes: list[str]) -> np.ndarray | None:
    """(n, 3) sRGB colours of one glTF primitive (COLOR_0 or its base-colour texture)."""
    visual = getattr(geom, "visual", None)
    kind = getattr(visual, "kind", None)
    if kind == "vertex":
        rgb = np.asarray(visual.vertex_colors)
        if rgb.ndim != 2 or rgb.shape[0] != n or rgb.shape[1] < 3:
            return None
        rgb = rgb[:, :3]
        # trimesh hands COLOR_0 over as stored (uint8); glTF stores it linear
        return linear_to_srgb(rgb.astype(np.float64) / 255.0)
    if kind == "texture" and getattr(visual, "uv", None) is not None:
        material = visual.material
        image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
        uv = np.asarray(visual.uv, dtype=np.float64)
        if image is None or uv.shape != (n, 2):
            return None
        return sample_texture(image_array(image), uv)
    return None
