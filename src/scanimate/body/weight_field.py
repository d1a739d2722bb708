"""The body's skinning weights extended to all of canonical space, as a trilinear grid.

A body model only gives weights on its own vertices. Points off the body (clothing) can take
the weights of their nearest body vertices; sampled once on a regular grid over the canonical
box, that becomes a continuous field that is cheap to evaluate on any device and differentiable
in the point. :class:`~scanimate.nets.skinning.ForwardSkinningNet` can learn its weights as a
correction of this field (``SkinningNetConfig.forward_prior = "body"``).

:func:`diffused_weight_grid` is the alternative for loose cloth (``SkinningNetConfig.prior_field
= "diffused"``): near the body it is the same field, and away from it the body's weights are
diffused (a harmonic field), so that a point hanging between the legs mixes both legs by
where it is instead of taking the nearer leg's. :func:`pelvis_weight_grid` (``prior_field =
"pelvis"``) gives cloth far from the legs to the pelvis instead, and :func:`legs_weight_grid`
(``prior_field = "legs"``) mixes the two legs' own weights by the cloth's distances to them.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import torch
from pykdtree.kdtree import KDTree
from torch import Tensor


def grid_shape(box: Tensor, cell: float) -> tuple[int, int, int]:
    """Nodes per axis (x, y, z) of a grid with spacing about ``cell`` spanning a (2, 3) box."""
    size = (box[1] - box[0]).tolist()
    return tuple(max(2, int(np.ceil(s / cell)) + 1) for s in size)


GRID_MEMO_SIZE = 4
"""Grids :func:`body_weight_grid` keeps: every stage of a run, and every command a process runs
on that run (``scanimate demo`` trains, animates, evaluates and views in one), build the same
one."""
_GRIDS: OrderedDict[str, Tensor] = OrderedDict()


def _grid_key(vertices: Tensor, weights: Tensor, box: Tensor, cell: float, neighbours: int,
              extra: str = "") -> str:
    digest = hashlib.sha1()
    for t in (vertices, weights, box):
        arr = np.ascontiguousarray(t.detach().double().cpu().numpy())
        digest.update(str(arr.shape).encode())
        digest.update(arr.tobytes())
    digest.update(f"{float(cell)!r} {int(neighbours)}{extra}".encode())
    return digest.hexdigest()


def _remembered(key: str, build: Callable[[], Tensor]) -> Tensor:
    """A copy of the memo's grid under ``key``, built by ``build()`` when it is not there."""
    if key in _GRIDS:
        _GRIDS.move_to_end(key)
        return _GRIDS[key].clone()
    grid = build()
    _GRIDS[key] = grid
    while len(_GRIDS) > GRID_MEMO_SIZE:
        _GRIDS.popitem(last=False)
    return grid.clone()


def body_weight_grid(vertices: Tensor, weights: Tensor, box: Tensor, cell: float,
                     neighbours: int = 8) -> Tensor:
    """Body weights blended onto the nodes of a regular grid over ``box``.

    Each node takes the inverse-square-distance blend of its ``neighbours`` nearest body
    vertices' weights (rows still sum to 1). The last :data:`GRID_MEMO_SIZE` grids are kept,
    keyed by the inputs' values; each call returns a copy of its own.

    Args:
        vertices: (V, 3) body vertices (canonical space).
        weights: (V, J) their skinning weights.
        box: (2, 3) min/max corners the grid spans exactly.
        cell: node spacing in metres (about; each axis is divided evenly).
        neighbours: body vertices blended per node.

    Returns:
        (nx, ny, nz, J) float32 node weights, the layout :func:`sample_weight_grid` reads.
    """
    key = _grid_key(vertices, weights, box, cell, neighbours)
    return _remembered(key, lambda: _blend_onto_grid(vertices, weights, box, cell, neighbours))


def _blend_onto_grid(vertices: Tensor, weights: Tensor, box: Tensor, cell: float,
                     neighbours: int) -> Tensor:
    """:func:`body_weight_grid` without the memo."""
    nx, ny, nz = grid_shape(box, cell)
    nodes = _grid_nodes(box, (nx, ny, nz))
    k = min(neighbours, vertices.shape[0])
    dist, idx = KDTree(vertices.detach().double().cpu().numpy()).query(nodes, k=k)
    dist, idx = dist.reshape(len(nodes), k), idx.reshape(len(nodes), k).astype(np.int64)
    blend = 1.0 / np.maximum(dist, 1e-4) ** 2
    blend /= blend.sum(axis=1, keepdims=True)
    table = weights.detach().double().cpu().numpy()
    node_w = np.zeros((len(nodes), table.shape[1]))
    for j in range(k):  # one neighbour at a time: no (nodes, k, J) temporary
        node_w += blend[:, j, None] * table[idx[:, j]]
    return torch.as_tensor(node_w.reshape(nx, ny, nz, -1), dtype=torch.float32)


LEFT_LEG_JOINTS = (1, 4, 7, 10)
"""The left hip, knee, ankle and foot (SMPL order); the right leg's are each one more."""
RIGHT_LEG_JOINTS = (2, 5, 8, 11)
LEG_JOINTS = tuple(sorted(LEFT_LEG_JOINTS + RIGHT_LEG_JOINTS))
"""The hips, knees, ankles and feet of both legs (SMPL order), whose cloth far from the body
:func:`pelvis_weight_grid` gives to the pelvis."""


def _far_leg_share(vertices: Tensor, weights: Tensor, box: Tensor, cell: float,
                   neighbours: int, margin: float
                   ) -> tuple[Tensor, np.ndarray, np.ndarray, np.ndarray]:
    """What :func:`pelvis_weight_grid` and :func:`legs_weight_grid` start from: the blended
    grid (nx, ny, nz, J), its (n, 3) node positions, its (n, J) float64 rows w_b, and each
    node's (n, 1) share ``a * clamp((d - margin) / margin, 0, 1)`` to move (``a``: the legs'
    weight in w_b, :data:`LEG_JOINTS`; ``d``: metres to the nearest body vertex)."""
    blended = _blend_onto_grid(vertices, weights, box, cell, neighbours)
    nodes = _grid_nodes(box, blended.shape[:3])
    dist, _ = KDTree(vertices.detach().double().cpu().numpy()).query(nodes, k=1)
    w = blended.reshape(-1, blended.shape[-1]).double().numpy()
    legs = w[:, list(LEG_JOINTS)].sum(1)
    far = np.clip((dist.reshape(-1) - margin) / max(margin, 1e-6), 0.0, 1.0)
    return blended, nodes, w, (legs * far)[:, None]


def pelvis_weight_grid(vertices: Tensor, weights: Tensor, box: Tensor, cell: float,
                       neighbours: int = 8, margin: float = 0.03) -> Tensor:
    """Body weights over a regular grid over ``box``, with cloth far from the legs given to
    the pelvis (``SkinningNetConfig.prior_field = "pelvis"``, docs/method.md#pelvis-weights).

    Each node starts with :func:`body_weight_grid`'s value w_b and its distance d to the
    nearest body vertex. Its leg share ``a`` is the weight w_b gives the legs
    (:data:`LEG_JOINTS`); the node moves ``s = a * clamp((d - margin) / margin, 0, 1)`` of
    the way to the pelvis alone: ``w = (1 - s) w_b + s e_0``. So within ``margin`` of the body
    nothing changes, a skirt's cloth hanging between the legs more than twice ``margin`` from
    both moves rigidly with the pelvis (a pose-conditioned surface then shapes it) instead of
    with the nearer leg, and cloth off the arms or the torso keeps the body's weights.
    Memoised with the other grids.

    Args:
        vertices: (V, 3) body vertices (canonical space, metres).
        weights: (V, J) their skinning weights (rows sum to 1; joint 0 the pelvis).
        box: (2, 3) min/max corners the grid spans exactly (metres).
        cell: node spacing in metres (about).
        neighbours: body vertices blended per node.
        margin: metres.

    Returns:
        (nx, ny, nz, J) float32 node weights, rows summing to 1.
    """
    key = _grid_key(vertices, weights, box, cell, neighbours, f" pelvis {float(margin)!r}")

    def build() -> Tensor:
        blended, _, w, share = _far_leg_share(vertices, weights, box, cell, neighbours, margin)
        shape = blended.shape
        w = (1.0 - share) * w
        w[:, 0] += share[:, 0]
        return torch.as_tensor(w.reshape(shape), dtype=torch.float32)

    return _remembered(key, build)


def _leg_vertices(weights: np.ndarray, joints: tuple[int, ...]) -> np.ndarray:
    """Indices of the (V, J) ``weights``' vertices whose weights are mostly the leg's."""
    return np.flatnonzero(weights[:, list(joints)].sum(1) > 0.5)


def legs_weight_grid(vertices: Tensor, weights: Tensor, box: Tensor, cell: float,
                     neighbours: int = 8, margin: float = 0.015) -> Tensor:
    """Body weights over a regular grid over ``box``, with cloth off the legs mixing both
    legs by where it hangs (``SkinningNetConfig.prior_field = "legs"``,
    docs/method.md#leg-mixed-weights).

    Each node starts with :func:`body_weight_grid`'s value w_b and its distance d to the
    nearest body vertex. The leg vertices are those whose weights are more than half the
    left leg's (:data:`LEFT_LEG_JOINTS`) or the right leg's; ``w_l`` (``w_r``) is the
    inverse-square blend of the node's ``neighbours`` nearest left (right) leg vertices'
    weights. Each leg's axis is the line through its thigh and shin vertices' centroid along
    their principal direction (the legs of the canonical pose are about straight). With
    ``a_l``, ``a_r`` the points of the two axes closest to the node, its place across the
    legs is ``t = (p - a_r).(a_l - a_r) / |a_l - a_r|^2``, and the legs mix as
    ``w_m = T w_l + (1 - T) w_r`` with ``T = clamp(t, 0, 1)``: linear in the place across
    the gap, half of each midway, the nearer leg's alone from its axis outwards. Posed with
    the legs apart, a skirt's cloth between them is then carried part of the way with each
    leg and stretched evenly across the gap, rather than all the way with the nearer one and
    torn at the mid-plane. The node moves ``s = a * clamp((d - margin) / margin, 0, 1)`` of
    the way to ``w_m``, ``a`` the legs' share of w_b: the skin and the first ``margin`` off
    it keep the body's weights, and cloth off the arms or the torso too. Memoised with the
    other grids.

    Args:
        vertices: (V, 3) body vertices (canonical space, metres).
        weights: (V, J) their skinning weights (rows sum to 1, SMPL joint order).
        box: (2, 3) min/max corners the grid spans exactly (metres).
        cell: node spacing in metres (about).
        neighbours: body vertices blended per node (per leg for w_l and w_r).
        margin: metres.

    Returns:
        (nx, ny, nz, J) float32 node weights, rows summing to 1.
    """
    key = _grid_key(vertices, weights, box, cell, neighbours, f" legs {float(margin)!r}")

    def build() -> Tensor:
        blended, nodes, w, share = _far_leg_share(vertices, weights, box, cell, neighbours,
                                                  margin)
        shape = blended.shape
        verts = vertices.detach().double().cpu().numpy()
        table = weights.detach().double().cpu().numpy()
        sides, closest = [], []
        for joints in (LEFT_LEG_JOINTS, RIGHT_LEG_JOINTS):
            idx = _leg_vertices(table, joints)
            limb = _leg_vertices(table, joints[:2])  # thigh and shin: the axis
            if len(limb) < 2:  # no legs (a test body, a bust): the body's weights
                return blended
            side = _blend_onto_grid(torch.as_tensor(verts[idx]), torch.as_tensor(table[idx]),
                                    box, cell, neighbours)
            sides.append(side.reshape(-1, shape[-1]).double().numpy())
            centre = verts[limb].mean(0)
            direction = np.linalg.svd(verts[limb] - centre, full_matrices=False)[2][0]
            closest.append(centre + ((nodes - centre) @ direction)[:, None] * direction)
        (w_l, w_r), (a_l, a_r) = sides, closest
        across = a_l - a_r
        t = np.einsum("ij,ij->i", nodes - a_r, across) / np.maximum(
            np.einsum("ij,ij->i", across, across), 1e-12)
        left = np.clip(t, 0.0, 1.0)[:, None]
        mixed = left * w_l + (1.0 - left) * w_r
        w = (1.0 - share) * w + share * mixed
        w /= w.sum(1, keepdims=True)
        return torch.as_tensor(w.reshape(shape), dtype=torch.float32)

    return _remembered(key, build)


def _grid_nodes(box: Tensor, shape: tuple[int, int, int]) -> np.ndarray:
    """(nx * ny * nz, 3) float64 node positions of a grid of ``shape`` over ``box``, in the
    grids' (i, j, k) order."""
    lo, hi = box[0].double().cpu().numpy(), box[1].double().cpu().numpy()
    axes = [np.linspace(lo[i], hi[i], n) for i, n in enumerate(shape)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


DIFFUSION_TOLERANCE = 1e-4
"""The diffusion's conjugate gradients stop when every joint's residual norm is below this
fraction of its right-hand side's (or after the iteration budget)."""
DIFFUSION_LEVELS = 3
"""Grids the diffusion is solved on, coarse to fine: node spacing 4, 2 and 1 times ``cell``
(fewer where the box is too small for a coarser grid); each starts from the one before."""


def diffused_weight_grid(vertices: Tensor, weights: Tensor, box: Tensor, cell: float,
                         neighbours: int = 8, margin: float = 0.03, iterations: int = 200
                         ) -> Tensor:
    """Body weights diffused over a regular grid over ``box``: harmonic away from the body.

    Nodes within ``margin`` of a body vertex, and the node nearest each body vertex, keep
    :func:`body_weight_grid`'s values (the inverse-square blend of their ``neighbours``
    nearest vertices). Every other node takes the solution of Laplace's equation with those
    nodes held (the steady state of heat diffusion from them; no flux through the box's
    faces), on the grid's 6-neighbour graph with each edge weighted by 1 / spacing^2 of its
    axis. A node between two legs thus mixes both legs, and the pelvis above, by how near each
    is, where the nearest-vertex field jumps from one leg to the other at the mid-plane. By the
    maximum principle the exact solution is a convex mix of the held rows; the rows returned
    are clamped at 0 and renormalised to sum 1, which only removes the solver's residual.

    Solved by Jacobi-preconditioned conjugate gradients, all joints at once, on
    :data:`DIFFUSION_LEVELS` grids from coarse to fine, each started from the coarser
    solution (trilinear), each stopped at :data:`DIFFUSION_TOLERANCE` or after ``iterations``
    steps. Memoised with :func:`body_weight_grid`'s grids, keyed by all the inputs; each call
    returns a copy of its own.

    Args:
        vertices: (V, 3) body vertices (canonical space, metres).
        weights: (V, J) their skinning weights (rows sum to 1).
        box: (2, 3) min/max corners the grid spans exactly (metres).
        cell: node spacing in metres (about; each axis is divided evenly).
        neighbours: body vertices blended per held node.
        margin: metres; nodes this close to a body vertex keep the blended body weights.
        iterations: conjugate-gradient steps at most, per grid.

    Returns:
        (nx, ny, nz, J) float32 node weights (the layout of :func:`body_weight_grid`, the same
        shape), rows >= 0 summing to 1.
    """
    key = _grid_key(vertices, weights, box, cell, neighbours,
                    f" diffused {float(margin)!r} {int(iterations)}")
    return _remembered(key, lambda: _diffuse_onto_grid(vertices, weights, box, cell, neighbours,
                                                       margin, iterations))


def _diffuse_onto_grid(vertices: Tensor, weights: Tensor, box: Tensor, cell: float,
                       neighbours: int, margin: float, iterations: int) -> Tensor:
    """:func:`diffused_weight_grid` without the memo."""
    cells = [float(cell)]
    while len(cells) < DIFFUSION_LEVELS and min(grid_shape(box, 2 * cells[-1])) >= 4:
        cells.append(2 * cells[-1])
    verts = np.ascontiguousarray(vertices.detach().double().cpu().numpy())
    tree = KDTree(verts)
    grid = None
    for level_cell in reversed(cells):
        grid = _harmonic_level(vertices, weights, box, level_cell, neighbours, margin,
                               iterations, verts, tree, grid)
    rows = grid.clamp_min(0.0)
    return rows / rows.sum(-1, keepdim=True).clamp_min(1e-12)


def _harmonic_level(vertices: Tensor, weights: Tensor, box: Tensor, cell: float,
                    neighbours: int, margin: float, iterations: int, verts: np.ndarray,
                    tree: KDTree, start: Tensor | None) -> Tensor:
    """One grid of :func:`diffused_weight_grid`: the held nodes' blended weights, the free
    ones solved; ``start``: a coarser level's (mx, my, mz, J) solution over the same box to
    start the free nodes from (None: the blended weights). Returns (nx, ny, nz, J) float32
    (rows not yet renormalised)."""
    blended = _blend_onto_grid(vertices, weights, box, cell, neighbours)
    shape = tuple(blended.shape[:3])
    lo, hi = box[0].double().cpu().numpy(), box[1].double().cpu().numpy()
    spacing = (hi - lo) / (np.array(shape) - 1)
    nodes = _grid_nodes(box, shape)
    dist, _ = tree.query(nodes, k=1)
    held = dist.reshape(-1) <= margin
    nearest_node = np.clip(np.rint((verts - lo) / spacing), 0, np.array(shape) - 1)
    held[np.ravel_multi_index(nearest_node.astype(np.int64).T, shape)] = True
    values = blended.reshape(len(nodes), -1).double().numpy()
    free = ~held
    if not free.any():
        return blended
    adjacency = _grid_adjacency(shape, spacing)
    degree = np.asarray(adjacency.sum(axis=1)).reshape(-1)
    to_free = adjacency[free]
    system = (sp.diags(degree[free]) - to_free[:, free]).tocsr()
    rhs = to_free[:, held] @ values[held]
    if start is None:
        guess = values[free]
    else:
        points = torch.as_tensor(nodes[free], dtype=torch.float32)
        guess = sample_weight_grid(start, box.float().cpu(), points).double().numpy()
    values[free] = _conjugate_gradients(system, rhs, guess, 1.0 / degree[free], iterations)
    return torch.as_tensor(values.reshape(*shape, -1), dtype=torch.float32)


def _grid_adjacency(shape: tuple[int, int, int], spacing: np.ndarray) -> sp.csr_matrix:
    """(n, n) symmetric 6-neighbour adjacency of a grid of ``shape`` nodes (C order), each
    edge weighted 1 / spacing^2 of its axis (``spacing`` (3,) metres)."""
    index = np.arange(int(np.prod(shape))).reshape(shape)
    rows, cols, vals = [], [], []
    for axis in range(3):
        lower = index.take(np.arange(shape[axis] - 1), axis=axis).reshape(-1)
        upper = index.take(np.arange(1, shape[axis]), axis=axis).reshape(-1)
        edge = np.full(lower.shape, 1.0 / spacing[axis] ** 2)
        rows += [lower, upper]
        cols += [upper, lower]
        vals += [edge, edge]
    n = index.size
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(n, n))


def _conjugate_gradients(system: sp.csr_matrix, rhs: np.ndarray, guess: np.ndarray,
                         inverse_diagonal: np.ndarray, iterations: int) -> np.ndarray:
    """Solve ``system`` (n, n, symmetric positive definite) x = ``rhs`` (n, J) column by
    column, all columns at once, from ``guess`` (n, J); Jacobi preconditioner
    ``inverse_diagonal`` (n,). Stops at :data:`DIFFUSION_TOLERANCE` or after ``iterations``.
    The vectors are float32 (half the memory traffic), the dot products float64."""
    def dots(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.einsum("ij,ij->j", a, b, dtype=np.float64)

    system = system.astype(np.float32)
    inverse_diagonal = inverse_diagonal.astype(np.float32)[:, None]
    x = guess.astype(np.float32)
    residual = rhs.astype(np.float32) - system @ x
    scale = np.maximum(np.sqrt(dots(rhs, rhs)), 1e-12)
    z = inverse_diagonal * residual
    direction = z.copy()
    rz = dots(residual, z)
    for _ in range(iterations):
        if (np.sqrt(dots(residual, residual)) / scale).max() < DIFFUSION_TOLERANCE:
            break
        step = system @ direction
        curvature = dots(direction, step)
        alpha = np.divide(rz, curvature, out=np.zeros_like(rz), where=curvature > 0)
        alpha = alpha.astype(np.float32)
        x += direction * alpha
        residual -= step * alpha
        np.multiply(inverse_diagonal, residual, out=z)
        rz_next = dots(residual, z)
        beta = np.divide(rz_next, rz, out=np.zeros_like(rz), where=rz > 0)
        direction *= beta.astype(np.float32)
        direction += z
        rz = rz_next
    return x.astype(np.float64)


def sample_weight_grid(grid: Tensor, box: Tensor, points: Tensor) -> Tensor:
    """Trilinear lookup of a weight grid; points outside take the nearest face's values.

    A gather of the 8 corner rows, not ``grid_sample``: on the CPU it is about 2x faster, and
    4x with the gradient in the points (no gradient buffer the size of the grid).

    Args:
        grid: (nx, ny, nz, J) from :func:`body_weight_grid`.
        box: (2, 3) the box the grid spans.
        points: (..., 3).

    Returns:
        (..., J) weights; differentiable in ``points``.
    """
    lead = points.shape[:-1]
    nx, ny, nz, num = grid.shape
    rows = grid.reshape(-1, num)
    top = torch.tensor([nx - 1, ny - 1, nz - 1], dtype=points.dtype, device=points.device)
    u = ((points.reshape(-1, 3) - box[0]) / (box[1] - box[0])).clamp(0.0, 1.0) * top
    corner = torch.minimum(u.detach().floor(), top - 1)
    frac = u - corner
    corner = corner.long()
    base = (corner[:, 0] * ny + corner[:, 1]) * nz + corner[:, 2]
    out = points.new_zeros(base.shape[0], num)
    for dx in (0, 1):
        wx = frac[:, 0] if dx else 1.0 - frac[:, 0]
        for dy in (0, 1):
            wxy = wx * (frac[:, 1] if dy else 1.0 - frac[:, 1])
            for dz in (0, 1):
                w = wxy * (frac[:, 2] if dz else 1.0 - frac[:, 2])
                out = out + w[:, None] * rows[base + (dx * ny + dy) * nz + dz]
    return out.reshape(*lead, num)
