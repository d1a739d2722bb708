"""A trained avatar: extract the canonical surface for a pose, skin it with g^c, place it.

For a pose theta (docs/method.md#animation): set the pose encoding for theta, extract the zero level
set of f in the canonical box (coarse-to-fine marching cubes), forward-skin the vertices with
g^c and T(theta) (root rotation removed), then re-apply the global rotation and translation.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from scanimate.animate.node_memo import NodeMemo
from scanimate.body import lbs
from scanimate.errors import InputError
from scanimate.mesh.extract import (
    ExtractStats,
    cubic_cells,
    drop_floating_pieces,
    extraction_steps,
    project_to_level_set,
)
from scanimate.models.trained_run import TrainedRun
from scanimate.nets.mlp import POINT_CHUNK, matmul_precision
from scanimate.nets.pose_encoding import joint_rotation_features
from scanimate.utils.device import resolve_precision


@dataclass
class PosedMesh:
    """A mesh of the avatar in one pose (world space, metres)."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3)
    canonical_vertices: np.ndarray  # (V, 3)
    colors: np.ndarray | None  # (V, 3) in [0, 1]
    stats: ExtractStats


class Avatar:
    """Everything needed to pose a trained run (CPU or GPU).

    Args:
        run: a run directory (or an opened :class:`TrainedRun`) with complete skinning and
            geometry stages.
        device: torch device for the nets.
        subject_dir: the subject to read the body and shape from (default: the run's).
        precision: the SDF net's matrix products while the grid is evaluated: ``auto``,
            ``float32`` or ``bf16``, as :func:`scanimate.utils.device.resolve_precision`
            (default: the run's ``precision``, the one it was trained in). The projection onto
            the level set, the skinning and the colours are float32 whatever it is, so the
            vertices lie on the float32 surface; bf16 can still move the grid's sign changes
            where the surface is thin (``scripts/bench_animate.py --precision`` compares).

    The pose-independent part of f at the extraction grid's nodes (g^c's weights, the body's
    distance) is computed once per grid and kept (:class:`NodeMemo`) for the avatar's life.
    """

    def __init__(self, run: str | Path | TrainedRun, device: str | torch.device = "cpu",
                 subject_dir: str | Path | None = None, precision: str | None = None):
        if not isinstance(run, TrainedRun):
            run = TrainedRun.open(run, subject_dir)
        self.run = run
        self.cfg = run.cfg
        self.run_dir = run.root
        self.subject = run.subject(all_frames=False)
        self.space = run.canonical_space(self.subject)
        self.device = torch.device(device)
        skin, _ = run.load_skinning(self.subject, self.space, self.device)
        self.forward_net = skin.forward_net.eval()
        self.geometry = run.load_geometry(self.subject, self.space, self.device)
        self.texture = run.load_texture(self.geometry, self.device)
        self.rest_joints = run.rest_joints(self.subject)
        self.canonical_pose = torch.as_tensor(self.space.pose, dtype=torch.float32)
        self.precision = resolve_precision(precision or self.cfg.precision, self.device)
        self._memos: dict[tuple[int, int, int], NodeMemo] = {}
        self._frame_motions: dict[tuple[str, float], dict] = {}
        self.net_chunk = POINT_CHUNK  # points per call of the nets

    @property
    def box(self) -> np.ndarray:
        return self.geometry.box.cpu().numpy()

    @property
    def node_memos(self) -> tuple[NodeMemo, ...]:
        """The memos made so far, one per grid."""
        return tuple(self._memos.values())

    def node_memo(self, cells: tuple[int, int, int]) -> NodeMemo:
        """The memo of f's pose-independent terms at the nodes of a grid of ``cells`` per
        axis over the canonical box (made at first use)."""
        key = tuple(int(c) for c in cells)
        if key not in self._memos:
            self._memos[key] = NodeMemo(self.box, key)
        return self._memos[key]

    def _pose_features(self, pose: np.ndarray) -> torch.Tensor:
        """(1, 23, 4) joint rotation features of a (72,) pose, on the avatar's device."""
        return joint_rotation_features(torch.as_tensor(pose, dtype=torch.float32)[None]).to(
            self.device)

    @property
    def motion_lags(self) -> tuple[float, ...]:
        """The lags (seconds) of the recent motion the surface sees; empty: the pose alone."""
        return tuple(self.geometry.motion_lags)

    def sequence_motions(self, poses: np.ndarray, transls: np.ndarray, fps: float
                         ) -> list[np.ndarray | None]:
        """Per frame of a motion ((T, 72) poses, (T, 3) translations in metres, ``fps``) the
        (L, 99) recent motion the surface sees (docs/method.md#recent-motion), or Nones when it
        sees the pose alone: what the ``motions`` arguments below take."""
        if not self.motion_lags:
            return [None] * len(poses)
        from scanimate.models.geometry import sequence_motions

        times = np.arange(len(poses), dtype=np.float64) / float(fps)
        return list(sequence_motions(np.asarray(poses), np.asarray(transls), times,
                                     self.motion_lags).numpy())

    def frame_motion(self, frame, subject_dir: str | Path | None = None) -> np.ndarray | None:
        """The (L, 99) recent motion of a subject's frame (a
        :class:`~scanimate.data.dataset.Frame`) from the fits of the frames before it in its
        sequence, in ``subject_dir`` (default: the run's subject); None when the surface sees
        the pose alone or the folder has no such frame. Computed once per folder."""
        if not self.motion_lags:
            return None
        from scanimate.models.geometry import frame_unit, subject_motions

        root = Path(subject_dir if subject_dir is not None else self.subject.root).resolve()
        key = (str(root), frame_unit(frame))
        if key not in self._frame_motions:
            self._frame_motions[key] = subject_motions(
                root, self.motion_lags, key[1], self.cfg.geometry.motion_break_speed)
        found = self._frame_motions[key].get(frame.id)
        return None if found is None else found.numpy()

    def _motion(self, motion: np.ndarray | torch.Tensor | None) -> torch.Tensor | None:
        """(1, L, 99) recent motion on the avatar's device, None for none (a surface that sees
        the motion then takes a body that held still)."""
        if motion is None:
            return None
        return torch.as_tensor(motion, dtype=torch.float32)[None].to(self.device)

    def _pose_independent(self, x: torch.Tensor) -> torch.Tensor:
        """(M, 3) canonical points -> (M, J) g^c weights, with the body's distance (m) as an
        extra last column when the geometry has the body prior."""
        w, d = self.geometry.pose_independent_terms(x[None], self.forward_net)
        return w[0] if d is None else torch.cat([w[0], d[0, :, None]], dim=1)

    @torch.no_grad()
    def sdf_function(self, pose: np.ndarray, motion: np.ndarray | None = None):
        """points (M, 3) canonical -> (M,) signed distance (m) for a (72,) pose (and its
        (L, 99) recent motion, for a surface that sees it), float32 and differentiable in
        the points (the projection's Newton step; the pose encoding's weights held fixed),
        the box's faces counted as outside."""
        feats = self._pose_features(pose)
        moving = self._motion(motion)

        def fn(points: torch.Tensor) -> torch.Tensor:
            x = points.to(self.device, torch.float32)
            values = self.geometry.sdf(x[None], feats, self.forward_net, moving)[0].cpu()
            return self._cap_box_faces(points, values)

        return fn

    def _cap_box_faces(self, points: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
        """(M,) values at (M, 3) points with the box's faces counted as outside (at least
        0.1 mm), so that a surface that reaches them is capped there and the mesh stays
        closed."""
        box = torch.as_tensor(self.box, dtype=torch.float32)
        tol = 1e-6 * float((box[1] - box[0]).max())
        p = points.float().cpu()
        on_face = ((p - box[0]).abs() <= tol).any(-1) | ((p - box[1]).abs() <= tol).any(-1)
        return torch.where(on_face, values.clamp_min(1e-4), values)

    @torch.no_grad()
    def grid_values(self, poses: list[np.ndarray], points: list[np.ndarray],
                    memo: NodeMemo, motions: list | None = None) -> list[np.ndarray]:
        """f at the grid nodes of several poses in one batch: (M_k, 3) canonical points of
        pose k -> (M_k,) signed distances (m). The pose-independent terms come from ``memo``,
        the pose encodings are made per pose (with pose k's (L, 99) recent motion
        ``motions[k]`` where given), and the SDF net runs over all the points together in
        :attr:`net_chunk` chunks, in :attr:`precision`."""
        motions = _per_pose(motions, len(poses))
        sizes = [len(p) for p in points]
        on_host = torch.from_numpy(np.concatenate(points).astype(np.float32))
        x = on_host.to(self.device)
        terms = memo(x, self._pose_independent)
        body_prior = self.geometry.body_distance is not None
        w, d = (terms[:, :-1], terms[:, -1]) if body_prior else (terms, None)
        conds, start = [], 0
        for pose, motion, size in zip(poses, motions, sizes, strict=True):
            conds.append(self.geometry.encode(w[None, start:start + size],
                                              self._pose_features(pose),
                                              self._motion(motion))[0])
            start += size
        cond = torch.cat(conds)
        parts = []
        with matmul_precision(self.precision):
            for s in range(0, len(x), self.net_chunk):
                part = slice(s, s + self.net_chunk)
                parts.append(self.geometry.sdf_from_condition(
                    x[None, part], cond[None, part], None if d is None else d[None, part])[0])
        values = torch.cat(parts).cpu() if parts else torch.zeros(0)
        values = self._cap_box_faces(on_host, values).numpy()
        return np.split(values, np.cumsum(sizes)[:-1])

    @torch.no_grad()
    def canonical_mesh(self, pose: np.ndarray, resolution: int = 128, coarse: int = 32,
                       drop_floating: bool = True, project_steps: int = 1,
                       motion: np.ndarray | None = None):
        """Zero level set of f(., p(theta)) in the canonical box: (V,3), (F,3), stats.

        The grid has about ``resolution``^3 cells, shaped as cubes (:func:`cubic_cells`), and
        is refined from a coarse one of about ``coarse``^3.
        ``drop_floating`` keeps the connected piece with the most triangles and the cavities
        inside it, dropping the small pieces an under-trained SDF leaves in empty space (the
        body is one closed piece; :func:`scanimate.mesh.extract.drop_floating_pieces`).
        ``project_steps`` Newton steps then move the marching-cubes vertices onto the zero level
        set (at most half a cell each), in float32 and differentiating everything, so
        they lie on f's float32 zero level set whatever :attr:`precision` the grid used.
        ``motion``: the pose's (L, 99) recent motion, for a surface that sees it."""
        return self.canonical_meshes([pose], resolution, coarse, drop_floating,
                                     project_steps, [motion])[0]

    @torch.no_grad()
    def canonical_meshes(self, poses: list[np.ndarray], resolution: int = 128, coarse: int = 32,
                         drop_floating: bool = True, project_steps: int = 1,
                         motions: list | None = None) -> list[tuple]:
        """:meth:`canonical_mesh` of several poses, their grids evaluated in lockstep: each
        level's nodes of every pose go through the SDF net in one batch
        (:meth:`grid_values`), so that a GPU gets large batches; the meshes are those of
        :meth:`canonical_mesh` pose by pose (up to the rounding of a different batching)."""
        grids = self._evaluated_grids(poses, resolution, coarse, motions)
        return self._finish_canonical(grids, poses, drop_floating, project_steps, motions)

    @torch.no_grad()
    def _evaluated_grids(self, poses: list[np.ndarray], resolution: int, coarse: int,
                         motions: list | None = None) -> tuple[list, float]:
        """Every level of the poses' extractions but marching cubes: per pose its extraction
        generator and the values of its finest level, not yet sent; and half a cell (m)."""
        cells, coarse_cells = cubic_cells(self.box, resolution, coarse)
        levels = int(np.log2(int(np.asarray(cells)[0]) // int(np.asarray(coarse_cells)[0]))) + 1
        memo = self.node_memo(cells)
        poses = list(poses)
        steps = [extraction_steps(self.box, cells, coarse_cells) for _ in poses]
        values = self.grid_values(poses, [next(s) for s in steps], memo, motions)
        for _ in range(levels - 1):
            values = self.grid_values(poses, [st.send(v) for st, v in zip(steps, values,
                                                                          strict=True)], memo,
                                      motions)
        half_cell = 0.5 * float(np.min((self.box[1] - self.box[0]) / np.asarray(cells)))
        return list(zip(steps, values, strict=True)), half_cell

    def _finish_canonical(self, grids: tuple[list, float], poses: list[np.ndarray],
                          drop_floating: bool, project_steps: int,
                          motions: list | None = None) -> list[tuple]:
        """Marching cubes of :meth:`_evaluated_grids`' finest levels, then the floating pieces
        dropped and the vertices projected (see :meth:`canonical_mesh`)."""
        pending, half_cell = grids
        motions = _per_pose(motions, len(poses))
        out = []
        for pose, motion, (step, values) in zip(poses, motions, pending, strict=True):
            try:
                step.send(values)
                raise RuntimeError("the extraction asked for another level")
            except StopIteration as done:
                verts, faces, stats = done.value
            if drop_floating:
                verts, faces = drop_floating_pieces(verts, faces)
            if project_steps > 0 and len(verts):
                verts = project_to_level_set(verts, self.sdf_function(pose, motion),
                                             project_steps,
                                             max_step=half_cell)
            out.append((verts, faces, stats))
        return out

    @torch.no_grad()
    def skin(self, canonical_vertices: np.ndarray, pose: np.ndarray, transl: np.ndarray,
             weights: torch.Tensor | None = None) -> np.ndarray:
        """Forward-skin (N, 3) canonical vertices with g^c to the (72,) pose (radians), then
        place them in the world at the (3,) ``transl`` (metres), on the avatar's device.
        ``weights``: their (N, J) weights from :meth:`skinning_weights`, for a caller that
        poses the same vertices many times; None: evaluated here."""
        x = torch.as_tensor(canonical_vertices, dtype=torch.float32, device=self.device)
        world, _ = lbs.canonical_to_world(
            x[None], self.skinning_weights(x) if weights is None else weights.to(self.device),
            torch.as_tensor(pose, dtype=torch.float32, device=self.device)[None],
            torch.as_tensor(transl, dtype=torch.float32, device=self.device)[None],
            self.rest_joints.to(self.device), self.subject.body.parents,
            self.canonical_pose.to(self.device))
        return world[0].cpu().numpy().astype(np.float64)

    @torch.no_grad()
    def skinning_weights(self, canonical_points: torch.Tensor) -> torch.Tensor:
        """g^c's (N, J) forward weights at (N, 3) canonical points (on the avatar's device),
        evaluated :attr:`net_chunk` points at a time."""
        x = canonical_points.to(self.device, torch.float32)[None]
        n = self.net_chunk
        return torch.cat([self.forward_net(x[:, s:s + n]) for s in range(0, x.shape[1], n)],
                         dim=1)[0]

    @torch.no_grad()
    def colors(self, canonical_vertices: np.ndarray, pose: np.ndarray,
               motion: np.ndarray | None = None) -> np.ndarray | None:
        """(V, 3) vertex colours in [0, 1] from the texture field (None without one)."""
        if self.texture is None:
            return None
        feats = self._pose_features(pose)
        moving = self._motion(motion)
        x = torch.as_tensor(canonical_vertices, dtype=torch.float32, device=self.device)[None]
        n = self.net_chunk
        out = [self.texture(self.geometry, self.forward_net, x[:, s:s + n], feats, moving)
               for s in range(0, x.shape[1], n)]
        return torch.cat(out, dim=1)[0].cpu().numpy().astype(np.float32)

    def pose_mesh(self, pose: np.ndarray, transl: np.ndarray, resolution: int = 128,
                  coarse: int = 32, motion: np.ndarray | None = None) -> PosedMesh:
        """The clothed avatar in one pose (with its (L, 99) recent ``motion``, for a surface
        that sees it: :meth:`sequence_motions`)."""
        return self.pose_meshes([pose], [transl], resolution, coarse, [motion])[0]

    def pose_meshes(self, poses: list[np.ndarray], transls: list[np.ndarray],
                    resolution: int = 128, coarse: int = 32, motions: list | None = None
                    ) -> list[PosedMesh]:
        """The clothed avatar in several poses, their grids evaluated together
        (:meth:`canonical_meshes`); ``motions``: each pose's recent motion or None."""
        grids = self._evaluated_grids(list(poses), resolution, coarse, motions)
        return self._finish_posed(grids, list(poses), list(transls), motions)

    def stream_meshes(self, poses: list[np.ndarray], transls: list[np.ndarray],
                      resolution: int = 128, coarse: int = 32, batch: int = 1,
                      overlap: bool | None = None, motions: list | None = None
                      ) -> Iterator[PosedMesh]:
        """:meth:`pose_meshes` of consecutive groups of ``batch`` poses, yielded one mesh at a
        time in order. With ``overlap`` (default: on a GPU) a second thread finishes each
        group (marching cubes on the CPU, projection, skinning, colours) while the next
        group's grids are evaluated; the meshes are the same either way. ``motions``: each
        pose's recent motion (:meth:`sequence_motions`) or None."""
        poses, transls, size = list(poses), list(transls), max(1, batch)
        motions = _per_pose(motions, len(poses))
        if overlap is None:
            overlap = self.device.type == "cuda"
        groups = [(poses[s:s + size], transls[s:s + size], motions[s:s + size])
                  for s in range(0, len(poses), size)]
        if not overlap:
            for ps, ts, ms in groups:
                yield from self.pose_meshes(ps, ts, resolution, coarse, ms)
            return
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(1, thread_name_prefix="scanimate-finish") as pool:
            pending = None
            for ps, ts, ms in groups:
                job = pool.submit(self._finish_posed,
                                  self._evaluated_grids(ps, resolution, coarse, ms), ps, ts, ms)
                if pending is not None:
                    yield from pending.result()
                pending = job
            if pending is not None:
                yield from pending.result()

    def _finish_posed(self, grids: tuple[list, float], poses: list[np.ndarray],
                      transls: list[np.ndarray], motions: list | None = None
                      ) -> list[PosedMesh]:
        """:meth:`_finish_canonical`, then each mesh skinned, placed and coloured."""
        motions = _per_pose(motions, len(poses))
        with torch.no_grad():  # grad mode is per thread: say it here too
            canonical = self._finish_canonical(grids, poses, True, 1, motions)
            meshes = []
            for pose, transl, motion, (verts, faces, stats) in zip(poses, transls, motions,
                                                                   canonical, strict=True):
                if len(faces) == 0:
                    raise InputError("the avatar's surface is empty for this pose (untrained "
                                     "geometry?)")
                world = self.skin(verts, pose, transl)
                meshes.append(PosedMesh(world, faces, verts, self.colors(verts, pose, motion),
                                        stats))
        return meshes


def _per_pose(motions: list | None, count: int) -> list:
    """The ``motions`` argument of the meshing methods as one entry per pose (None: each pose
    without a motion)."""
    return [None] * count if motions is None else list(motions)
