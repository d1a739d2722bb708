"""The project's compact mesh (:data:`ARRAYS_SUFFIX`): float32 positions, int32 faces and
optional uint8 colours in one compressed ``.npz``, packed so that they compress well, and
meshes that share a sibling file's topology."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scanimate.data.meshio.colour import colors_to_uint8
from scanimate.data.meshio.mesh import Mesh
from scanimate.errors import InputError
from scanimate.utils.io import atomic_save_npz

ARRAYS_SUFFIX = ".npz"
"""The project's compact mesh, one compressed ``.npz``: float32 positions, int32 faces and,
optionally, uint8 colours, stored so that they compress well (see :func:`write_arrays`; the
plain ``vertices`` (V, 3), ``faces`` (F, 3) and ``colors`` (V, 3) arrays of older files read
too). The synthetic subjects' ground truth (``gt/<id>.npz``) and the scans that ``synth`` and
``fit`` write (:data:`SCAN_ARRAYS_SUFFIX`) use it. Meshes that share one topology (every frame
of a subject's ground truth) may hold only their vertices and ``topology``, the file name of a
sibling ``.npz`` of this kind in the same folder whose faces and colours they take
(:func:`referenced_files`). :func:`scanimate.data.meshio.read_mesh` and
:func:`scanimate.data.meshio.write_mesh` take it."""
ARRAYS_ZLIB_LEVEL = 4
"""zlib level of the compact mesh: close to numpy's default level in size and much faster to
write (``scripts/bench_mesh_arrays.py`` measures both)."""
SCAN_ARRAYS_SUFFIX = ".mesh.npz"
"""The name ending of a compact mesh (:data:`ARRAYS_SUFFIX`) that scan folders list as a scan:
``frames/<id>.mesh.npz`` (a plain ``frames/<id>.npz`` is the frame's body fit)."""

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


def read_arrays(path: Path) -> Mesh:
    """A mesh written by :func:`write_arrays` (:data:`ARRAYS_SUFFIX`), or the plain arrays of
    an older file.

    Raises:
        InputError: unreadable or malformed arrays, or a bad shared topology (one line).
    """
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


def write_arrays(path: Path, mesh: Mesh, topology: str | None = None,
                 level: int | None = ARRAYS_ZLIB_LEVEL) -> None:
    """Write ``mesh`` atomically as the compact ``.npz``: positions as :func:`pack_positions`,
    faces as :func:`pack_faces` in their given order, uint8 colours one channel after the
    other, no normals; exact for float32 positions.

    Args:
        path: the ``.npz`` destination.
        mesh: the mesh to write.
        topology: the file name of a sibling ``.npz`` holding this mesh's faces and colours
            (a mesh of the same topology, written before); only the vertices are written
            here. The caller vouches that the topology matches.
        level: the zlib level, 1 to 9, or None for numpy's default.

    Raises:
        InputError: ``topology`` is not a plain sibling ``.npz`` name.
    """
    arrays = {"vertex_bytes": pack_positions(mesh.vertices)}
    if topology is not None:
        _topology_path(path, {"topology": np.array(topology)})  # a plain sibling name
        arrays["topology"] = np.array(topology)
    else:
        arrays["face_steps"] = pack_faces(mesh.faces)
        if mesh.colors is not None:
            arrays["color_planes"] = np.ascontiguousarray(colors_to_uint8(mesh.colors).T)
    atomic_save_npz(path, arrays, level=level)
