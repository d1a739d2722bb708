"""The :class:`Mesh` type that every reader returns, and what the format readers share: the
conversion of trimesh's raw loader output to a checked mesh, and the merge of duplicated
vertices (glTF and STL)."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scanimate.data.meshio.colour import colors_to_float, colors_to_uint8, mean_per_vertex
from scanimate.errors import InputError
from scanimate.mesh.boundary import boundary_loop_count
from scanimate.mesh.normals import face_areas


class MeshWarning(UserWarning):
    """A mesh file read with something left out (e.g. its texture image is missing)."""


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
            self.colors = colors_to_float(np.asarray(self.colors))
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
            colors = colors_to_uint8(self.colors)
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


def _faces_from_raw(raw_faces, path: Path) -> np.ndarray:
    """Triangles from trimesh's face output: (F, 3|4) array, or a ragged list of polygons."""
    from trimesh.geometry import triangulate_quads

    if raw_faces is None:
        return np.zeros((0, 3), dtype=np.int64)
    if isinstance(raw_faces, np.ndarray) and raw_faces.dtype != object and raw_faces.ndim != 2:
        raise InputError(f"faces have shape {raw_faces.shape}, expected polygons", path)
    tri = triangulate_quads(raw_faces, dtype=np.int64)
    return np.asarray(tri, dtype=np.int64).reshape(-1, 3)


def mesh_from_raw(raw: dict, path: Path) -> Mesh:
    """The :class:`Mesh` of a trimesh loader's output (``vertices``, ``faces`` (polygons,
    fan-triangulated), optional ``vertex_colors`` / ``vertex_normals``, dropped where they do
    not match the vertices).

    Raises:
        InputError: no or malformed positions, face indices out of range, bad attributes.
    """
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


def merge_duplicates(mesh: Mesh) -> Mesh:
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
        colors = mean_per_vertex(mesh.colors.astype(np.float64), new_index, len(first))
    return Mesh(mesh.vertices[first[order]], new_index[mesh.faces], colors)
