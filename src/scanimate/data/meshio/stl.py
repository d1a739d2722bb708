"""STL meshes (ascii and binary), read through trimesh's parser."""

from __future__ import annotations

import io
from pathlib import Path

from scanimate.data.meshio.mesh import Mesh, merge_duplicates, mesh_from_raw


def read_stl(data: bytes, path: Path, notes: list[str]) -> Mesh:
    """The mesh of an STL file's bytes ``data``. STL repeats every vertex at each of its
    corners, so vertices at exactly the same position are merged
    (:func:`scanimate.data.meshio.mesh.merge_duplicates`).

    Args:
        data: the file's bytes.
        path: the file, for messages.
        notes: warnings to raise once the parser's own are silenced (STL adds none).

    Raises:
        InputError: malformed vertices or faces.
    """
    from trimesh.exchange.stl import load_stl

    return merge_duplicates(mesh_from_raw(load_stl(io.BytesIO(data)), path))
