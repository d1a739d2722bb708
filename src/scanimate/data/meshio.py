"""Triangle meshes on disk: PLY (ascii / binary) and OBJ, with optional vertex colours and normals.

Parsing goes through trimesh's format readers (never "processing": vertices are neither
merged nor reordered), and every failure becomes a one-line :class:`InputError` naming the
file. Writing is atomic (see :mod:`scanimate.utils.io`): a crash never leaves a half-written
mesh behind.
"""

from __future__ import annotations

import copy
import io
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanimate.errors import InputError
from scanimate.mesh.boundary import boundary_loop_count
from scanimate.mesh.normals import face_areas
from scanimate.utils.io import atomic_write

MESH_SUFFIXES = (".ply", ".obj")

# PLY scalar type -> bytes, for the header sanity check below.
_PLY_SIZES = {
    "char": 1, "uchar": 1, "int8": 1, "uint8": 1,
    "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
    "int": 4, "uint": 4, "int32": 4, "uint32": 4,
    "float": 4, "float32": 4, "double": 8, "float64": 8,
}  # fmt: skip


@dataclass
class Mesh:
    """A triangle mesh.

    Attributes:
        vertices: (V, 3) float64 positions, metres unless stated otherwise.
        faces: (F, 3) int64 vertex indices, counter-clockwise seen from outside.
        colors: (V, 3) float32 RGB in [0, 1], or None.
        normals: (V, 3) float32 per-vertex normals, or None.
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray | None = None
    normals: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(self.faces)
        if faces.size and not np.issubdtype(faces.dtype, np.integer):
            raise ValueError(f"faces must be integers, got {faces.dtype}")
        self.faces = np.ascontiguousarray(faces, dtype=np.int64).reshape(-1, 3)
        v = len(self.vertices)
        if self.colors is not None:
            self.colors = _colors_to_float(np.asarray(self.colors))
            if self.colors.shape != (v, 3):
                raise ValueError(f"colors must be ({v}, 3), got {self.colors.shape}")
        if self.normals is not None:
            self.normals = np.ascontiguousarray(self.normals, dtype=np.float32)
            if self.normals.shape != (v, 3):
                raise ValueError(f"normals must be ({v}, 3), got {self.normals.shape}")

    n_vertices = property(lambda self: int(len(self.vertices)), doc="Number of vertices V.")
    n_faces = property(lambda self: int(len(self.faces)), doc="Number of triangles F.")

    def bounds(self) -> np.ndarray:
        """(2, 3) axis-aligned bounding box [min, max]; zeros for an empty mesh."""
        if not self.n_vertices:
            return np.zeros((2, 3))
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def diagonal(self) -> float:
        """Length of the bounding-box diagonal (same units as the vertices)."""
        lo, hi = self.bounds()
        return float(np.linalg.norm(hi - lo))

    def face_areas(self) -> np.ndarray:
        """(F,) float64 triangle areas (square units of the vertices), by
        :func:`scanimate.mesh.normals.face_areas`."""
        return face_areas(self.vertices, self.faces)

    def boundary_loops(self) -> int:
        """Number of boundary loops (holes and open rims); 0 for a closed mesh
        (:func:`scanimate.mesh.boundary.boundary_loop_count`)."""
        return boundary_loop_count(self.faces)

    def copy(self) -> Mesh:
        """A deep copy."""
        return copy.deepcopy(self)

    def scaled(self, factor: float) -> Mesh:
        """A copy with vertices multiplied by ``factor`` (e.g. 0.001 for mm -> m)."""
        out = self.copy()
        out.vertices *= factor
        return out

    def to_trimesh(self):
        """This mesh as a ``trimesh.Trimesh`` (``process=False``: nothing merged or reordered)."""
        import trimesh

        colors = None
        if self.colors is not None:
            colors = np.round(np.clip(self.colors, 0.0, 1.0) * 255).astype(np.uint8)
        normals = None if self.normals is None else self.normals.copy()
        return trimesh.Trimesh(self.vertices.copy(), self.faces.copy(), vertex_normals=normals,
                               vertex_colors=colors, process=False, validate=False)

    @classmethod
    def from_trimesh(cls, mesh, include_normals: bool = False) -> Mesh:
        """Convert a ``trimesh.Trimesh`` (keeps vertex colours; normals if asked)."""
        colors = None
        visual = getattr(mesh, "visual", None)
        if visual is not None and getattr(visual, "kind", None) == "vertex":
            colors = np.asarray(visual.vertex_colors)[:, :3]
        normals = np.asarray(mesh.vertex_normals) if include_normals else None
        return cls(np.asarray(mesh.vertices), np.asarray(mesh.faces), colors, normals)


def _colors_to_float(colors: np.ndarray) -> np.ndarray:
    """(V, 3|4) uint8 / uint16 / float colours -> (V, 3) float32 RGB in [0, 1]."""
    colors = np.asarray(colors)
    if colors.ndim != 2 or colors.shape[1] not in (3, 4):
        raise ValueError(f"colors must be (V, 3) or (V, 4), got {colors.shape}")
    colors = colors[:, :3]
    if np.issubdtype(colors.dtype, np.integer):
        big = colors.dtype.itemsize >= 2 and colors.size and colors.max() > 255
        out = colors.astype(np.float64) / (65535.0 if big else 255.0)
    else:
        out = colors.astype(np.float64)
        finite = out[np.isfinite(out)]
        if finite.size and finite.max() > 1.0 + 1e-6:  # floats written on a 0..255 scale
            out = out / 255.0
    return np.ascontiguousarray(np.clip(np.nan_to_num(out), 0.0, 1.0), dtype=np.float32)


# ----------------------------------------------------------------------------------------- read


def read_mesh(path: str | Path) -> Mesh:
    """Read a ``.ply`` (ascii or binary) or ``.obj`` triangle mesh.

    Polygons are fan-triangulated. Vertex colours (uint8 or float) become float RGB in [0, 1];
    normals are kept when the file has them. Materials and textures are ignored. A file with
    vertices but no faces gives a mesh with 0 faces (callers decide whether that is an error).

    Raises:
        InputError: missing, unsupported, unreadable or malformed file (one line, naming it).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputError(f"unsupported mesh format {suffix or '(none)'!r}; use .ply or .obj", path)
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
    kind, loader = ("PLY", _load_ply) if suffix == ".ply" else ("OBJ", _load_obj)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            if kind == "PLY":
                _check_ply_header(data, path)
            return _mesh_from_raw(loader(data), path)
        except InputError:
            raise
        except Exception as exc:  # trimesh raises anything from KeyError to struct.error
            detail = f"{type(exc).__name__}: {' '.join(str(exc).split())[:160]}"
            raise InputError(f"corrupt or unreadable {kind} file ({detail})", path) from exc


def _load_ply(data: bytes) -> dict:
    from trimesh.exchange.ply import load_ply

    return load_ply(io.BytesIO(data), prefer_color="vertex", skip_materials=True)


def _load_obj(data: bytes) -> dict:
    from trimesh.exchange.obj import load_obj

    text = data.decode("utf-8", errors="replace")
    out = load_obj(io.StringIO(text), resolver=None, skip_materials=True, maintain_order=True,
                   group_material=False)
    parts = list(out.get("geometry", {}).values())
    if not parts:  # vertices only (or nothing): a point cloud
        return {"vertices": out.get("vertices", np.zeros((0, 3))), "faces": None}
    if len(parts) == 1:
        return parts[0]
    # several objects: concatenate positions and faces (attributes are dropped)
    verts = [np.reshape(p["vertices"], (-1, 3)) for p in parts]
    offsets = np.cumsum([0] + [len(v) for v in verts])
    faces = [np.reshape(p.get("faces", []), (-1, 3)).astype(np.int64) + o
             for p, o in zip(parts, offsets, strict=False)]
    return {"vertices": np.concatenate(verts), "faces": np.concatenate(faces)}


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


def _faces_from_raw(raw_faces, path: Path) -> np.ndarray:
    """Triangles from trimesh's face output: (F, 3|4) array, or a ragged list of polygons."""
    from trimesh.geometry import triangulate_quads

    if raw_faces is None:
        return np.zeros((0, 3), dtype=np.int64)
    if isinstance(raw_faces, np.ndarray) and raw_faces.dtype != object and raw_faces.ndim != 2:
        raise InputError(f"faces have shape {raw_faces.shape}, expected polygons", path)
    tri = triangulate_quads(raw_faces, dtype=np.int64)
    return np.asarray(tri, dtype=np.int64).reshape(-1, 3)


def _mesh_from_raw(raw: dict, path: Path) -> Mesh:
    if not isinstance(raw, dict) or raw.get("vertices") is None:
        raise InputError("no vertex positions (x, y, z) in the file", path)
    try:
        vertices = np.asarray(raw["vertices"], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError("vertex positions are not numbers", path) from exc
    if vertices.size == 0:
        vertices = vertices.reshape(0, 3)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise InputError(f"vertex positions have shape {vertices.shape}, expected (V, 3)", path)
    faces = _faces_from_raw(raw.get("faces"), path)
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        lo, hi = faces.min(), faces.max()
        raise InputError(f"face index out of range ({lo}..{hi}, {len(vertices)} vertices)", path)
    # colours / normals that do not match the vertices are dropped
    colors, normals = (np.asarray(raw.get(k, None)) for k in ("vertex_colors", "vertex_normals"))
    ok_colors = colors.ndim == 2 and len(colors) == len(vertices) and colors.shape[1] in (3, 4)
    try:
        return Mesh(vertices, faces, colors if ok_colors else None,
                    normals if normals.shape == vertices.shape else None)
    except (TypeError, ValueError) as exc:
        raise InputError(f"malformed vertex attributes ({exc})", path) from exc


# ---------------------------------------------------------------------------------------- write


def write_mesh(path: str | Path, mesh: Mesh, binary: bool = True) -> None:
    """Write ``mesh`` to a ``.ply`` (binary little-endian by default, or ascii) or ``.obj`` file.

    Positions are written as doubles in PLY (exact round trip), colours as uint8 RGB, normals
    as floats. The write is atomic: on failure the destination is left untouched.

    Args:
        path: destination; the suffix picks the format. Missing parent folders are created.
        mesh: the mesh to write.
        binary: PLY only: binary (True) or ascii (False).

    Raises:
        InputError: unsupported suffix.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".ply":
        with atomic_write(path, "wb") as handle:
            _write_ply(handle, mesh, binary)
    elif suffix == ".obj":
        with atomic_write(path, "w", newline="\n") as handle:
            _write_obj(handle, mesh)
    else:
        raise InputError(f"cannot write mesh format {suffix or '(none)'!r}; use .ply or .obj", path)


def _write_ply(handle, mesh: Mesh, binary: bool) -> None:
    groups = [("double", "<f8", "%.17g", ("x", "y", "z"), mesh.vertices)]
    if mesh.normals is not None:
        groups.append(("float", "<f4", "%.9g", ("nx", "ny", "nz"), mesh.normals))
    if mesh.colors is not None:
        rgb = np.round(np.clip(mesh.colors, 0.0, 1.0) * 255).astype(np.uint8)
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


def _write_obj(handle, mesh: Mesh) -> None:
    handle.write("# written by scanimate\n")
    if mesh.n_vertices:
        if mesh.colors is not None:
            rows = np.concatenate([mesh.vertices, mesh.colors.astype(np.float64)], axis=1)
            np.savetxt(handle, rows, fmt="v %.17g %.17g %.17g %.6g %.6g %.6g")
        else:
            np.savetxt(handle, mesh.vertices, fmt="v %.17g %.17g %.17g")
    if mesh.normals is not None and mesh.n_vertices:
        np.savetxt(handle, mesh.normals.astype(np.float64), fmt="vn %.9g %.9g %.9g")
    if mesh.n_faces:
        one = mesh.faces + 1
        if mesh.normals is not None:
            np.savetxt(handle, np.repeat(one, 2, axis=1), fmt="f %d//%d %d//%d %d//%d")
        else:
            np.savetxt(handle, one, fmt="f %d %d %d")
