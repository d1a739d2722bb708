"""Poses refined inside training: per-frame corrections of the fitted pose and translation,
learned with the implicit surface in the geometry stage
(docs/method.md#poses-refined-in-training).

A fitted pose that is slightly wrong carries its scan to a slightly wrong place in canonical
space; the scans then disagree there and the surface learns their blur. Here each training
frame i has a correction (d_theta_i (72,) radians, d_t_i (3,) metres) of its fit. Its scan
vertices keep the inverse-skinning weights W_i (N, 24) that the skinning stage gave them at the
fit, and are carried to canonical space with the corrected pose:

    x_p = R_0(theta_i + d_theta_i)^T (x - t_i - d_t_i - J_0) + J_0      (posed space)
    x_c = (sum_j W_ij T_j(theta_i + d_theta_i))^-1 x_p                  (inverse LBS)

so the canonical scan is a differentiable function of the correction, equal to the skinning
stage's canonical scan at zero. The geometry stage's surface term |f(x_c)| (linearised with
f's own gradient, so that it moves the poses and not the net twice) and its normal term then
pull every frame's canonical scan towards the surface that all frames agree on. Two pulls keep
the corrections honest:

    E_stay   = stay   * (|d_theta_i|^2 + 100 |d_t_i|^2)
    E_smooth = smooth * sum over neighbours k of (|d_theta_i - d_theta_k|^2 + 100 |...|^2)

(neighbours: frames of one sequence whose frame numbers differ by at most ``neighbour_gap``).
The corrections stay at zero for the first ``start`` share of the stage's iterations, while
the surface takes its shape from the fits. They are stepped by a row-wise Adam that moves only
the frames of the current batch (a frame not in the batch keeps its correction exactly).

With ``method`` "refit" the corrections are not stepped by that gradient. Instead, at each share
of ``refit_at`` of the stage's iterations, the avatar as it stands (the zero level set of f for
the frame's pose, skinned by g^c) is posed against every training frame's raw scan and the
frame's pose and translation refined for it (:class:`scanimate.fit.surface_refine.SurfaceRefiner`,
the energy of ``scanimate refit``: the posed surface against the scan, the fit's pose prior and
a pull towards the start); the frames are sampled from their scans carried with those poses
from then on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from scanimate.body import lbs
from scanimate.config import PoseRefineConfig, RefitConfig
from scanimate.data.subject_dir import parse_frame_id
from scanimate.errors import ConfigError
from scanimate.fit.surface_refine import (
    RefineResult,
    SkinnedSamples,
    SurfaceRefiner,
    sample_mesh_surface,
)
from scanimate.mesh.normals import face_areas_torch, face_normals_torch
from scanimate.nets.pose_encoding import joint_rotation_features
from scanimate.train.geometry import CanonicalSamples

TRANSL_SCALE = 10.0
"""A translation correction of 1 cm weighs in the pulls as a rotation of 0.1 rad."""


def refinement_wanted(cfg: PoseRefineConfig, fitted: bool) -> bool:
    """Whether a run refines its training poses: ``cfg.enabled`` "always", "never", or "auto"
    (for ``fitted`` subjects, those whose fits ``scanimate fit`` made)."""
    if cfg.enabled not in ("auto", "always", "never"):
        raise ConfigError(f"poses.enabled must be auto, always or never, not {cfg.enabled!r}")
    if not 0.0 <= cfg.start <= 1.0:
        raise ConfigError("poses.start must be a share of the iterations, in [0, 1]")
    if cfg.method not in ("gradient", "refit"):
        raise ConfigError(f"poses.method must be gradient or refit, not {cfg.method!r}")
    if cfg.method == "refit" and (not cfg.refit_at or
                                  not all(0.0 <= a < 1.0 for a in cfg.refit_at)):
        raise ConfigError("poses.refit_at must be shares of the iterations, each in [0, 1)")
    return cfg.enabled == "always" or (cfg.enabled == "auto" and fitted)


def sequence_neighbours(ids: Sequence[str], gap: int) -> np.ndarray:
    """(P, 2) int64 rows (i, k), i < k, of frames of one sequence (ids read by
    :func:`scanimate.data.subject_dir.parse_frame_id`) that follow each other in frame order
    with frame numbers at most ``gap`` apart. An id of another form is a sequence of its own,
    so it has no neighbours."""
    by_seq: dict[str, list[tuple[int, int]]] = {}
    for row, fid in enumerate(ids):
        seq, number = parse_frame_id(fid)
        by_seq.setdefault(seq, []).append((number, row))
    pairs = []
    for frames in by_seq.values():
        frames.sort()
        for (f0, r0), (f1, r1) in zip(frames, frames[1:], strict=False):
            if f1 - f0 <= gap:
                pairs.append((min(r0, r1), max(r0, r1)))
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)


class PoseCorrections(nn.Module):
    """Corrections of N frames' fits: ``delta`` (N, 75), columns 0-71 the pose (radians),
    72-74 the translation (metres), zero at the start.

    Args:
        fit_pose: (N, 72) fitted poses, radians; fit_transl: (N, 3) metres.
        neighbours: (P, 2) rows of neighbouring frames (:func:`sequence_neighbours`).
    """

    def __init__(self, fit_pose: Tensor, fit_transl: Tensor, neighbours: np.ndarray) -> None:
        super().__init__()
        self.register_buffer("fit_pose", torch.as_tensor(fit_pose, dtype=torch.float32))
        self.register_buffer("fit_transl", torch.as_tensor(fit_transl, dtype=torch.float32))
        self.register_buffer("neighbours", torch.as_tensor(neighbours, dtype=torch.int64))
        self.delta = nn.Parameter(torch.zeros(len(self.fit_pose), 75))

    def forward(self, rows: Tensor) -> tuple[Tensor, Tensor]:
        """Corrected pose (B, 72) and translation (B, 3) of frame ``rows`` (B,)."""
        d = self.delta[rows]
        return self.fit_pose[rows] + d[:, :72], self.fit_transl[rows] + d[:, 72:]

    def _scaled(self, d: Tensor) -> Tensor:
        return torch.cat([d[..., :72], TRANSL_SCALE * d[..., 72:]], dim=-1)

    def penalty(self, rows: Tensor, stay: float, smooth: float) -> Tensor:
        """E_stay + E_smooth of frame ``rows`` (B,), a mean over them (scalar): each frame's
        pull to its fit and to the corrections of its neighbours."""
        d = self._scaled(self.delta)
        total = stay * (d[rows] ** 2).sum(-1).mean()
        if smooth > 0 and len(self.neighbours):
            pair = self.neighbours
            chosen = torch.zeros(len(d), dtype=torch.bool, device=d.device)
            chosen[rows] = True
            touched = chosen[pair[:, 0]] | chosen[pair[:, 1]]
            if touched.any():
                p = pair[touched]
                diff = ((d[p[:, 0]] - d[p[:, 1]]) ** 2).sum(-1)
                total = total + smooth * diff.sum() / len(rows)
        return total

    def refined(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 72) corrected poses and (N, 3) translations, float64."""
        with torch.no_grad():
            rows = torch.arange(len(self.fit_pose), device=self.delta.device)
            pose, transl = self(rows)
        return pose.double().cpu().numpy(), transl.double().cpu().numpy()


class RowAdam:
    """Adam on chosen rows of one (N, C) parameter: the rows stepped get their own moment
    estimates and step counts, every other row is left exactly as it is (the frames of a
    batch move, the others keep their corrections and their momentum).

    Args:
        param: the (N, C) parameter.
        lr: (C,) per-column step sizes.
    """

    def __init__(self, param: Tensor, lr: Tensor, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8) -> None:
        self.param = param
        self.lr = lr.to(param.device, param.dtype)
        self.betas, self.eps = betas, eps
        self.m = torch.zeros_like(param, requires_grad=False)
        self.v = torch.zeros_like(param, requires_grad=False)
        self.t = torch.zeros(param.shape[0], dtype=torch.int64, device=param.device)

    @torch.no_grad()
    def step(self, rows: Tensor) -> None:
        """One Adam step of ``rows`` (B,) with the parameter's current gradient."""
        if self.param.grad is None or len(rows) == 0:
            return
        b1, b2 = self.betas
        g = self.param.grad[rows]
        self.t[rows] += 1
        t = self.t[rows].to(g.dtype)[:, None]
        self.m[rows] = b1 * self.m[rows] + (1 - b1) * g
        self.v[rows] = b2 * self.v[rows] + (1 - b2) * g * g
        m_hat = self.m[rows] / (1 - b1 ** t)
        v_hat = self.v[rows] / (1 - b2 ** t)
        self.param[rows] -= self.lr * m_hat / (v_hat.sqrt() + self.eps)

    def state_dict(self) -> dict:
        return {"m": self.m.clone(), "v": self.v.clone(), "t": self.t.clone(),
                "param": self.param.detach().clone()}

    def load_state_dict(self, state: dict) -> None:
        with torch.no_grad():
            self.m.copy_(state["m"])
            self.v.copy_(state["v"])
            self.t.copy_(state["t"])
            self.param.copy_(state["param"])


class JointOptimizer:
    """The geometry stage's Adam together with the corrections' :class:`RowAdam`, behind the
    optimiser interface :func:`scanimate.train.loop.optimizer_step` uses (``zero_grad``,
    ``step``, ``state_dict``, ``param_groups``). The corrections step only while ``active``,
    and only the frames of ``rows`` (set each iteration to the whole batch's rows). The state
    holds the corrections themselves, so a checkpoint resumes them."""

    def __init__(self, adam: torch.optim.Optimizer, poses: RowAdam,
                 kept: dict[str, Tensor] | None = None) -> None:
        self.adam, self.poses = adam, poses
        self.kept = kept or {}
        """Tensors that the state saves and restores in place as they are (the skeleton's
        shape correction)."""
        self.rows = torch.zeros(0, dtype=torch.int64)
        self.active = False

    @property
    def param_groups(self) -> list[dict]:
        return self.adam.param_groups

    def zero_grad(self, set_to_none: bool = True) -> None:
        self.adam.zero_grad(set_to_none=set_to_none)
        self.poses.param.grad = None

    def step(self) -> None:
        self.adam.step()
        if self.active:
            self.poses.step(self.rows.to(self.poses.param.device))

    def state_dict(self) -> dict:
        return {"adam": self.adam.state_dict(), "poses": self.poses.state_dict(),
                "kept": {k: v.detach().clone() for k, v in self.kept.items()}}

    def load_state_dict(self, state: dict) -> None:
        self.adam.load_state_dict(state["adam"])
        self.poses.load_state_dict(state["poses"])
        with torch.no_grad():
            for k, v in state.get("kept", {}).items():
                if k in self.kept:
                    self.kept[k].copy_(v)


@dataclass
class MovableScan:
    """A training scan that can be carried to canonical space with a corrected pose.

    Attributes:
        world: (N, 3) float32 scan vertices, world space, metres.
        weights: (N, 24) inverse-skinning weights the skinning stage gave them at the fit.
        faces: (F, 3) int64 the triangles the geometry stage samples (kept by the distortion
            filter, less those a hands-and-feet swap replaced).
        extra: triangles that do not move with the pose (the minimal body's hands and feet
            of that swap), or None.
    """

    world: Tensor
    weights: Tensor
    faces: Tensor
    extra: CanonicalSamples | None = None
    scan_faces: Tensor | None = None
    """(F', 3) int64 every triangle of the raw scan (what a "refit" round fits the avatar to;
    None: ``faces``)."""
    motion: Tensor | None = None
    """(L, 99) the frame's recent motion when the surface sees it, else None."""

    def raw(self) -> _WorldScan:
        """The raw scan as a "refit" round fits the avatar to it (world space, metres)."""
        faces = self.faces if self.scan_faces is None else self.scan_faces
        return _WorldScan(self.world.double().numpy(), faces.numpy())


@dataclass
class _WorldScan:
    """A raw scan as :meth:`SurfaceRefiner.refine` reads it: vertices (V, 3) metres, faces."""

    vertices: np.ndarray
    faces: np.ndarray


@torch.no_grad()
def avatar_surface_samples(model, forward_net: nn.Module, pose: np.ndarray, count: int,
                           resolution: int, seed: int = 0, motion: Tensor | None = None
                           ) -> SkinnedSamples | None:
    """``count`` points drawn by area on the zero level set of the geometry model's f for a
    (72,) ``pose`` (radians), extracted on about ``resolution``^3 cells of the canonical box
    (its largest connected piece), with their unit normals and g^c's forward weights, on the
    model's device; None while that surface is empty. ``motion``: the frame's (L, 99) recent
    motion for a surface that sees it.

    Args:
        model: the :class:`scanimate.models.geometry.GeometryModel` being trained.
        forward_net: g^c, (1, N, 3) canonical points -> (1, N, J) weights.
    """
    from scanimate.mesh.extract import drop_floating_pieces, extract_mesh

    device = model.box.device
    feats = joint_rotation_features(torch.as_tensor(pose, dtype=torch.float32)[None]).to(device)
    moving = None if motion is None else motion[None].to(device)

    def fn(points: Tensor) -> Tensor:
        return model.sdf(points.to(device)[None].float(), feats, forward_net, moving)[0].cpu()

    was_training = model.training
    model.eval()
    verts, faces, _ = extract_mesh(fn, model.box.cpu().numpy(), resolution=resolution,
                                   coarse=max(8, resolution // 4), torch_input=True)
    model.train(was_training)
    if len(faces) == 0:
        return None
    verts, faces = drop_floating_pieces(verts, faces)
    return sample_mesh_surface(verts, faces, count, seed, lambda x: forward_net(x[None])[0],
                               device)


def _side_by_side(fn, jobs: list, device: torch.device) -> list:
    """``[fn(job) for job in jobs]``, on the CPU in as many threads as torch has (each job on
    one thread: small tensors, a second thread per job costs more than it gives); in order."""
    workers = min(len(jobs), torch.get_num_threads()) if device.type == "cpu" else 1
    if workers <= 1:
        return [fn(job) for job in jobs]
    from concurrent.futures import ThreadPoolExecutor

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            return list(pool.map(fn, jobs))
    finally:
        torch.set_num_threads(threads)


class PoseRefiner:
    """Everything the geometry loop needs to move the training poses.

    Args:
        corrections: the frames' :class:`PoseCorrections`.
        scans: one :class:`MovableScan` per frame, in the same row order.
        rest_joints: (24, 3) rest joints of the subject's shape, metres.
        parents: (24,) the kinematic tree.
        canonical_pose: (72,) the run's canonical pose.
        cfg: the settings.
        shape_joints: (K, 24, 3) the rest joints' change per unit of each beta (metres), for
            ``cfg.skeleton``; betas_std: (K,) the body's spread of each beta.
    """

    def __init__(self, corrections: PoseCorrections, scans: list[MovableScan],
                 rest_joints: Tensor, parents: Sequence[int] | np.ndarray,
                 canonical_pose: Tensor, cfg: PoseRefineConfig,
                 shape_joints: Tensor | None = None, betas_std: np.ndarray | None = None
                 ) -> None:
        if len(scans) != len(corrections.fit_pose):
            raise ValueError("one movable scan per corrected frame")
        if cfg.skeleton and cfg.method == "refit" and shape_joints is None:
            raise ConfigError("poses.skeleton needs a body with a shape space")
        self.corrections, self.scans, self.cfg = corrections, scans, cfg
        self.fit_joints = torch.as_tensor(rest_joints, dtype=torch.float32)
        self.shape_joints = None if shape_joints is None else torch.as_tensor(
            shape_joints, dtype=torch.float32)
        self.betas_std = betas_std
        self.shape = torch.zeros(0 if shape_joints is None else len(shape_joints))
        """(K,) the skeleton's shape correction (betas) found so far (zero: the fit's)."""
        self.skeleton_rounds: list[dict] = []
        """The figures of each round's skeleton fit (:meth:`refit_round`)."""
        self.parents = parents
        self.canonical_pose = torch.as_tensor(canonical_pose, dtype=torch.float32)
        self.rounds: list[dict] = []
        """The figures of the "refit" rounds run so far (:meth:`refit_round`)."""
        self.round_distances: list[np.ndarray] = []
        """Per refit round, (N, 2) each frame's scan-to-avatar median distance before and after
        the round (mm; NaN for a frame the round did not refine), for the pose report."""

    @property
    def rest_joints(self) -> Tensor:
        """(24, 3) the rest joints the scans are carried and the avatar skinned with: the
        fit's, moved by the skeleton's shape correction (metres)."""
        if self.shape_joints is None:
            return self.fit_joints
        return self.fit_joints + torch.einsum("k,kjc->jc", self.shape, self.shape_joints)

    def optimizer(self) -> RowAdam:
        lr = torch.cat([torch.full((72,), self.cfg.lr), torch.full((3,), self.cfg.lr_transl)])
        return RowAdam(self.corrections.delta, lr)

    def start_iteration(self, total: int) -> int:
        return int(round(self.cfg.start * total))

    def _carried(self, row: int) -> tuple[Tensor, Tensor]:
        """Frame ``row``'s (N, 3) canonical scan vertices with its corrected pose, and that
        (1, 72) pose, both differentiable in the correction."""
        scan = self.scans[row]
        pose, transl = self.corrections(torch.tensor([row]))
        joints = self.rest_joints
        posed = lbs.remove_global(scan.world[None], pose[:, :3], joints[None, 0], transl)
        t = lbs.posed_space_transforms(pose, joints, self.parents, self.canonical_pose)
        return lbs.inverse_lbs(posed, scan.weights[None], t)[0], pose

    def canonical_vertices(self, row: int) -> Tensor:
        """(N, 3) frame ``row``'s scan vertices in canonical space with its corrected pose,
        differentiable in the correction."""
        return self._carried(row)[0]

    def samples(self, row: int) -> CanonicalSamples:
        """Frame ``row``'s triangles in canonical space with its corrected pose (corners and
        normals differentiable in the correction; areas, for drawing, and the pose features
        not), plus its fixed extra triangles."""
        scan = self.scans[row]
        verts, pose = self._carried(row)
        corners = verts[scan.faces]
        normals = face_normals_torch(verts, scan.faces, unit=True)
        areas = face_areas_torch(verts.detach(), scan.faces)
        if scan.extra is not None:
            corners = torch.cat([corners, scan.extra.corners.to(corners.dtype)])
            normals = torch.cat([normals, scan.extra.normals.to(normals.dtype)])
            areas = torch.cat([areas, scan.extra.areas.to(areas.dtype)])
        return CanonicalSamples(corners, normals, areas,
                                joint_rotation_features(pose.detach())[0], motion=scan.motion)

    def penalty(self, rows: Tensor) -> Tensor:
        return self.corrections.penalty(rows, self.cfg.stay, self.cfg.smooth)

    def refit_iterations(self, total: int) -> list[int]:
        """The iterations (sorted, distinct) of a ``total``-iteration stage at whose start a
        "refit" round runs; none for the "gradient" method."""
        if self.cfg.method != "refit":
            return []
        return sorted({min(total - 1, max(0, int(round(a * total)))) for a in self.cfg.refit_at})

    def refit_config(self) -> RefitConfig:
        """The settings of a "refit" round's :class:`SurfaceRefiner` (``scanimate refit``'s
        energy with this run's iterations, resolution and points)."""
        c = self.cfg
        return RefitConfig(iterations=c.refit_iterations, resolution=c.refit_resolution,
                           avatar_points=c.refit_points, scan_points=c.refit_points, passes=1)

    def refit_round(self, model, forward_net: nn.Module, rows: Sequence[int] | None = None
                    ) -> dict[str, float]:
        """One "refit" round: frames ``rows`` (default all) refined for the avatar as it
        stands, each from its current corrected pose, and their corrections set to the result
        (a frame whose refinement did not lower the energy keeps its correction). With several
        processes each refines its share of the rows and the corrections are summed across
        them. Returns the round's figures: frames, kept, the scans' median distance to the
        posed surface before and after (mm, means over the frames), seconds.

        Args:
            model: the geometry model; forward_net: g^c.
        """
        import time

        from scanimate.train import distributed as D

        t0 = time.perf_counter()
        cfg = self.refit_config()
        rank, size = D.world()
        rows = list(range(len(self.scans))) if rows is None else [int(r) for r in rows]
        mine = rows[rank::size]
        device = model.box.device

        def samples_for(pose: np.ndarray, motion: Tensor | None = None) -> SkinnedSamples:
            found = avatar_surface_samples(model, forward_net, pose, cfg.avatar_points,
                                           cfg.resolution, cfg.seed, motion)
            if found is None:
                raise ValueError("the surface is empty")
            return found

        fit_pose = self.corrections.fit_pose
        fit_transl = self.corrections.fit_transl
        new = torch.zeros_like(self.corrections.delta)
        picked = torch.zeros(len(new), dtype=new.dtype, device=new.device)
        figures = torch.zeros(3, dtype=torch.float64)
        distances = torch.zeros(len(new), 3, dtype=torch.float64)  # before, after, refined
        # the surfaces first, one frame after another with every thread (f on a grid), then
        # the frames' small optimisations side by side, one CPU thread each
        jobs = []
        for row in mine:
            with torch.no_grad():
                pose, transl = self.corrections(torch.tensor([row]))
            pose, transl = pose[0].cpu().numpy(), transl[0].cpu().numpy()
            try:
                jobs.append((row, pose, transl, samples_for(pose, self.scans[row].motion)))
            except ValueError:  # an empty surface: the frame keeps its correction
                new[row] = self.corrections.delta[row].detach()
                picked[row] = 1.0

        if self.cfg.skeleton:  # every process joins (a collective), with frames or not
            self._fit_skeleton(jobs, samples_for, device)
        refiner = SurfaceRefiner(samples_for, self.rest_joints.to(device), self.parents,
                                 self.canonical_pose.to(device), cfg)

        def run(job) -> RefineResult:
            row, pose, transl, samples = job
            scan = self.scans[row]
            draw = None if scan.motion is None else (
                lambda p: samples_for(p, scan.motion))
            return refiner.refine(scan.raw(), pose, transl, samples, draw)

        for (row, _, _, _), out in zip(jobs, _side_by_side(run, jobs, device), strict=True):
            p = torch.as_tensor(out.pose, dtype=new.dtype, device=new.device)
            t = torch.as_tensor(out.transl, dtype=new.dtype, device=new.device)
            new[row, :72] = p - fit_pose[row].to(new.device)
            new[row, 72:] = t - fit_transl[row].to(new.device)
            picked[row] = 1.0
            figures += torch.tensor([float(out.kept), out.before_mm, out.after_mm],
                                    dtype=torch.float64)
            distances[row] = torch.tensor([out.before_mm, out.after_mm, 1.0],
                                          dtype=torch.float64)
        new, picked = D.sum_across(new).to(new.device), D.sum_across(picked).to(new.device)
        figures = D.sum_across(figures).cpu()
        distances = D.sum_across(distances).cpu().numpy()
        distances[distances[:, 2] == 0, :2] = np.nan
        self.round_distances.append(distances[:, :2])
        with torch.no_grad():
            chosen = picked > 0
            self.corrections.delta[chosen] = new[chosen]
        n = max(1, len(rows))
        return {"frames": len(rows), "kept": int(figures[0].item()),
                "before_mm": float(figures[1].item()) / n,
                "after_mm": float(figures[2].item()) / n,
                "seconds": time.perf_counter() - t0}

    def _fit_skeleton(self, jobs: list, samples_for, device: torch.device) -> None:
        """The round's skeleton fit (:func:`~scanimate.fit.surface_refine.refine_skeleton`)
        on ``poses.skeleton_frames`` of this process's ``jobs`` (row, pose, transl, samples),
        evenly spread; with several processes their corrections are averaged. Sets
        :attr:`shape` and records the figures."""
        from scanimate.fit.surface_refine import SkeletonFrame, refine_skeleton
        from scanimate.train import distributed as D

        c = self.cfg
        found = torch.zeros(len(self.shape) + 1)  # the correction, and 1 when fitted here
        record: dict = {"frames": 0}
        if jobs:
            pick = np.unique(np.linspace(0, len(jobs) - 1, max(1, c.skeleton_frames))
                             .round().astype(int))
            frames = []
            for k in pick:
                row, pose, transl, samples = jobs[k]
                frames.append(SkeletonFrame(self.scans[row].raw(), samples, pose, transl))
            refiner = SurfaceRefiner(samples_for, self.fit_joints.to(device), self.parents,
                                     self.canonical_pose.to(device), self.refit_config())
            out = refine_skeleton(refiner, frames, self.fit_joints, self.shape_joints,
                                  self.shape.numpy(), self.betas_std, c.skeleton_iterations,
                                  c.skeleton_points, c.skeleton_lr, c.skeleton_stay)
            found[:-1] = torch.as_tensor(out.shape, dtype=torch.float32)
            found[-1] = 1.0
            record = {**out.to_json(), "frames": len(frames)}
        found = D.sum_across(found).cpu()
        if found[-1] > 0:
            self.shape.copy_(found[:-1] / found[-1])
        self.skeleton_rounds.append(record)

    @torch.no_grad()
    def all_samples(self) -> list[CanonicalSamples]:
        """Every frame's :meth:`samples` with its current correction, held fixed (no gradient
        to the corrections)."""
        return [self.samples(row) for row in range(len(self.scans))]
