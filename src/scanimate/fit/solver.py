"""The fitting schedule: hypotheses for the first frame, tracking, then one joint refinement.

1. **First frame** (and any frame whose residual jumps): :func:`hypotheses` poses the body
   facing +z, +x, -z and -x with the arms down, in A and in T; each is refined briefly (all of
   them in one batch) and the best by the data term is refined further.
2. **Tracking**: each later frame of a sequence starts from the previous frame's fit.
3. **Refinement**: every frame at once, with the temporal smoothness of pose and translation
   between neighbouring frames of a sequence (the shape held, unless ``refine_shape``).

Everything is a :class:`FitState` of tensors optimised by Adam on :func:`energy`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from scanimate.body.skeleton import JOINT_INDEX, NUM_JOINTS
from scanimate.config import FitConfig
from scanimate.fit import energy as E
from scanimate.fit.prior import PosePrior, joint_limits, limit_penalty, shape_penalty

NEUTRAL_JOINTS: tuple[int, ...] = tuple(JOINT_INDEX[n] for n in (
    "left_wrist", "right_wrist", "left_hand", "right_hand", "left_foot", "right_foot"))
"""Joints whose rotation the scan barely shows: scanners capture hands and feet badly, and a
wrist's or a toe's turn moves little surface."""


@dataclass
class Target:
    """What one batch element is fitted to."""

    scan: E.ScanTarget
    floor: float | None = None
    landmarks: np.ndarray | None = None  # (24, 3) metres, NaN where none
    points_t: Tensor = field(init=False)

    def __post_init__(self) -> None:
        self.points_t = torch.as_tensor(self.scan.points)


@dataclass
class FitState:
    """Parameters of B bodies: pose (B, 72) radians, transl (B, 3) metres, betas (B or 1, K)."""

    pose: Tensor
    transl: Tensor
    betas: Tensor

    def detach(self) -> FitState:
        return FitState(self.pose.detach().clone(), self.transl.detach().clone(),
                        self.betas.detach().clone())

    def select(self, i: int) -> FitState:
        b = self.betas[i: i + 1] if self.betas.shape[0] > 1 else self.betas
        return FitState(self.pose[i: i + 1].detach().clone(),
                        self.transl[i: i + 1].detach().clone(), b.detach().clone())


class Solver:
    """Fits :class:`FitBody` to scan targets with the priors of :mod:`scanimate.fit.prior`."""

    def __init__(self, body: E.FitBody, config: FitConfig, prior: PosePrior | None = None,
                 device: torch.device | None = None) -> None:
        self.device = device or torch.device("cpu")
        self.body = body.to(self.device)
        self.cfg = config
        self.prior = prior
        lo, hi = joint_limits()
        self.lo = torch.as_tensor(lo, dtype=torch.float32, device=self.device)
        self.hi = torch.as_tensor(hi, dtype=torch.float32, device=self.device)
        self.rng = np.random.default_rng(config.seed)
        self.iterations = 0
        self.sigma_scale = 1.0

    # ------------------------------------------------------------------ energy
    def energy(self, state: FitState, targets: list[Target], pairs: Tensor | None = None,
               ) -> tuple[Tensor, dict[str, Tensor]]:
        """Total energy (scalar) and its per-element terms (each (B,)).

        Args:
            targets: one per batch element, or one for all.
            pairs: (E, 2) indices of batch elements that are neighbouring frames (smoothness).
        """
        cfg = self.cfg
        b = state.pose.shape[0]
        betas = state.betas.expand(b, -1)
        pts, normals, joints = self.body.pose(state.pose, betas, state.transl)
        sig = self.sigma_scale
        tg = targets if len(targets) == b else targets * b
        b2s, out_res, plain = [], [], []
        for k in range(b):  # each element against its own scan
            cost, res, flat = E.body_to_scan(pts[k: k + 1], tg[k].scan, sig * cfg.sigma_body,
                                             cfg.outside_weight)
            b2s.append(cost)
            out_res.append(res)
            plain.append(flat)
        picks = [torch.as_tensor(self.rng.integers(len(t.points_t), size=cfg.scan_points))
                 for t in tg]
        scan_pts = torch.stack([t.points_t[p] for t, p in zip(tg, picks, strict=True)])
        s2b, s2b_res, uncovered = self._scan_to_body(pts, normals, scan_pts.to(pts), sig)
        terms = {
            "body": torch.cat(b2s), "scan": s2b,
            "limits": limit_penalty(state.pose, self.lo, self.hi),
            "prior": (self.prior.penalty(state.pose) if self.prior is not None
                      else state.pose.new_zeros(b)),
            "floor": torch.cat([E.floor_penalty(pts[k: k + 1], tg[k].floor) for k in range(b)]),
            "neutral": (state.pose.reshape(b, NUM_JOINTS, 3)[:, list(NEUTRAL_JOINTS)] ** 2
                        ).sum((1, 2)),
        }
        marks = [t.landmarks for t in tg]
        if any(m is not None for m in marks):
            arr = np.stack([np.full((NUM_JOINTS, 3), np.nan) if m is None else m for m in marks])
            mask = torch.as_tensor(np.isfinite(arr).all(-1), dtype=pts.dtype, device=pts.device)
            goal = torch.as_tensor(np.nan_to_num(arr), dtype=pts.dtype, device=pts.device)
            terms["landmarks"] = E.landmark_penalty(joints, goal, mask)
        total = (cfg.w_body * terms["body"] + cfg.w_scan * terms["scan"]
                 + cfg.w_limits * terms["limits"] + cfg.w_pose_prior * terms["prior"]
                 + cfg.w_neutral * terms["neutral"] + cfg.w_floor * terms["floor"]
                 + cfg.w_landmarks * terms.get("landmarks", 0.0)).sum()
        total = total + cfg.w_shape * shape_penalty(state.betas, self.body.betas_std).sum()
        if pairs is not None and len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            smooth_pose = ((state.pose[i, 3:] - state.pose[j, 3:]) ** 2).sum(-1)
            smooth_transl = ((state.transl[i] - state.transl[j]) ** 2).sum(-1)
            total = total + (cfg.w_smooth_pose * smooth_pose
                             + cfg.w_smooth_transl * smooth_transl).sum()
        terms["outside"] = torch.cat(out_res)
        terms["body_plain"] = torch.cat(plain)
        terms["median"] = s2b_res
        terms["uncovered"] = uncovered
        return total, terms

    def _scan_to_body(self, pts: Tensor, normals: Tensor, scan_pts: Tensor, sig: float
                      ) -> tuple[Tensor, Tensor, Tensor]:
        out = [E.scan_to_body(pts[k: k + 1], normals[k: k + 1], scan_pts[k],
                              sig * self.cfg.sigma_scan) for k in range(pts.shape[0])]
        return tuple(torch.cat(parts) for parts in zip(*out, strict=True))

    # ---------------------------------------------------------------- optimise
    def optimise(self, state: FitState, targets: list[Target], iterations: int,
                 free: tuple[str, ...] = ("pose", "transl", "betas"), lr: float | None = None,
                 pairs: Tensor | None = None, stages: int = 1, anneal: float = 1.0,
                 joints: list[int] | None = None) -> dict[str, np.ndarray]:
        """Adam on the named parameters of ``state`` (in place).

        ``stages=2`` spends the first third on the root orientation, translation and shape
        only. ``anneal`` > 1 starts the robust scales that many times wider and narrows them
        geometrically to their set values (graduated non-convexity). Returns the final terms
        as (B,) numpy arrays (the scale of a residual: metres). ``joints``: only these joints'
        rotations move. The learning rate decays linearly to a fifth; the translation's is a
        quarter of the rotations'.
        """
        lr = lr or self.cfg.lr
        params = {name: getattr(state, name).requires_grad_(name in free)
                  for name in ("pose", "transl", "betas")}
        scale = {"pose": 1.0, "transl": 0.25, "betas": 1.0}
        opt = torch.optim.Adam([{"params": [p], "lr": lr * scale[n]}
                                for n, p in params.items() if n in free], lr=lr)
        base = [g["lr"] for g in opt.param_groups]
        body_mask = torch.ones(1, 3 * NUM_JOINTS, device=self.device)
        body_mask[:, 3:] = 0.0
        only = None
        if joints is not None:
            only = torch.zeros(1, NUM_JOINTS, 3, device=self.device)
            only[:, joints] = 1.0
            only = only.reshape(1, -1)
        warm = iterations // 3 if stages > 1 else 0
        for it in range(iterations):
            self.sigma_scale = anneal ** (1.0 - it / max(iterations - 1, 1))
            opt.zero_grad(set_to_none=True)
            total, _ = self.energy(state, targets, pairs)
            total.backward()
            if it < warm and state.pose.grad is not None:
                state.pose.grad.mul_(body_mask)
            if only is not None and state.pose.grad is not None:
                state.pose.grad.mul_(only)
            decay = 1.0 - 0.8 * it / max(iterations - 1, 1)
            for group, lr0 in zip(opt.param_groups, base, strict=True):
                group["lr"] = lr0 * decay
            opt.step()
            self.iterations += 1
        for p in params.values():
            p.requires_grad_(False)
        self.sigma_scale = 1.0
        with torch.no_grad():
            _, terms = self.energy(state, targets, pairs)
        return {k: v.detach().cpu().numpy() for k, v in terms.items()}

    # -------------------------------------------------------------- schedules
    def hypotheses(self, target: Target, betas: Tensor) -> FitState:
        """12 starting bodies: facing +z, +x, -z, -x, each with arms down, A and T, placed on
        the scan (centred horizontally, lowest points level)."""
        pose = []
        for yaw in (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi):
            for arm in (75.0, 45.0, 0.0):
                p = np.zeros((NUM_JOINTS, 3))
                p[0, 1] = yaw
                p[JOINT_INDEX["left_shoulder"], 2] = -math.radians(arm)
                p[JOINT_INDEX["right_shoulder"], 2] = math.radians(arm)
                pose.append(p.reshape(-1))
        pose_t = torch.as_tensor(np.stack(pose), dtype=torch.float32, device=self.device)
        b = pose_t.shape[0]
        zero = torch.zeros(b, 3, device=self.device)
        with torch.no_grad():
            pts, _, _ = self.body.pose(pose_t, betas.expand(b, -1), zero)
        scan = torch.as_tensor(target.scan.points, device=self.device)
        centre = 0.5 * (scan.min(0).values + scan.max(0).values)
        transl = centre - 0.5 * (pts.min(1).values + pts.max(1).values)
        lowest = target.floor if target.floor is not None else float(scan[:, 1].min())
        transl[:, 1] = lowest - pts[..., 1].min(1).values
        return FitState(pose_t, transl, betas.expand(b, -1).clone())

    def initialise(self, target: Target, betas: Tensor | None = None,
                   fit_shape: bool = True, extra: FitState | None = None
                   ) -> tuple[FitState, dict]:
        """Fit one frame from scratch: every hypothesis briefly, then the best one fully.
        ``extra``: more starts (B', with the same shape) refined and judged with the
        hypotheses (a sparse scan's previous fit: an unlikely pose none of them resembles)."""
        cfg = self.cfg
        if betas is None:
            betas = torch.zeros(1, self.body.num_betas, device=self.device)
        state = self.hypotheses(target, betas)
        if extra is not None:
            n = extra.pose.shape[0]
            state = FitState(torch.cat([state.pose, extra.pose.detach().to(state.pose)]),
                             torch.cat([state.transl, extra.transl.detach().to(state.transl)]),
                             torch.cat([state.betas, betas.expand(n, -1).to(state.betas)]))
        free = ("pose", "transl", "betas") if fit_shape else ("pose", "transl")
        terms = self.optimise(state, [target], cfg.init_iterations, free, stages=2,
                              anneal=cfg.anneal)
        score = self.start_score(terms)
        best = int(np.argmin(score))
        chosen = state.select(best)
        terms = self.optimise(chosen, [target], cfg.init_refine_iterations, free,
                              anneal=cfg.anneal)
        return chosen, {"hypothesis": best, "scores": score.round(5).tolist(),
                        **{k: float(v[0]) for k, v in terms.items()}}

    def track(self, previous: FitState, target: Target, before: FitState | None = None
              ) -> tuple[FitState, dict]:
        """Fit a frame starting from the previous frame's fit (shape held), moved on by the
        velocity between the two frames before it when ``before`` is given."""
        state = previous.detach()
        if before is not None:
            state.pose[:, 3:] += self.cfg.momentum * (previous.pose[:, 3:] - before.pose[:, 3:])
            state.transl += self.cfg.momentum * (previous.transl - before.transl)
        terms = self.optimise(state, [target], self.cfg.track_iterations, ("pose", "transl"),
                              anneal=self.cfg.track_anneal)
        return state, {k: float(v[0]) for k, v in terms.items()}

    ARM_STARTS = ((0.26, -0.97, 0.0), (0.71, -0.71, 0.0), (1.0, 0.0, 0.0), (0.5, 0.87, 0.0),
                  (0.0, 0.0, 1.0), (0.0, 0.87, 0.5), (0.0, 1.0, 0.0))
    """Left upper-arm directions to start from (mirrored in x for the right arm): lowered 75 /
    45 degrees, T, raised 60 degrees sideways, forwards, raised 150 degrees forwards,
    overhead."""
    LEG_STARTS = ((0.0, 0.0), (-45.0, 20.0), (-90.0, 90.0))
    """Leg starts (hip, knee flexion in degrees): straight, a step, a kick."""

    def limb_hypotheses(self, previous: FitState, limb: str) -> FitState:
        """The previous fit with a limb set to each of its canonical starts, plus the previous
        fit itself. ``limb``: ``arms`` (both, mirrored: :data:`ARM_STARTS`), ``left_leg`` or
        ``right_leg`` (:data:`LEG_STARTS`)."""
        poses = [previous.pose[0].detach().clone()]
        starts = self.ARM_STARTS if limb == "arms" else self.LEG_STARTS
        for start in starts:
            p = previous.pose[0].detach().clone().reshape(NUM_JOINTS, 3)
            if limb == "arms":
                for side, mirror in (("left", 1.0), ("right", -1.0)):
                    sh, el = JOINT_INDEX[f"{side}_shoulder"], JOINT_INDEX[f"{side}_elbow"]
                    # the shortest rotation from the rest direction (+-x) to the start one
                    rest = np.array([mirror, 0.0, 0.0])
                    goal = np.array(start) * np.array([mirror, 1.0, 1.0])
                    goal = goal / np.linalg.norm(goal)
                    axis = np.cross(rest, goal)
                    angle = math.atan2(np.linalg.norm(axis), float(rest @ goal))
                    rotvec = axis / max(np.linalg.norm(axis), 1e-9) * angle
                    p[sh] = torch.as_tensor(rotvec, dtype=p.dtype)
                    p[el] = 0.0
            else:
                side = limb.split("_")[0]
                hip, knee = start
                p[JOINT_INDEX[f"{side}_hip"]] = 0.0
                p[JOINT_INDEX[f"{side}_knee"]] = 0.0
                p[JOINT_INDEX[f"{side}_hip"], 0] = math.radians(hip)
                p[JOINT_INDEX[f"{side}_knee"], 0] = math.radians(knee)
            poses.append(p.reshape(-1))
        b = len(poses)
        return FitState(torch.stack(poses), previous.transl.detach().expand(b, -1).clone(),
                        previous.betas.detach().clone())

    def recover(self, previous: FitState, target: Target) -> tuple[FitState, dict]:
        """Re-fit a frame that tracking lost: the arms' starts (both arms at once, the whole
        pose free), then each leg's, each refined briefly and the best kept (the current fit
        is among the starts); then the frame is refined as long as a tracked frame."""
        cfg = self.cfg
        chosen = previous.detach()
        picks = {}
        for limb in ("arms", "left_leg", "right_leg"):
            state = self.limb_hypotheses(chosen, limb)
            terms = self.optimise(state, [target], cfg.recover_iterations, ("pose", "transl"),
                                  anneal=cfg.track_anneal)
            best = int(np.argmin(self.start_score(terms)))
            picks[limb] = best
            chosen = state.select(best)
        terms = self.optimise(chosen, [target], cfg.track_iterations, ("pose", "transl"))
        return chosen, {"starts": picks, **{k: float(v[0]) for k, v in terms.items()}}

    def start_score(self, terms: dict) -> np.ndarray:
        """(B,) how good each of several starts is after its brief refinement: the data
        terms with the outside weight left out (a symmetric robust distance)."""
        return self.cfg.w_body * terms["body_plain"] + self.cfg.w_scan * terms["scan"]

    def score(self, terms: dict) -> float:
        """The data part of an energy's terms (what a jump and the choice of start look at)."""
        return float(self.cfg.w_body * terms["body"] + self.cfg.w_scan * terms["scan"])

    def refine(self, state: FitState, targets: list[Target], pairs: Tensor,
               fit_shape: bool = True) -> dict[str, np.ndarray]:
        """Every frame at once (B = frames), the shape shared, with temporal smoothness."""
        free = ("pose", "transl", "betas") if fit_shape else ("pose", "transl")
        return self.optimise(state, targets, self.cfg.refine_iterations, free,
                             lr=0.5 * self.cfg.lr, pairs=pairs)
