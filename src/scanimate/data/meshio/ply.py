"""PLY meshes (ascii and binary): a header check that catches corrupt counts before parsing,
trimesh's parser for the body, and the writer."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from scanimate.data.meshio.colour import colors_to_uint8
from scanimate.data.meshio.mesh import Mesh, mesh_from_raw
from scanimate.errors import InputError
from scanimate.utils.io import atomic_write

# PLY scalar type -> bytes, for the header sanity check below.
_PLY_SIZES = {
    "char": 1, "uchar": 1, "int8": 1, "uint8": 1,
    "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
    "int": 4, "uint": 4, "int32": 4, "uint32": 4,
    "float": 4, "float32": 4, "double": 8, "float64": 8,
}  # fmt: skip


def read_ply(data: bytes, path: Path, notes: list[str]) -> Mesh:
    """The mesh of a PLY file's bytes ``data`` (vertex colours and normals kept when present).

    Args:
        data: the file's bytes.
        path: the file, for messages.
        notes: warnings to raise once the parser's own are silenced (PLY adds none).

    Raises:
        InputError: a malformed or truncated header, or malformed vertices / faces.
    """
    _check_ply_header(data, path)
    from trimesh.exchange.ply import load_ply

    return mesh_from_raw(load_ply(io.BytesIO(data), prefer_color="vertex", skip_materials=True),
                         path)


def _check_ply_header(data: bytes, path: Path) -> None:
    """Reject malformed headers and element counts the file is too short to hold.

    This keeps a corrupt count (e.g. ``element vertex 99999999999``) from making the parser
    allocate huge arrays.
    """
    bad = "corrupt or unreadable PLY file"
    if not data.startswith(b"ply"):
        raise InputError(f"{bad} (does not start with 'ply')", path)
    end = data.find(b"end_header")
    if end < 0:
        raise InputError(f"{bad} (no 'end_header')", path)
    lines = data[:end].decode("ascii", errors="replace").splitlines()
    body = data[end + len(b"end_header") :]
    body = body[2:] if body.startswith(b"\r\n") else body[1:]
    fmt = None
    elements: list[list] = []  # [name, count, min_bytes, min_tokens, property names]
    for line in lines[1:]:
        tok = line.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format" and len(tok) >= 2:
            fmt = tok[1]
        elif tok[0] == "element" and len(tok) == 3:
            if not tok[2].isdigit():
                raise InputError(f"{bad} (element count {tok[2]!r})", path)
            elements.append([tok[1], int(tok[2]), 0, 0, set()])
        elif tok[0] == "property" and elements:
            types = tok[2:4] if len(tok) == 5 and tok[1] == "list" else tok[1:2]
            if len(tok) < 3 or any(t not in _PLY_SIZES for t in types):
                raise InputError(f"{bad} (bad property line {line.strip()[:60]!r})", path)
            elements[-1][2] += _PLY_SIZES[types[0]]
            elements[-1][3] += 1
            elements[-1][4].add(tok[-1])
        else:
            raise InputError(f"{bad} (bad header line {line.strip()[:60]!r})", path)
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"{bad} (unknown format {fmt!r})", path)
    if not any(e[0] == "vertex" and {"x", "y", "z"} <= e[4] for e in elements):
        raise InputError("no vertex positions (x, y, z) in the PLY header", path)
    # binary: every row needs its scalars' bytes; ascii: every value needs 2 chars ("0 ")
    ascii_ = fmt == "ascii"
    need = sum(e[1] * (2 * e[3] - 1 if ascii_ else e[2]) for e in elements if e[1])
    if need > len(body):
        raise InputError(f"{bad} (truncated: the header promises more data than it holds)", path)


def write_ply(path: Path, mesh: Mesh, binary: bool = True, positions: str = "double") -> None:
    """Write ``mesh`` atomically as a PLY: binary little-endian (or ascii), positions as
    doubles (exact) or floats (``positions="float"``), normals as floats, colours as uint8
    RGB."""
    with atomic_write(path, "wb") as handle:
        _write_ply(handle, mesh, binary, positions)


def _write_ply(handle, mesh: Mesh, binary: bool, positions: str = "double") -> None:
    groups = [("double", "<f8", "%.17g", ("x", "y", "z"), mesh.vertices) if positions == "double"
              else ("float", "<f4", "%.9g", ("x", "y", "z"), mesh.vertices)]
    if mesh.normals is not None:
        groups.append(("float", "<f4", "%.9g", ("nx", "ny", "nz"), mesh.normals))
    if mesh.colors is not None:
        rgb = colors_to_uint8(mesh.colors)
        groups.append(("uchar", "u1", "%d", ("red", "green", "blue"), rgb))
    header = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
              "comment written by scanimate", f"element vertex {mesh.n_vertices}"]
    header += [f"property {ply_type} {name}" for ply_type, _, _, names, _ in groups
               for name in names]
    header += [f"element face {mesh.n_faces}", "property list uchar int vertex_indices",
               "end_header"]
    handle.write(("\n".join(header) + "\n").encode("ascii"))
    if binary:
        fields = [(name, dtype) for _, dtype, _, names, _ in groups for name in names]
        table = np.zeros(mesh.n_vertices, dtype=fields)
        for _, _, _, names, values in groups:
            for name, column in zip(names, values.T, strict=True):
                table[name] = column
        face_table = np.zeros(mesh.n_faces, dtype=[("n", "u1"), ("idx", "<i4", (3,))])
        face_table["n"], face_table["idx"] = 3, mesh.faces
        handle.write(table.tobytes() + face_table.tobytes())
        return
    text = io.StringIO()
    if mesh.n_vertices:
        fmt = [f for _, _, f, names, _ in groups for _ in names]
        np.savetxt(text, np.concatenate([g[4].astype(np.float64) for g in groups], 1), fmt=fmt)
    if mesh.n_faces:
        np.savetxt(text, mesh.faces, fmt="3 %d %d %d")
    handle.write(text.getvalue().encode("ascii"))
