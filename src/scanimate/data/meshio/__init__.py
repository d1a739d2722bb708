"""Triangle meshes on disk: PLY (ascii / binary) and OBJ, with optional vertex colours and normals.

Reading also takes textured OBJ (MTL + image), GLB / glTF (vertex colours or a base-colour
texture) and STL, as real scanners write them (see :func:`read_mesh`); writing is PLY / OBJ.
Both also take the project's own compact ``.npz`` (:data:`ARRAYS_SUFFIX`).
Parsing goes through trimesh's format readers (never "processing": PLY / OBJ vertices are
neither merged nor reordered), and every failure becomes a one-line :class:`InputError` naming
the file; a problem the reader can get past (a missing texture image) is a one-line
:class:`MeshWarning`. Writing is atomic (see :mod:`scanimate.utils.io`): a crash never leaves
a half-written mesh behind.

One module a format: :mod:`~scanimate.data.meshio.ply`, :mod:`~scanimate.data.meshio.obj`
(with MTL and textures), :mod:`~scanimate.data.meshio.stl`, :mod:`~scanimate.data.meshio.gltf`
and :mod:`~scanimate.data.meshio.compact`; :mod:`~scanimate.data.meshio.mesh` holds the
:class:`Mesh` type and :mod:`~scanimate.data.meshio.colour` the colour conversions (sRGB).
This module dispatches on the file's suffix.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from scanimate.data.meshio import compact, gltf, obj, ply, stl
from scanimate.data.meshio.colour import linear_to_srgb, sample_texture, srgb_to_linear
from scanimate.data.meshio.compact import (
    ARRAYS_SUFFIX,
    ARRAYS_ZLIB_LEVEL,
    SCAN_ARRAYS_SUFFIX,
    pack_faces,
    pack_positions,
    referenced_files,
    unpack_faces,
    unpack_positions,
)
from scanimate.data.meshio.mesh import Mesh, MeshWarning
from scanimate.errors import InputError

__all__ = [
    "ARRAYS_SUFFIX", "ARRAYS_ZLIB_LEVEL", "MESH_SUFFIXES", "READ_SUFFIXES", "SCAN_ARRAYS_SUFFIX",
    "Mesh", "MeshWarning", "linear_to_srgb", "pack_faces", "pack_positions", "read_mesh",
    "referenced_files", "sample_texture", "scan_stem", "srgb_to_linear", "unpack_faces",
    "unpack_positions", "write_mesh",
]

MESH_SUFFIXES = (".ply", ".obj")
"""Formats the project writes (and lists in mesh folders)."""
READ_SUFFIXES = (".ply", ".obj", ".glb", ".gltf", ".stl")
"""Formats :func:`read_mesh` reads as scans."""

Reader = Callable[[bytes, Path, list[str]], Mesh]
"""A format's reader: (the file's bytes, the file, notes to warn with) -> the mesh."""
_READERS: dict[str, tuple[str, Reader]] = {
    ".ply": ("PLY", ply.read_ply), ".obj": ("OBJ", obj.read_obj), ".stl": ("STL", stl.read_stl),
    ".glb": ("GLB", gltf.read_gltf), ".gltf": ("glTF", gltf.read_gltf),
}
"""suffix -> (the format's name in messages, its reader); the keys are :data:`READ_SUFFIXES`."""


def scan_stem(path: str | Path) -> str | None:
    """The frame id that a scan folder gives ``path``: the stem of a file the reader takes as
    a scan (:data:`READ_SUFFIXES`), the name less :data:`SCAN_ARRAYS_SUFFIX` for a compact
    scan, None for any other file (a body fit's ``.npz`` included)."""
    name = Path(path).name
    if name.lower().endswith(SCAN_ARRAYS_SUFFIX):
        return name[: -len(SCAN_ARRAYS_SUFFIX)] or None
    suffix = Path(name).suffix.lower()
    return Path(name).stem if suffix in READ_SUFFIXES else None


def read_mesh(path: str | Path) -> Mesh:
    """Read a ``.ply`` (ascii or binary), ``.obj``, ``.glb`` / ``.gltf`` or ``.stl`` triangle mesh
    (or the project's compact ``.npz``, :data:`ARRAYS_SUFFIX`).

    Polygons are fan-triangulated; vertices are in the file's own unit (no conversion; see
    :mod:`scanimate.data.units` to detect it). Colours become float RGB in [0, 1] (sRGB):

    * PLY / OBJ vertex colours (uint8 or float), as stored; normals are kept when present.
    * OBJ with ``mtllib`` + ``map_Kd`` + per-corner UVs (``f v/vt``): the texture is sampled
      bilinearly at every corner's UV, and a vertex gets the mean of its corners' samples, so
      a vertex on a UV seam is *not* split: the vertices stay exactly the file's ``v`` lines
      (a closed scan stays closed, its hole count and topology are those of the file). A
      missing MTL or image: a :class:`MeshWarning` and no colour.
    * GLB / glTF: every mesh node, with its scene transform; ``COLOR_0`` (linear, per the
      glTF spec) converted to sRGB, or the base-colour texture sampled at each vertex's UV.
      glTF and STL duplicate vertices (at UV seams, and STL at every corner), so vertices at
      exactly the same position are merged (first occurrence order, colours averaged).

    A file with vertices but no faces gives a mesh with 0 faces (callers decide whether that
    is an error).

    Raises:
        InputError: missing, unsupported, unreadable or malformed file (one line, naming it).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ARRAYS_SUFFIX and path.is_file():
        return compact.read_arrays(path)
    if suffix not in _READERS:
        known = ", ".join(READ_SUFFIXES)
        raise InputError(f"unsupported mesh format {suffix or '(none)'!r}; use {known}", path)
    if not path.exists():
        raise InputError("mesh file not found", path)
    if path.is_dir():
        raise InputError("is a directory, expected a mesh file", path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read mesh file: {exc.strerror or exc}", path) from exc
    if not data.strip():
        raise InputError("mesh file is empty", path)
    kind, reader = _READERS[suffix]
    notes: list[str] = []  # warnings, raised once the readers' own warnings are silenced
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            mesh = reader(data, path, notes)
        except InputError:
            raise
        except Exception as exc:  # trimesh raises anything from KeyError to struct.error
            detail = f"{type(exc).__name__}: {' '.join(str(exc).split())[:160]}"
            raise InputError(f"corrupt or unreadable {kind} file ({detail})", path) from exc
    for note in notes:
        warnings.warn(f"{path}: {note}", MeshWarning, stacklevel=2)
    return mesh


def write_mesh(path: str | Path, mesh: Mesh, binary: bool = True,
               positions: str = "double", topology: str | None = None,
               level: int | None = ARRAYS_ZLIB_LEVEL) -> None:
    """Write ``mesh`` to a ``.ply`` (binary little-endian by default, or ascii) or ``.obj``
    file, or to the project's compact ``.npz`` (:data:`ARRAYS_SUFFIX`: float32 positions as
    :func:`pack_positions`, faces as :func:`pack_faces` in their given order, uint8 colours
    one channel after the other, no normals, zlib-compressed; exact for float32 positions).

    Positions are written as doubles in PLY (exact round trip) unless ``positions="float"``
    (float32: half the bytes, rounding below a micrometre on a body), colours as uint8 RGB,
    normals as floats. The write is atomic: on failure the destination is left untouched.

    Args:
        path: destination; the suffix picks the format. Missing parent folders are created.
        mesh: the mesh to write.
        binary: PLY only: binary (True) or ascii (False).
        positions: PLY only: "double" or "float".
        topology: ``.npz`` only: the file name of a sibling ``.npz`` holding this mesh's faces
            and colours (a mesh of the same topology, written before); only the vertices are
            written here. The caller vouches that the topology matches.
        level: ``.npz`` only: the zlib level, 1 to 9, or None for numpy's default.

    Raises:
        InputError: unsupported suffix.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if positions not in ("double", "float"):
        raise ValueError(f"positions must be 'double' or 'float', got {positions!r}")
    if suffix == ".ply":
        ply.write_ply(path, mesh, binary, positions)
    elif suffix == ".obj":
        obj.write_obj(path, mesh)
    elif suffix == ARRAYS_SUFFIX:
        compact.write_arrays(path, mesh, topology, level)
    else:
        raise InputError(f"cannot write mesh format {suffix or '(none)'!r}; use .ply, .obj or "
                         f".npz", path)
