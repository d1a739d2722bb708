"""Triangle meshes on disk: PLY (ascii / binary) and OBJ, with optional vertex colours and normals.

Reading also takes textured OBJ (MTL + image), GLB / glTF (vertex colours or a base-colour
texture) and STL, as real scanners write them (see :func:`read_mesh`); writing is PLY / OBJ.
Both also take the project's own compact ``.npz`` (:data:`ARRAYS_SUFFIX`).
Parsing goes through trimesh's format readers (never "processing": PLY / OBJ vertices are
neither merged nor reordered), and every failure becomes a one-line :class:`InputError` naming
the file; a problem the reader can get past (a missing texture image) is a one-line
:class:`MeshWarning`. Writing is atomic (see :mod:`scanimate.utils.io`): a crash never leaves
a half-written mesh behind.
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
from scanimate.utils.io import atomic_save_npz, atomic_write

MESH_SUFFIXES = (".ply", ".obj")
"""Formats the project writes (and lists in mesh folders)."""
READ_SUFFIXES = (".ply", ".obj", ".glb", ".gltf", ".stl")
"""Formats :func:`read_mesh` reads as scans."""
ARRAYS_SUFFIX = ".npz"
"""The project's compact mesh, one compressed ``.npz``: float32 positions, int32 faces and,
optionally, uint8 colours, stored so that they compress well (see :func:`write_mesh`; the
plain ``vertices`` (V, 3), ``faces`` (F, 3) and ``colors`` (V, 3) arrays of older files read
too). The synthetic subjects' ground truth (``gt/<id>.npz``) and the scans that ``synth`` and
``fit`` write (:data:`SCAN_ARRAYS_SUFFIX`) use it. Meshes that share one topology (every frame
of a subject's ground truth) may hold only their vertices and ``topology``, the file name of a
sibling ``.npz`` of this kind in the same folder whose faces and colours they take
(:func:`referenced_files`). :func:`read_mesh` and :func:`write_mesh` take it."""
ARRAYS_ZLIB_LEVEL = 4
"""zlib level of the compact mesh: close to numpy's default level in size and much faster to
write (``scripts/bench_mesh_arrays.py`` measures both)."""
SCAN_ARRAYS_SUFFIX = ".mesh.npz"
"""The name ending of a compact mesh (:data:`ARRAYS_SUFFIX`) that scan folders list as a scan:
``frames/<id>.mesh.npz`` (a plain ``frames/<id>.npz`` is the frame's body fit)."""
_KINDS = {".ply": "PLY", ".obj": "OBJ", ".glb": "GLB", ".gltf": "glTF", ".stl": "STL"}


class MeshWarning(UserWarning):
    """A mesh file read with something left out (e.g. its texture image is missing)."""


def scan_stem(path: str | Path) -> str | None:
    """The frame id that a scan folder gives ``path``: the stem of a file the reader takes as
    a scan (:data:`READ_SUFFIXES`), the name less :data:`SCAN_ARRAYS_SUFFIX` for a compact
    scan, None for any other file (a body fit's ``.npz`` included)."""
    name = Path(path).name
    if name.lower().endswith(SCAN_ARRAYS_SUFFIX):
        return name[: -len(SCAN_ARRAYS_SUFFIX)] or None
    suffix = Path(name).suffix.lower()
    return Path(name).stem if suffix in READ_SUFFIXES else None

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
            colors = _colors_to_uint8(self.colors)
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


def _colors_to_uint8(colors: np.ndarray) -> np.ndarray:
    """(V, 3) float colours in [0, 1] -> (V, 3) uint8 (rounded, clipped)."""
    return np.round(np.clip(colors, 0.0, 1.0) * 255).astype(np.uint8)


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
        return _read_arrays(path)
    if suffix not in READ_SUFFIXES:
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
    kind = _KINDS[suffix]
    notes: list[str] = []  # warnings, raised once the readers' own warnings are silenced
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            if kind == "PLY":
                _check_ply_header(data, path)
                mesh = _mesh_from_raw(_load_ply(data), path)
            elif kind == "OBJ":
                mesh = _read_obj(data, path, notes)
            elif kind == "STL":
                mesh = _merge_duplicates(_mesh_from_raw(_load_stl(data), path))
            else:
                if kind == "GLB":
                    _check_glb_header(data, path)
                mesh = _merge_duplicates(_read_gltf(path, kind, notes))
        except InputError:
            raise
        except Exception as exc:  # trimesh raises anything from KeyError to struct.error
            detail = f"{type(exc).__name__}: {' '.join(str(exc).split())[:160]}"
            raise InputError(f"corrupt or unreadable {kind} file ({detail})", path) from exc
    for note in notes:
        warnings.warn(f"{path}: {note}", MeshWarning, stacklevel=2)
    return mesh


def _load_arrays(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a compact mesh file, decoded to ``vertices`` (V, 3) float32, ``faces``
    (F, 3) int64, ``colors`` (V, 3) uint8 and ``topology`` (a 0-d string), those it holds."""
    try:
        with np.load(path, allow_pickle=False) as data:
            raw = {k: data[k] for k in data.files if k in _ARRAY_KEYS}
    except FileNotFoundError as exc:
        raise InputError("mesh arrays file not found", path) from exc
    except Exception as exc:
        raise InputError(f"corrupt or unreadable mesh arrays ({type(exc).__name__})",
                         path) from exc
    out = {k: raw[k] for k in ("vertices", "faces", "colors", "topology") if k in raw}
    try:
        if "vertex_bytes" in raw:
            out["vertices"] = unpack_positions(raw["vertex_bytes"])
        if "face_steps" in raw:
            out["faces"] = unpack_faces(raw["face_steps"])
        if "color_planes" in raw:
            planes = raw["color_planes"]
            if planes.dtype != np.uint8 or planes.ndim != 2 or planes.shape[0] != 3:
                raise ValueError(f"color planes must be (3, V) uint8, got {planes.shape}")
            out["colors"] = np.ascontiguousarray(planes.T)
    except ValueError as exc:
        raise InputError(f"malformed mesh arrays ({exc})", path) from exc
    return out


_ARRAY_KEYS = ("vertices", "faces", "colors", "topology", "vertex_bytes", "face_steps",
               "color_planes")


def pack_positions(vertices: np.ndarray) -> np.ndarray:
    """(V, 3) positions -> (3, 4, V) uint8: the float32 bytes of x, y and z, each byte rank in
    its own row ("byte shuffling"), which zlib compresses better than the plain floats. Exact
    for float32 (:func:`unpack_positions` inverts it)."""
    planes = np.ascontiguousarray(np.asarray(vertices, dtype="<f4").reshape(-1, 3).T)
    return np.ascontiguousarray(planes.view(np.uint8).reshape(3, -1, 4).transpose(0, 2, 1))


def unpack_positions(packed: np.ndarray) -> np.ndarray:
    """(3, 4, V) uint8 from :func:`pack_positions` -> (V, 3) float32.

    Raises:
        ValueError: not a (3, 4, V) uint8 array.
    """
    if packed.dtype != np.uint8 or packed.ndim != 3 or packed.shape[:2] != (3, 4):
        raise ValueError(f"vertex bytes must be (3, 4, V) uint8, got {packed.shape}")
    planes = np.ascontiguousarray(packed.transpose(0, 2, 1)).view("<f4")[..., 0]
    return np.ascontiguousarray(planes.T, dtype=np.float32)


def pack_faces(faces: np.ndarray) -> np.ndarray:
    """(F, 3) vertex indices -> (3, F) int32 steps: each face's first index less the previous
    face's first, and its second and third less its own first. Small numbers, which compress
    well, when faces come in order of their first index
    (:func:`scanimate.mesh.topology.sort_faces`); exact for any order (:func:`unpack_faces`
    inverts it)."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    steps = np.empty((3, len(f)), dtype=np.int64)
    steps[0] = np.diff(f[:, 0], prepend=0)
    steps[1:] = (f[:, 1:] - f[:, :1]).T
    return steps.astype(np.int32)


def unpack_faces(steps: np.ndarray) -> np.ndarray:
    """(3, F) int32 steps from :func:`pack_faces` -> (F, 3) int64 vertex indices.

    Raises:
        ValueError: not a (3, F) integer array.
    """
    if not np.issubdtype(steps.dtype, np.integer) or steps.ndim != 2 or steps.shape[0] != 3:
        raise ValueError(f"face steps must be (3, F) integers, got {steps.shape}")
    s = steps.astype(np.int64)
    first = np.cumsum(s[0])
    return np.stack([first, first + s[1], first + s[2]], axis=1)


def _topology_path(path: Path, arrays: dict[str, np.ndarray]) -> Path | None:
    """The sibling file that a shared-topology ``.npz`` names, or None (checked: a plain
    ``.npz`` file name, not the file itself)."""
    if "topology" not in arrays:
        return None
    name = str(arrays["topology"])
    if (arrays["topology"].ndim != 0 or Path(name).name != name or name in ("", ".", "..")
            or not name.endswith(ARRAYS_SUFFIX) or name == path.name):
        raise InputError(f"mesh arrays name a bad topology file {name!r}", path)
    return path.with_name(name)


def referenced_files(path: str | Path) -> list[Path]:
    """Other files that a mesh file needs to be read: the topology of a shared-topology
    ``.npz`` (:data:`ARRAYS_SUFFIX`); none for any other file.

    Raises:
        InputError: an unreadable ``.npz``, or one naming a bad topology file.
    """
    path = Path(path)
    if path.suffix.lower() != ARRAYS_SUFFIX:
        return []
    topology = _topology_path(path, _load_arrays(path))
    return [] if topology is None else [topology]


def _read_arrays(path: Path) -> Mesh:
    """A mesh written by :func:`write_mesh` as compressed arrays (:data:`ARRAYS_SUFFIX`)."""
    arrays = _load_arrays(path)
    topology = _topology_path(path, arrays)
    if topology is not None:
        if "faces" in arrays:
            raise InputError("mesh arrays hold both faces and a topology file", path)
        shared = _load_arrays(topology)
        if "topology" in shared or "faces" not in shared:
            raise InputError("a topology file needs its own 'faces' (and no topology of its "
                             "own)", topology)
        arrays["faces"] = shared["faces"]
        if "colors" not in arrays and "colors" in shared:
            arrays["colors"] = shared["colors"]
    if "vertices" not in arrays or "faces" not in arrays:
        raise InputError("mesh arrays need 'vertices' and 'faces'", path)
    v, f = arrays["vertices"], arrays["faces"]
    if v.dtype.kind not in "fiu" or f.dtype.kind not in "iu":
        raise InputError(f"malformed mesh arrays: vertices {v.dtype}, faces {f.dtype}", path)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or (
            f.size and (f.min() < 0 or f.max() >= len(v))):
        raise InputError(f"malformed mesh arrays: vertices {v.shape}, faces {f.shape}", path)
    if not np.isfinite(v).all():
        raise InputError("mesh arrays hold non-finite vertices", path)
    try:
        return Mesh(v, f, arrays.get("colors"))
    except ValueError as exc:
        raise InputError(f"malformed mesh arrays ({exc})", path) from exc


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


# ------------------------------------------------------------------- textured OBJ, glTF, STL


def _read_obj(data: bytes, path: Path, notes: list[str]) -> Mesh:
    """An OBJ: positions / faces / vertex colours as before, then texture colours if any."""
    mesh = _mesh_from_raw(_load_obj(data), path)
    if mesh.colors is not None or b"mtllib" not in data or b"vt" not in data:
        return mesh
    text = data.decode("utf-8", errors="replace")
    mesh.colors = _obj_texture_colors(text, path, mesh.n_vertices, notes)
    return mesh




def _obj_corners(text: str):
    """Mtllib names, UVs (T, 2), and every face corner's (vertex index, uv index, material),
    0-based, as :func:`_obj_corners_lines` returns them; parsed by numpy per block of faces
    for the common case of a large scan (one corner layout, no relative indices, no line
    continuations), else by the line loop."""
    data = text.encode()
    if b"\\\n" in data or b"\t" in data:
        return _obj_corners_lines(text)
    libs: list[str] = []
    uv_lines: list[bytes] = []
    materials: list[str | None] = [None]
    blocks: list[tuple[int, list[bytes]]] = [(0, [])]
    n_v = 0
    for line in data.split(b"\n"):
        head = line[:2]
        if head == b"f ":
            blocks[-1][1].append(line[2:])
        elif head == b"v ":
            n_v += 1
        elif head == b"vt":
            uv_lines.append(line[3:])
        elif line.startswith(b"usemtl"):
            name = line[6:].decode(errors="replace").strip()
            if name not in materials:
                materials.append(name)
            blocks.append((materials.index(name), []))
        elif line.startswith(b"mtllib"):
            libs.append(line[6:].decode(errors="replace").strip())
    uvs = np.zeros((len(uv_lines), 2))
    if uv_lines:
        values = np.array(b" ".join(uv_lines).split(), dtype=np.float64)
        if len(values) not in (2 * len(uv_lines), 3 * len(uv_lines)):
            return _obj_corners_lines(text)
        uvs = values.reshape(len(uv_lines), -1)[:, :2].copy()
    cv, ct, cm = [], [], []
    for index, lines in blocks:
        if not lines:
            continue
        pairs = _corner_pairs(b" ".join(lines))
        if pairs is None:  # relative indices or mixed corner layouts: the line loop
            return _obj_corners_lines(text)
        cv.append(pairs[:, 0] - 1)
        ct.append(pairs[:, 1] - 1)
        cm.append(np.full(len(pairs), index, dtype=np.int64))
    corners = (np.stack([np.concatenate(cv), np.concatenate(ct), np.concatenate(cm)])
               if cv else np.zeros((3, 0), dtype=np.int64))
    return libs, uvs, corners, materials, n_v


def _corner_pairs(faces: bytes) -> np.ndarray | None:
    """(C, 2) vertex and UV index (1-based) of every corner of the face tokens when they all
    share one ``v/vt`` or ``v/vt/vn`` layout, parsed in one numpy call; (0, 2) when none has a
    UV (``v``, ``v//vn``); None otherwise (relative indices, mixed layouts)."""
    if b"-" in faces:
        return None
    slashes = faces.count(b"/")
    if not slashes or (b"//" in faces and faces.count(b"//") * 2 == slashes):
        return np.zeros((0, 2), dtype=np.int64)
    if b"//" in faces:
        return None
    per = faces.split(None, 1)[0].count(b"/") + 1
    numbers = np.array(faces.replace(b"/", b" ").split(), dtype=np.int64)
    if len(numbers) % per or slashes * per != len(numbers) * (per - 1):
        return None
    return numbers.reshape(-1, per)[:, :2]


def _obj_corners_lines(text: str):
    """One pass over the OBJ text, line by line: mtllib names, UVs (T, 2), and every face
    corner's (vertex index, uv index, material name), 0-based, relative indices resolved."""
    libs: list[str] = []
    uvs: list[tuple[float, float]] = []
    corner_v: list[int] = []
    corner_t: list[int] = []
    corner_m: list[int] = []
    materials: list[str | None] = [None]
    current, n_v = 0, 0
    for line in text.splitlines():
        head = line[:2]
        if head == "v ":
            n_v += 1
        elif head == "vt":
            tok = line.split()
            uvs.append((float(tok[1]), float(tok[2]) if len(tok) > 2 else 0.0))
        elif head == "f ":
            for tok in line.split()[1:]:
                parts = tok.split("/")
                if len(parts) < 2 or not parts[1]:
                    continue
                vi, ti = int(parts[0]), int(parts[1])
                corner_v.append(vi - 1 if vi > 0 else n_v + vi)
                corner_t.append(ti - 1 if ti > 0 else len(uvs) + ti)
                corner_m.append(current)
        elif line.startswith("usemtl"):
            name = line[6:].strip()
            if name not in materials:
                materials.append(name)
            current = materials.index(name)
        elif line.startswith("mtllib"):
            libs.append(line[6:].strip())
    corners = np.array([corner_v, corner_t, corner_m], dtype=np.int64).reshape(3, -1)
    return libs, np.array(uvs, dtype=np.float64).reshape(-1, 2), corners, materials, n_v


def _find_file(name: str, folders: list[Path]) -> Path | None:
    """``name`` (as written in an OBJ / MTL: maybe Windows separators) in one of ``folders``,
    else its base name there."""
    name = name.strip().strip('"').replace("\\", "/")
    for candidate in (name, name.rsplit("/", 1)[-1]):
        for folder in folders:
            path = folder / candidate
            if candidate and path.is_file():
                return path
    return None


def _parse_mtl(path: Path) -> dict[str, dict]:
    """material name -> {"Kd": (3,) floats, "map_Kd": image file name as written}."""
    out: dict[str, dict] = {}
    current: dict = {}
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "newmtl":
            current = out.setdefault(line.split(None, 1)[1].strip() if len(tok) > 1 else "", {})
        elif tok[0] == "Kd" and len(tok) >= 4:
            current["Kd"] = np.array([float(t) for t in tok[1:4]])
        elif tok[0] == "map_Kd" and len(tok) >= 2:
            # options ("-o u v", "-bm 1", ...) come first; the file name is the rest
            words, i = tok[1:], 0
            while i < len(words) - 1 and words[i].startswith("-"):
                i += 1
                while i < len(words) - 1 and _is_number(words[i]):
                    i += 1
            current["map_Kd"] = " ".join(words[i:])
    return out


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def _load_image(path: Path) -> np.ndarray:
    """(H, W, 3) float64 RGB in [0, 1] (sRGB values as stored)."""
    from PIL import Image

    with Image.open(path) as image:
        return _image_array(image)


def _image_array(image) -> np.ndarray:
    arr = np.asarray(image.convert("RGB"), dtype=np.float64) / 255.0
    if arr.ndim != 3 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError("empty texture image")
    return arr


def sample_texture(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples (N, C) of an (H, W, C) image at (N, 2) UVs.

    OBJ / trimesh convention: u to the right, v up (v = 0 is the image's bottom row); pixel
    centres sit at ((i + 0.5) / W, 1 - (j + 0.5) / H); UVs outside [0, 1] wrap (repeat), and
    between the outermost pixel centres and the border the edge pixels are held (clamp).
    """
    image = np.asarray(image, dtype=np.float64)
    h, w = image.shape[:2]
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    uv = np.where((uv < 0) | (uv > 1), uv - np.floor(uv), uv)
    x = np.clip(uv[:, 0] * w - 0.5, 0.0, w - 1.0)
    y = np.clip((1.0 - uv[:, 1]) * h - 0.5, 0.0, h - 1.0)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    top = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    bottom = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def _obj_texture_colors(text: str, path: Path, n_vertices: int, notes: list[str]):
    """(V, 3) colours sampled from the OBJ's textures (mean over each vertex's corners), or
    None (no texture, or one that cannot be read: a note says why)."""
    libs, uvs, corners, materials, n_v = _obj_corners(text)
    if not libs or not corners.shape[1] or not len(uvs):
        return None
    if n_v != n_vertices:
        notes.append(f"{n_v} vertex lines but {n_vertices} vertices read; texture colours "
                     "skipped")
        return None
    library: dict[str, dict] = {}
    for name in libs:
        mtl = _find_file(name, [path.parent])
        if mtl is None:
            notes.append(f"material library {name!r} not found; reading without colour")
            return None
        library.update(_parse_mtl(mtl))
        folders = [mtl.parent, path.parent]
    v, t, m = corners
    if v.min() < 0 or v.max() >= n_vertices or t.min() < 0 or t.max() >= len(uvs):
        raise InputError("face UV or vertex index out of range", path)
    samples = np.full((len(v), 3), np.nan)
    textured = False
    for index, name in enumerate(materials):
        mat = library.get(name) if name is not None else None
        mask = m == index
        if mat is None or not mask.any():
            continue
        if "map_Kd" in mat:
            image_path = _find_file(mat["map_Kd"], folders)
            if image_path is None:
                notes.append(f"texture image {mat['map_Kd']!r} (material {name!r}) not found; "
                             "reading without colour")
                return None
            try:
                image = _load_image(image_path)
            except Exception as exc:
                notes.append(f"texture image {image_path.name!r} unreadable "
                             f"({type(exc).__name__}); reading without colour")
                return None
            samples[mask] = sample_texture(image, uvs[t[mask]])
            textured = True
        else:
            samples[mask] = np.clip(mat.get("Kd", np.ones(3)), 0.0, 1.0)
    if not textured:
        return None
    return _mean_per_vertex(samples, v, n_vertices)


def _mean_per_vertex(samples: np.ndarray, index: np.ndarray, n: int) -> np.ndarray:
    """(n, C) mean of the finite rows of ``samples`` per ``index``; 0.5 grey where none."""
    ok = np.all(np.isfinite(samples), axis=1)
    count = np.bincount(index[ok], minlength=n).astype(np.float64)
    out = np.stack([np.bincount(index[ok], samples[ok, c], minlength=n)
                    for c in range(samples.shape[1])], axis=1)
    out[count > 0] /= count[count > 0, None]
    out[count == 0] = 0.5
    return out


def _load_stl(data: bytes) -> dict:
    from trimesh.exchange.stl import load_stl

    return load_stl(io.BytesIO(data))


def _check_glb_header(data: bytes, path: Path) -> None:
    """A GLB starts with magic, version 2 and its total length: catch truncation early."""
    bad = "corrupt or unreadable GLB file"
    if len(data) < 20 or data[:4] != b"glTF":
        raise InputError(f"{bad} (no glTF header)", path)
    version, length = np.frombuffer(data[4:12], dtype="<u4")
    if version != 2:
        raise InputError(f"{bad} (glTF version {version}, expected 2)", path)
    if length > len(data):
        raise InputError(f"{bad} (truncated: {len(data)} of {length} bytes)", path)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear values in [0, 1] -> sRGB-encoded (IEC 61966-2-1)."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


def _read_gltf(path: Path, kind: str, notes: list[str]) -> Mesh:
    """Every triangle mesh of a GLB / glTF scene, transformed to world space, concatenated."""
    import trimesh

    scene = trimesh.load(str(path), file_type=kind.lower(), process=False, force="scene")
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
    return Mesh(vertices, faces_all, color)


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
        return sample_texture(_image_array(image), uv)
    return None


def _merge_duplicates(mesh: Mesh) -> Mesh:
    """Merge vertices at exactly the same position (first occurrence order, colours averaged,
    normals dropped)."""
    if not mesh.n_vertices:
        return mesh
    _, first, inverse = np.unique(mesh.vertices, axis=0, return_index=True, return_inverse=True)
    if len(first) == mesh.n_vertices:
        return mesh
    inverse = inverse.reshape(-1)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    new_index = rank[inverse]
    colors = None
    if mesh.colors is not None:
        colors = _mean_per_vertex(mesh.colors.astype(np.float64), new_index, len(first))
    return Mesh(mesh.vertices[first[order]], new_index[mesh.faces], colors)


# ---------------------------------------------------------------------------------------- write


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
        with atomic_write(path, "wb") as handle:
            _write_ply(handle, mesh, binary, positions)
    elif suffix == ".obj":
        with atomic_write(path, "w", newline="\n") as handle:
            _write_obj(handle, mesh)
    elif suffix == ARRAYS_SUFFIX:
        arrays = {"vertex_bytes": pack_positions(mesh.vertices)}
        if topology is not None:
            _topology_path(path, {"topology": np.array(topology)})  # a plain sibling name
            arrays["topology"] = np.array(topology)
        else:
            arrays["face_steps"] = pack_faces(mesh.faces)
            if mesh.colors is not None:
                arrays["color_planes"] = np.ascontiguousarray(_colors_to_uint8(mesh.colors).T)
        atomic_save_npz(path, arrays, level=level)
    else:
        raise InputError(f"cannot write mesh format {suffix or '(none)'!r}; use .ply, .obj or "
                         f".npz", path)


def _write_ply(handle, mesh: Mesh, binary: bool, positions: str = "double") -> None:
    groups = [("double", "<f8", "%.17g", ("x", "y", "z"), mesh.vertices) if positions == "double"
              else ("float", "<f4", "%.9g", ("x", "y", "z"), mesh.vertices)]
    if mesh.normals is not None:
        groups.append(("float", "<f4", "%.9g", ("nx", "ny", "nz"), mesh.normals))
    if mesh.colors is not None:
        rgb = _colors_to_uint8(mesh.colors)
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
