"""Zero level set extraction: coarse-to-fine (octree-like) and dense marching cubes.

Grid convention: ``resolution`` is the number of *cells* per side; the grid has
``resolution + 1`` nodes per side spanning the box exactly, node ``i`` at
``box[0] + i * (box[1] - box[0]) / resolution``. The SDF is negative inside; the mesh is
oriented with normals pointing outwards (towards increasing values), vertices in the box's
(world) units.

Coarse-to-fine: evaluate the coarse grid, keep the cells that may contain the surface (a sign
change at their corners, or a corner with ``|f - level| <= margin * half the cell diagonal``:
every point of a cell lies within half a diagonal of some corner, so for a true distance function
and ``margin = 1`` no cell the surface passes through is dropped), split each kept cell into 8
and evaluate only the new nodes of the kept cells, and repeat until the full resolution. Nodes
never evaluated get trilinear values from the coarser level, so far from the surface the signs
stay right without any evaluation there. With a 1-Lipschitz ``f`` the result equals dense
marching cubes exactly.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field

import numpy as np
import torch
from skimage import measure

SDFFunction = Callable[[np.ndarray | torch.Tensor], np.ndarray | torch.Tensor]
"""``points (M, 3) float32 -> values (M,)``; numpy in and out, or torch with ``torch_input``."""

_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.int64)
_SUBNODES = np.array([[i, j, k] for i in range(3) for j in range(3) for k in range(3)], np.int64)


@dataclass
class ExtractStats:
    """What an extraction cost."""

    evaluations: int
    """Number of points passed to the SDF function."""
    seconds: float
    """Wall time of the whole extraction, marching cubes included."""
    resolution: int | tuple[int, int, int]
    """Cells per side of the final grid (or per axis)."""
    evaluations_per_level: list[int] = field(default_factory=list)
    """Points evaluated at each grid level, coarsest first."""
    active_cells_per_level: list[int] = field(default_factory=list)
    """Cells kept for refinement at each level but the last."""

    @property
    def dense_evaluations(self) -> int:
        """Evaluations of a dense grid at the same resolution."""
        return int(np.prod(_node_shape(_cells_per_axis(self.resolution))))

    @property
    def fraction(self) -> float:
        """evaluations / dense evaluations."""
        return self.evaluations / self.dense_evaluations


def _check_box(box: np.ndarray | torch.Tensor) -> np.ndarray:
    if isinstance(box, torch.Tensor):
        box = box.detach().cpu().numpy()
    box = np.asarray(box, dtype=np.float64)
    if box.shape != (2, 3) or not (box[1] > box[0]).all():
        raise ValueError(f"box must be (2, 3) with max > min, got {box.tolist()}")
    return box


def _evaluate(sdf_fn: SDFFunction, points: np.ndarray, chunk: int, torch_input: bool) -> np.ndarray:
    """Call ``sdf_fn`` on (M, 3) float32 points in chunks -> (M,) float32."""
    out = np.empty(len(points), dtype=np.float32)
    for start in range(0, len(points), chunk):
        part = points[start : start + chunk]
        if torch_input:
            with torch.no_grad():
                values = sdf_fn(torch.from_numpy(part))
        else:
            values = sdf_fn(part)
        if isinstance(values, torch.Tensor):
            values = values.detach().cpu().numpy()
        values = np.asarray(values, dtype=np.float32).reshape(-1)
        if len(values) != len(part):
            raise ValueError(f"sdf_fn returned {len(values)} values for {len(part)} points")
        out[start : start + len(part)] = values
    return out


def _evaluate_nodes(
    sdf_fn: SDFFunction,
    flat_index: np.ndarray,
    resolution: np.ndarray,
    box: np.ndarray,
    chunk: int,
    torch_input: bool,
) -> np.ndarray:
    """SDF at grid nodes given by flat indices into the (R+1) node grid (R: (3,) cells per
    axis), chunked -> (M,)."""
    out = np.empty(len(flat_index), dtype=np.float32)
    for start in range(0, len(flat_index), chunk):
        points = _node_points(flat_index[start : start + chunk], resolution, box)
        out[start : start + len(points)] = _evaluate(sdf_fn, points, chunk, torch_input)
    return out


def _upsample(values: np.ndarray) -> np.ndarray:
    """Trilinear refinement of an (R+1)^3 node grid to (2R+1)^3 (separable, exact at nodes)."""
    out = values
    for axis in range(3):
        a = np.moveaxis(out, axis, 0)
        fine = np.empty((2 * a.shape[0] - 1, *a.shape[1:]), dtype=a.dtype)
        fine[0::2] = a
        fine[1::2] = 0.5 * (a[:-1] + a[1:])
        out = np.moveaxis(fine, 0, axis)
    return np.ascontiguousarray(out)


def _keep_cells(
    values: np.ndarray, cells: np.ndarray, level: float, threshold: float
) -> np.ndarray:
    """(K, 3) cell indices -> (K,) bool: a sign change, or a corner within ``threshold``."""
    corners = values[tuple((cells[:, None, :] + _CORNERS).transpose(2, 0, 1))] - level  # (K, 8)
    lo, hi = corners.min(1), corners.max(1)
    sign_change = (lo <= 0) & (hi >= 0)
    return sign_change | (np.abs(corners).min(1) <= threshold)


def _all_cells(resolution: np.ndarray) -> np.ndarray:
    """Every cell of a grid of (3,) cells per axis as (K, 3) int64 indices."""
    shape = tuple(int(r) for r in resolution)
    return np.stack(np.indices(shape).reshape(3, -1), axis=-1).astype(np.int64)


def _node_shape(cells: np.ndarray) -> tuple[int, int, int]:
    """Nodes per axis of a grid with (3,) ``cells`` per axis."""
    return tuple(int(c) + 1 for c in cells)  # type: ignore[return-value]


def _cells_per_axis(resolution: int | tuple[int, int, int]) -> np.ndarray:
    out = np.broadcast_to(np.asarray(resolution, dtype=np.int64), (3,)).copy()
    if (out < 1).any():
        raise ValueError(f"resolution must be >= 1 per axis, got {out.tolist()}")
    return out


def cubic_cells(box: np.ndarray | torch.Tensor, resolution: int, coarse: int = 32
                ) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """Cells per axis for a grid of (nearly) cubic cells with about ``resolution``^3 cells in
    all, and the coarse grid for :func:`extract_mesh` (``resolution / coarse`` rounded down to a
    power of 2 on every axis).

    On a body's canonical box (arms out: about 2.5 x 2.3 x 0.45 m) a ``resolution``^3 grid has
    cells 5x longer across than deep; cubes of the same count are 1.1 cm at 128 instead of
    2.0 x 1.8 x 0.35 cm.

    Returns:
        (fine cells per axis, coarse cells per axis).
    """
    box = _check_box(box)
    if resolution < 1 or coarse < 1:
        raise ValueError(f"resolution and coarse must be >= 1, got {resolution}, {coarse}")
    ratio = 1 << max(0, (max(1, resolution // coarse)).bit_length() - 1)
    size = box[1] - box[0]
    cell = (np.prod(size) / float(resolution) ** 3) ** (1.0 / 3.0)
    coarse_cells = np.maximum(1, np.round(size / (cell * ratio))).astype(int)
    return (tuple(int(c) * ratio for c in coarse_cells),  # type: ignore[return-value]
            tuple(int(c) for c in coarse_cells))


def marching_cubes(
    values: np.ndarray, box: np.ndarray, level: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Mesh the ``level`` set of an (R+1)^3 node grid spanning ``box``.

    Returns:
        vertices (V, 3) float64 in box units and faces (F, 3) int64, oriented outwards
        (towards increasing values: outside for an SDF negative inside). Empty arrays when the
        level is not crossed.
    """
    box = _check_box(box)
    if not values.min() < level < values.max():
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    step = (box[1] - box[0]) / (np.array(values.shape) - 1)
    verts, faces, _, _ = measure.marching_cubes(
        values, level=level, spacing=tuple(step), gradient_direction="descent"
    )
    return box[0] + verts.astype(np.float64), faces.astype(np.int64)


def extract_mesh(
    sdf_fn: SDFFunction,
    box: np.ndarray | torch.Tensor,
    resolution: int | tuple[int, int, int] = 256,
    coarse: int | tuple[int, int, int] = 32,
    chunk: int = 65536,
    level: float = 0.0,
    margin: float = 1.0,
    torch_input: bool = False,
) -> tuple[np.ndarray, np.ndarray, ExtractStats]:
    """Coarse-to-fine marching cubes of the ``level`` set of ``sdf_fn`` in ``box``.

    Args:
        sdf_fn: ``points (M, 3) float32 -> (M,)`` values, negative inside (``M <= chunk``).
        box: (2, 3) min/max corners, in the units of the points ``sdf_fn`` takes.
        resolution: cells per side of the final grid, or per axis (see :func:`cubic_cells`);
            ``resolution / coarse`` the same power of 2 on every axis.
        coarse: cells per side (or per axis) of the first, fully evaluated grid.
        chunk: most points per ``sdf_fn`` call.
        level: iso-value.
        margin: a cell is refined when a corner has ``|f - level| <= margin * diagonal / 2``
            (or its corners change sign); 1 is exact for a true SDF, more is safer for a
            learned one whose values may overestimate the distance (|grad f| > 1).
        torch_input: pass (M, 3) float32 CPU tensors (under ``torch.no_grad``) instead of
            numpy arrays.

    Returns:
        vertices (V, 3) float64, faces (F, 3) int64 (see :func:`marching_cubes`), and stats.

    :func:`extraction_steps` is the same extraction as a generator, for a caller that
    evaluates several extractions' points together.
    """
    steps = extraction_steps(box, resolution, coarse, level, margin)
    points = next(steps)
    while True:
        try:
            points = steps.send(_evaluate(sdf_fn, points, chunk, torch_input))
        except StopIteration as done:
            return done.value


def extraction_steps(
    box: np.ndarray | torch.Tensor,
    resolution: int | tuple[int, int, int] = 256,
    coarse: int | tuple[int, int, int] = 32,
    level: float = 0.0,
    margin: float = 1.0,
) -> Generator[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray, ExtractStats]]:
    """:func:`extract_mesh` as a generator: it yields the (M, 3) float32 grid nodes of each
    level to evaluate, takes their (M,) values through ``send``, and returns (as
    ``StopIteration.value``) what :func:`extract_mesh` returns. Arguments as there; the
    stats' ``seconds`` include the time the caller took to evaluate."""
    t0 = time.perf_counter()
    box = _check_box(box)
    fine, res = _cells_per_axis(resolution), _cells_per_axis(coarse)
    ratios = fine // res
    ratio = int(ratios[0])
    if (fine % res).any() or (ratios != ratio).any() or ratio & (ratio - 1):
        raise ValueError(f"resolution / coarse must be the same power of 2 on every axis, got "
                         f"{fine.tolist()}/{res.tolist()}")
    stats = ExtractStats(evaluations=0, seconds=0.0, resolution=resolution)
    flat = np.arange(int(np.prod(_node_shape(res))), dtype=np.int64)
    values = yield _node_points(flat, res, box)
    values = _checked(values, len(flat)).reshape(_node_shape(res))
    stats.evaluations_per_level.append(len(flat))
    known = np.ones(values.shape, dtype=bool)
    cells = _all_cells(res)
    while (res < fine).all():
        half_diagonal = 0.5 * float(np.linalg.norm((box[1] - box[0]) / res))
        cells = cells[_keep_cells(values, cells, level, margin * half_diagonal)]
        stats.active_cells_per_level.append(len(cells))
        # children of the kept cells and their nodes on the grid twice as fine
        res = res * 2
        values = _upsample(values)
        was_known = known
        known = np.zeros(values.shape, dtype=bool)
        known[::2, ::2, ::2] = was_known
        need = np.zeros(values.shape, dtype=bool)
        nodes = (2 * cells[:, None, :] + _SUBNODES).reshape(-1, 3)  # 27 per kept cell
        need[tuple(nodes.T)] = True
        cells = (2 * cells[:, None, :] + _CORNERS).reshape(-1, 3)
        need &= ~known
        flat = np.flatnonzero(need)
        found = yield _node_points(flat, res, box)
        values.reshape(-1)[flat] = _checked(found, len(flat))
        known.reshape(-1)[flat] = True
        stats.evaluations_per_level.append(len(flat))
    stats.evaluations = int(sum(stats.evaluations_per_level))
    vertices, faces = marching_cubes(values, box, level)
    stats.seconds = time.perf_counter() - t0
    return vertices, faces, stats


def _node_points(flat_index: np.ndarray, resolution: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(M,) flat indices into the (R+1) node grid (R: (3,) cells per axis) -> (M, 3) float32
    node positions."""
    ijk = np.stack(np.unravel_index(flat_index, _node_shape(resolution)), axis=-1)
    step = (box[1] - box[0]) / resolution
    return (box[0] + ijk * step).astype(np.float32)


def _checked(values: np.ndarray, count: int) -> np.ndarray:
    values = np.asarray(values, dtype=np.float32).reshape(-1)
    if len(values) != count:
        raise ValueError(f"got {len(values)} values for {count} points")
    return values


def extract_mesh_dense(
    sdf_fn: SDFFunction,
    box: np.ndarray | torch.Tensor,
    resolution: int | tuple[int, int, int] = 256,
    chunk: int = 65536,
    level: float = 0.0,
    torch_input: bool = False,
) -> tuple[np.ndarray, np.ndarray, ExtractStats]:
    """Reference: evaluate every node of the (resolution + 1)^3 grid, then marching cubes.

    Same arguments and returns as :func:`extract_mesh`.
    """
    t0 = time.perf_counter()
    box = _check_box(box)
    cells = _cells_per_axis(resolution)
    flat = np.arange(int(np.prod(_node_shape(cells))), dtype=np.int64)
    values = _evaluate_nodes(sdf_fn, flat, cells, box, chunk, torch_input)
    values = values.reshape(_node_shape(cells))
    vertices, faces = marching_cubes(values, box, level)
    stats = ExtractStats(
        evaluations=len(flat),
        seconds=time.perf_counter() - t0,
        resolution=resolution,
        evaluations_per_level=[len(flat)],
    )
    return vertices, faces, stats


def project_to_level_set(
    vertices: np.ndarray, sdf_fn: Callable[[torch.Tensor], torch.Tensor], steps: int = 1,
    max_step: float | None = None, level: float = 0.0, chunk: int = 65536,
) -> np.ndarray:
    """Move vertices onto the level set by Newton steps along the gradient,
    x <- x - (f(x) - level) grad f / |grad f|^2.

    Marching cubes places a vertex where the linear interpolation of the two corner values
    crosses the level, which on a curved surface lies off it by up to the chord's sagitta
    (about h^2 / 8R for cells of side h on a radius R); one step removes most of that.

    Args:
        vertices: (V, 3).
        sdf_fn: (M, 3) float32 tensor -> (M,) values, differentiable in its input.
        steps: Newton steps (0 returns a float64 copy).
        max_step: longest move per step (the cell size keeps a vertex in its cell); None = no
            limit.
        level: the level set.
        chunk: points per evaluation.

    Returns:
        (V, 3) float64 vertices.
    """
    if steps <= 0:
        return np.array(vertices, dtype=np.float64)
    x = torch.as_tensor(np.asarray(vertices), dtype=torch.float32)
    for _ in range(steps):
        moved = []
        for s in range(0, len(x), chunk):
            with torch.enable_grad():
                q = x[s:s + chunk].detach().requires_grad_(True)
                f = sdf_fn(q).reshape(-1) - level
                (grad,) = torch.autograd.grad(f.sum(), q)
            step = (f.detach() / grad.pow(2).sum(-1).clamp_min(1e-12))[:, None] * grad
            step = torch.nan_to_num(step, nan=0.0, posinf=0.0, neginf=0.0)
            if max_step is not None:
                length = step.norm(dim=-1, keepdim=True)
                step = step * (max_step / length.clamp_min(max_step))
            moved.append(q.detach() - step)
        x = torch.cat(moved) if moved else x
    return x.numpy().astype(np.float64)


def drop_floating_pieces(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keep the connected piece of a mesh with the most triangles and the cavities inside
    it; drop the floating pieces an under-trained SDF leaves in empty space. Vertices are
    re-indexed.

    Marching cubes orients every closed piece with its normals towards positive f (outside),
    so a piece that bounds empty space inside the surface (a cavity, such as a mouth pocket
    whose opening the grid no longer resolves) has a negative signed volume and a floating
    piece a positive one.

    Args:
        vertices: (V, 3); faces: (F, 3) int.

    Returns:
        vertices (V', 3) and faces (F', 3) of the kept pieces (the inputs when F = 0).
    """
    from scanimate.mesh.topology import compact, face_components

    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return vertices, faces
    labels = face_components(faces, len(vertices))
    v = np.asarray(vertices, dtype=np.float64)[faces]  # (F, 3, 3)
    signed = np.einsum("fi,fi->f", v[:, 0], np.cross(v[:, 1], v[:, 2])) / 6.0
    volume = np.bincount(labels, weights=signed)
    keep = volume < 0
    keep[np.bincount(labels).argmax()] = True
    kept, used = compact(faces[keep[labels]], len(vertices))
    return vertices[used], kept
