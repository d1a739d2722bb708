"""Tiny meshes for the mesh tests, and naive references written as Python loops over faces.

Every closed mesh here is oriented counter-clockwise seen from outside (outward normals).
"""

import math

import numpy as np


def tetrahedron() -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-oriented tetrahedron: 4 vertices, 4 faces, 6 edges."""
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return v, f


def cube(n: int = 1, size: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-oriented cube [0, size]^3 with n x n quads (2 triangles each) per side."""
    keys: dict[tuple[int, int, int], int] = {}
    verts, faces = [], []

    def index(p):
        key = tuple(int(round(c * n)) for c in p)
        if key not in keys:
            keys[key] = len(verts)
            verts.append([c * size for c in p])
        return keys[key]

    for axis in range(3):
        for side in (0.0, 1.0):
            u_axis, w_axis = (axis + 1) % 3, (axis + 2) % 3
            for i in range(n):
                for j in range(n):
                    quad = []
                    for du, dw in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = [0.0, 0.0, 0.0]
                        p[axis], p[u_axis], p[w_axis] = side, (i + du) / n, (j + dw) / n
                        quad.append(index(p))
                    a, b, c, d = quad  # counter-clockwise seen from +axis
                    tris = [(a, b, c), (a, c, d)] if side == 1.0 else [(a, c, b), (a, d, c)]
                    faces.extend(tris)
    return np.asarray(verts), np.asarray(faces, dtype=np.int64)


def open_square() -> tuple[np.ndarray, np.ndarray]:
    """A flat 2 x 2 grid of quads in z = 0 (9 vertices, 8 faces), normals +z; one boundary loop
    of 8 edges around the only interior vertex, 4."""
    v = np.array([[x, y, 0.0] for y in range(3) for x in range(3)], dtype=np.float64)
    faces = []
    for y in range(2):
        for x in range(2):
            a, b = 3 * y + x, 3 * y + x + 1
            c, d = b + 3, a + 3
            faces += [(a, b, c), (a, c, d)]
    return v, np.asarray(faces, dtype=np.int64)


def two_holes() -> tuple[np.ndarray, np.ndarray, list[int]]:
    """The 2 x 2 cube with one quad (two triangles) cut from its top and one from its bottom:
    two boundary loops of 4 edges each. Also returns the indices of the removed faces."""
    v, f = cube(2)
    centres = v[f].mean(1)
    top = [i for i in range(len(f)) if centres[i, 2] == 1.0 and centres[i, 0] < 0.5
           and centres[i, 1] < 0.5]
    bottom = [i for i in range(len(f)) if centres[i, 2] == 0.0 and centres[i, 0] > 0.5
              and centres[i, 1] > 0.5]
    removed = top + bottom
    keep = [i for i in range(len(f)) if i not in removed]
    return v, f[keep], removed


def all_shapes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(vertices, faces) of every fixture, by name; the 2 x 2 cube has 0.3 m sides."""
    return {"tetrahedron": tetrahedron(), "cube": cube(), "cube2": cube(2, 0.3),
            "open_square": open_square(), "two_holes": two_holes()[:2]}


def signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    return float(sum(np.dot(v[a], np.cross(v[b], v[c])) for a, b, c in f) / 6.0)


# ------------------------------------------------------------------ naive references
def _sub(p, q):
    return [p[0] - q[0], p[1] - q[1], p[2] - q[2]]


def _cross(p, q):
    return [p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0]]


def naive_face_cross(v, f) -> list[list[float]]:
    """Per face, (x1 - x0) x (x2 - x0) in Python floats."""
    out = []
    for a, b, c in np.asarray(f).tolist():
        p0, p1, p2 = (np.asarray(v[i], dtype=float).tolist() for i in (a, b, c))
        out.append(_cross(_sub(p1, p0), _sub(p2, p0)))
    return out


def naive_unit(x: list[float]) -> list[float]:
    length = math.sqrt(sum(c * c for c in x))
    return [c / length for c in x] if length > 0 else [0.0, 0.0, 0.0]


def naive_vertex_normals(v, f) -> np.ndarray:
    out = [[0.0, 0.0, 0.0] for _ in range(len(v))]
    for face, cross in zip(np.asarray(f).tolist(), naive_face_cross(v, f), strict=True):
        for i in face:
            out[i] = [out[i][k] + cross[k] for k in range(3)]
    return np.array([naive_unit(n) for n in out])


def naive_edge_counts(f) -> dict[tuple[int, int], int]:
    counts: dict[tuple[int, int], int] = {}
    for face in np.asarray(f).tolist():
        for k in range(3):
            a, b = face[k], face[(k + 1) % 3]
            key = (min(a, b), max(a, b))
            counts[key] = counts.get(key, 0) + 1
    return counts


def naive_loop_count(edges) -> int:
    """Connected components of an edge list, by union-find."""
    parent: dict[int, int] = {}

    def find(x):
        while parent.setdefault(x, x) != x:
            x = parent[x]
        return x

    for a, b in edges:
        parent[find(a)] = find(b)
    return len({find(x) for x in parent})
