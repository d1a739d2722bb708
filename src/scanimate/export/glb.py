"""A minimal binary glTF 2.0 (GLB) container writer: build the JSON + one binary buffer.

Only what scanimate writes is supported: one buffer, tightly packed buffer views aligned to 4
bytes, plain (non-sparse) accessors. Matrices are given row-major and stored column-major as
glTF requires. The files are read back by the data layer's glTF reader
(:func:`scanimate.data.meshio.gltf.read_glb`), which shares this module's format constants.

Specification: https://registry.khronos.org/glTF/specs/2.0/glTF-2.0.html
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from scanimate.data.meshio.gltf import CHUNK_BIN, CHUNK_JSON, COMPONENT, MAGIC, WIDTH
from scanimate.utils.io import atomic_write_bytes

ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963


def _pad(data: bytes, filler: bytes) -> bytes:
    return data + filler * (-len(data) % 4)


@dataclass
class GlbBuilder:
    """Accumulates a glTF document and its binary buffer.

    Attributes:
        gltf: the JSON document (a dict), with empty top-level lists ready to append to.
    """

    gltf: dict = field(default_factory=lambda: {
        "asset": {"version": "2.0", "generator": "scanimate"},
        "scene": 0, "scenes": [{"nodes": []}], "nodes": [], "meshes": [],
        "materials": [], "accessors": [], "bufferViews": [], "buffers": [],
    })
    _blob: bytearray = field(default_factory=bytearray)

    def add(self, key: str, item: dict) -> int:
        """Append ``item`` to the top-level list ``key``; returns its index."""
        self.gltf.setdefault(key, []).append(item)
        return len(self.gltf[key]) - 1

    def view(self, data: bytes, target: int | None = None) -> int:
        """Store bytes as a new buffer view (4-byte aligned); returns its index."""
        self._blob.extend(b"\0" * (-len(self._blob) % 4))
        entry = {"buffer": 0, "byteOffset": len(self._blob), "byteLength": len(data)}
        if target is not None:
            entry["target"] = target
        self._blob.extend(data)
        return self.add("bufferViews", entry)

    def accessor(
        self,
        array: np.ndarray,
        kind: str | None = None,
        target: int | None = None,
        normalized: bool = False,
        bounds: bool = False,
    ) -> int:
        """Store an array as an accessor.

        Args:
            array: (N,), (N, k) or (N, 4, 4) array of a glTF component type (float32, uint8,
                uint16, uint32, int8, int16). (N, 4, 4) matrices are given row-major.
            kind: "SCALAR", "VEC2".."VEC4", "MAT4"; inferred from the shape when None.
            target: ARRAY_BUFFER for vertex attributes, ELEMENT_ARRAY_BUFFER for indices.
            normalized: integer data read as [0, 1] (e.g. uint8 colours).
            bounds: write per-component ``min`` / ``max`` (required for POSITION and for
                animation inputs).

        Returns:
            the accessor index.
        """
        array = np.asarray(array)
        if array.dtype not in COMPONENT:
            raise TypeError(f"no glTF component type for {array.dtype}")
        if kind is None:
            kind = ("SCALAR" if array.ndim == 1 else "MAT4" if array.shape[1:] == (4, 4)
                    else f"VEC{array.shape[1]}")
        flat = array.transpose(0, 2, 1) if kind == "MAT4" else array
        flat = np.ascontiguousarray(flat).reshape(len(array), WIDTH[kind])
        entry = {
            "bufferView": self.view(flat.astype(flat.dtype.newbyteorder("<")).tobytes(), target),
            "componentType": COMPONENT[array.dtype], "count": len(array), "type": kind,
        }
        if normalized:
            entry["normalized"] = True
        if bounds and len(array):
            cast = float if array.dtype.kind == "f" else int
            entry["min"] = [cast(x) for x in flat.min(0)]
            entry["max"] = [cast(x) for x in flat.max(0)]
        return self.add("accessors", entry)

    def to_bytes(self) -> bytes:
        """The GLB file: 12-byte header, JSON chunk, BIN chunk."""
        gltf = dict(self.gltf)
        gltf["buffers"] = [{"byteLength": len(self._blob)}]
        gltf = {k: v for k, v in gltf.items() if v != []}
        text = _pad(json.dumps(gltf, separators=(",", ":")).encode("utf-8"), b" ")
        blob = _pad(bytes(self._blob), b"\0")
        total = 12 + 8 + len(text) + 8 + len(blob)
        return b"".join([
            struct.pack("<III", MAGIC, 2, total),
            struct.pack("<II", len(text), CHUNK_JSON), text,
            struct.pack("<II", len(blob), CHUNK_BIN), blob,
        ])

    def write(self, path: str | Path) -> Path:
        """Write the GLB atomically; returns the path."""
        atomic_write_bytes(path, self.to_bytes())
        return Path(path)


def node_matrix(node: dict) -> np.ndarray:
    """(4, 4) local transform of a glTF node: ``matrix`` or T * R * S (quaternion xyzw)."""
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    out = np.eye(4)
    out[:3, :3] = quat_to_matrix(np.asarray(node.get("rotation", [0, 0, 0, 1]), float))
    out[:3, :3] *= np.asarray(node.get("scale", [1, 1, 1]), float)[None, :]
    out[:3, 3] = node.get("translation", [0, 0, 0])
    return out


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (x, y, z, w) -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ], axis=-1).reshape(q.shape[:-1] + (3, 3))


def axis_angle_to_quat(rotvec: np.ndarray) -> np.ndarray:
    """(..., 3) axis-angle (radians) -> (..., 4) unit quaternions (x, y, z, w), w >= 0."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    half = 0.5 * angle
    small = angle < 1e-8
    # sin(a/2) / a, with its Taylor series near 0
    factor = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate([rotvec * factor, np.cos(half)], axis=-1)

