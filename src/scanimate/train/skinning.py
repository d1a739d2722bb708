"""Stages 1 and 2: learning the forward and inverse skinning fields
(docs/method.md#skinning-schedule).

Stage 1 ("pretrain") fits both nets to the body model's weights and the nearest-body prior.
Stage 2 ("joint") adds the cycle-consistency terms and smoothness, with lambda_C'' boosted in
its second half. Each iteration takes a batch of frames, all (or a subset of) body vertices and
``scan_points`` points sampled uniformly on each scan, resampled every iteration.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from scanimate.body import lbs
from scanimate.config import SkinningConfig, SkinningStageConfig
from scanimate.mesh.sampling import barycentric_points, sample_faces_torch
from scanimate.models.posed_scan import PosedScan
from scanimate.models.skinning import SkinningModel
from scanimate.nets.mlp import matmul_precision
from scanimate.train import distributed as D
from scanimate.train import skinning_losses as L
from scanimate.train.loop import (
    adam_with_decays,
    iteration_share,
    optimizer_step,
    seeded_generator,
    staged,
)

log = logging.getLogger(__name__)


@dataclass
class Batch:
    """Tensors of one training iteration (B frames)."""

    index: Tensor  # (B,)
    pose: Tensor  # (B, 72)
    box: Tensor  # (B, 2, 3)
    transforms: Tensor  # (B, 24, 4, 4)
    points: Tensor  # (B, N, 3) scan samples, posed space
    nearest_weights: Tensor  # (B, N, 24) body prior at the points (E_S's target, g^s's prior)
    body_idx: Tensor  # (Vb,) body vertices used
    body_posed: Tensor  # (B, Vb, 3)
    corners: Tensor  # (B, T, 3, 3)
    corner_weights: Tensor | None  # (B, T, 3, 24) their body prior (g^s's prior)
    keep: Tensor  # (B, T) smoothness mask


@dataclass
class Draws:
    """The random part of one iteration's samples, drawn on the CPU from the seeded generators
    (so that every device draws the same points): per frame, the sampled faces (N,) and
    barycentric weights (N, 3) of the scan points and the smoothness triangles (T,); the body
    vertices used (Vb,)."""

    faces: list[Tensor]
    bary: list[Tensor]
    triangles: list[Tensor]
    body_idx: Tensor

    def to(self, device: torch.device) -> Draws:
        """The draws on ``device``, staged through pinned memory when it is a GPU."""
        return Draws([staged(t, device) for t in self.faces],
                     [staged(t, device) for t in self.bary],
                     [staged(t, device) for t in self.triangles], staged(self.body_idx, device))


def draw_samples(scans: list[PosedScan], num_body: int, cfg: SkinningConfig, seed: int,
                 iteration: int) -> Draws:
    """The random draws of :func:`make_batch` (CPU): each frame's depend only on
    (seed, iteration, frame), so a resumed or multi-process run draws exactly the same."""
    if cfg.body_points and cfg.body_points < num_body:
        perm = torch.randperm(num_body, generator=seeded_generator(seed, iteration))
        body_idx = perm[: cfg.body_points]
    else:
        body_idx = torch.arange(num_body)
    faces, bary, triangles = [], [], []
    for s in scans:
        generator = seeded_generator(seed, iteration, s.index, 1)
        face, b = sample_faces_torch(s.face_areas.cpu(), cfg.scan_points, generator)
        faces.append(face)
        bary.append(b)
        triangles.append(torch.randint(0, s.faces.shape[0], (cfg.smooth_triangles,),
                                       generator=generator))
    return Draws(faces, bary, triangles, body_idx)


def make_batch(scans: list[PosedScan], model: SkinningModel, cfg: SkinningConfig,
               seed: int, iteration: int, on_device: list[PosedScan] | None = None) -> Batch:
    """Samples of one iteration, on the model's device.

    The draws (:func:`draw_samples`) are made on the CPU from ``scans``; the points, their
    nearest body weights (a device-side search on a GPU) and the triangles are gathered from
    ``on_device``, the same scans on the model's device (:meth:`PosedScan.to`, made once by
    the caller; default: ``scans`` moved here). The points' body weights are
    :meth:`SkinningModel.body_prior`'s; the corners' are their scan vertices' nearest body
    vertex's (computed once per scan), or ``body_prior``'s with any other ``prior_field``."""
    device = model.canonical_body.device
    weights = model.body_weights
    if on_device is None:
        on_device = [s.to(device) for s in scans]
    draws = draw_samples(scans, weights.shape[0], cfg, seed, iteration).to(device)
    diffused = model.prior_field != "nearest"  # "diffused", "pelvis", "legs": a field of its own
    pts, near, corners, corner_w, keep = [], [], [], [], []
    for s, face, bary, tri in zip(on_device, draws.faces, draws.bary, draws.triangles,
                                  strict=True):
        p = barycentric_points(s.vertices, s.faces, face, bary)
        pts.append(p)
        near.append(model.body_prior(s, p))
        corners.append(s.vertices[s.faces[tri]])
        if model.inverse_net.uses_prior and diffused:
            corner_w.append(model.body_prior(s, corners[-1].reshape(-1, 3))
                            .reshape(*corners[-1].shape[:2], -1))
        elif model.inverse_net.uses_prior:
            corner_w.append(weights[s.vertex_nearest_body()[s.faces[tri]]])
        keep.append(~s.concave_faces[tri] if cfg.concave_exclusion else
                    torch.ones(cfg.smooth_triangles, dtype=torch.bool, device=device))
    body_idx = draws.body_idx
    return Batch(
        index=torch.tensor([s.index for s in scans], device=device),
        pose=torch.stack([s.pose for s in on_device]),
        box=torch.stack([s.box for s in on_device]),
        transforms=torch.stack([s.transforms for s in on_device]),
        points=torch.stack(pts), nearest_weights=torch.stack(near), body_idx=body_idx,
        body_posed=torch.stack([s.body_vertices[body_idx] for s in on_device]),
        corners=torch.stack(corners),
        corner_weights=torch.stack(corner_w) if corner_w else None,
        keep=torch.stack(keep),
    )


def loss_terms(model: SkinningModel, batch: Batch, stage: str, cfg: SkinningConfig
               ) -> dict[str, Tensor]:
    """The loss terms of ``stage`` ("pretrain" or "joint") for one batch: E_B, E_S, E_Sp and
    the latent term always; the cycle terms (E_C', E_C'' and the sparsity of g^c(x_c)) when
    the stage weights either of them and ``cfg.cycle`` is on; E_Sm when the stage weights it."""
    code = model.codes(batch.index, batch.pose)
    target = model.body_weights[batch.body_idx]
    w_s = model.inverse_net(batch.points, batch.box, code, batch.nearest_weights)
    w_body_s = model.inverse_net(batch.body_posed, batch.box, code,
                                 target[None].expand(batch.body_posed.shape[0], -1, -1))
    canon_body = model.canonical_body[batch.body_idx][None]
    w_body_c = model.forward_net(canon_body)
    terms = {
        "body": L.body_loss(w_body_s, target) + L.body_loss(w_body_c, target),
        "scan_prior": L.scan_prior_loss(w_s, batch.nearest_weights),
        "sparsity": L.sparsity_loss(w_s, cfg.sparsity_power),
        "latent": L.latent_loss(code),
    }
    weights: SkinningStageConfig = getattr(cfg, stage)
    if cfg.cycle and (weights.weight_cycle > 0 or weights.position_cycle > 0):
        x_c = lbs.inverse_lbs(batch.points, w_s, batch.transforms)
        if cfg.cycle_trains_forward:
            w_c = model.forward_net(x_c)
        else:
            held = {n: p.detach() for n, p in model.forward_net.named_parameters()}
            w_c = torch.func.functional_call(model.forward_net, held, (x_c,))
        reposed = lbs.lbs(x_c, w_c, batch.transforms)
        terms["weight_cycle"] = L.weight_cycle_loss(w_c, w_s)
        terms["position_cycle"] = L.position_cycle_loss(reposed, batch.points)
        terms["sparsity"] = terms["sparsity"] + L.sparsity_loss(w_c, cfg.sparsity_power)
    if weights.smoothness > 0:
        b, t = batch.corners.shape[:2]
        prior = None if batch.corner_weights is None else batch.corner_weights.reshape(b, t * 3, -1)
        w_corners = model.inverse_net(batch.corners.reshape(b, t * 3, 3), batch.box, code, prior)
        terms["smoothness"] = L.smoothness_loss(w_corners.reshape(b, t, 3, -1), batch.keep)
    return terms


def share_smoothness(terms: dict[str, Tensor], keep: Tensor, weight: float,
                     kept_total: Tensor) -> dict[str, Tensor]:
    """``terms`` of one rank's share of a batch, ready to be weighted by the share's
    ``weight`` (n_rank / n_batch) and summed across ranks.

    Every term is a mean over the share's frames (equal numbers of points, triangles or codes
    per frame) except E_Sm with concave exclusion: a mean over the kept triangles, whose
    number differs from frame to frame. Its share of the batch's E_Sm is
    (kept here / ``kept_total`` kept in the whole batch) times it, so it is rescaled here by
    that fraction over ``weight``; the other terms are returned as they are.
    """
    if "smoothness" not in terms:
        return terms
    kept = keep.sum().to(kept_total.device, kept_total.dtype)
    factor = kept / (kept_total.clamp_min(1.0) * weight)
    return {**terms, "smoothness": terms["smoothness"] * factor.to(terms["smoothness"].device)}


def stage_iterations(num_scans: int, stage: SkinningStageConfig, batch_frames: int) -> int:
    return max(1, stage.epochs * math.ceil(num_scans / batch_frames))


def train_stage(
    model: SkinningModel,
    scans: list[PosedScan],
    stage_name: str,
    cfg: SkinningConfig,
    seed: int = 0,
    start_iteration: int = 0,
    optimizer_state: dict | None = None,
    on_step: Callable[[int, int, dict[str, float]], None] | None = None,
    checkpoint: Callable[[int, dict], None] | None = None,
    checkpoint_every: int = 0,
    precision: torch.dtype | None = None,
    read_every: int = 1,
) -> dict[str, float]:
    """Run one stage; returns the last iteration's loss terms (floats).

    ``on_step(iteration, total, losses)`` is called after each step (progress bar, logs);
    ``checkpoint(iteration, state)`` every ``checkpoint_every`` steps with the optimiser state;
    ``precision``: the nets' matrix products (:func:`scanimate.nets.mlp.matmul_precision`);
    the losses are read back every ``read_every`` steps (:func:`optimizer_step`).
    """
    stage: SkinningStageConfig = getattr(cfg, stage_name)
    total = stage_iterations(len(scans), stage, cfg.batch_frames)
    opt, sched = adam_with_decays(model.parameters(), stage.lr, total, stage.lr_milestones,
                                  stage.lr_gamma, optimizer_state)
    device = model.canonical_body.device
    on_device = [s.to(device) for s in scans]  # the scans themselves on the CPU
    # E_Sm with concave exclusion is a mean over the batch's kept triangles: with several
    # ranks, each needs the batch's count of them (see share_smoothness)
    count_kept = D.world()[1] > 1 and cfg.concave_exclusion and stage.smoothness > 0
    last: dict[str, float] = {}
    model.train()
    for it in range(start_iteration, total):
        share = iteration_share(seed, it, len(scans), cfg.batch_frames)
        with torch.profiler.record_function("make_batch"):
            batch = None if share.empty else make_batch(
                [scans[r] for r in share.rows], model, cfg, seed, it,
                [on_device[r] for r in share.rows])
        kept_total = None
        if count_kept:  # a collective: an empty share joins with 0
            kept = (torch.zeros((), dtype=torch.float64) if batch is None else
                    batch.keep.sum().to(torch.float64))
            kept_total = D.sum_across(kept)
        loss = logged = None
        if batch is not None:
            with torch.profiler.record_function("loss_terms"), matmul_precision(precision):
                terms = loss_terms(model, batch, stage_name, cfg)
            if kept_total is not None:
                terms = share_smoothness(terms, batch.keep, share.weight, kept_total)
            loss = L.total_loss(terms, stage.loss_weights(it / total))
            logged = {**terms, "total": loss}
        values = optimizer_step(loss, logged, model, opt, sched, it, total, on_step, checkpoint,
                                checkpoint_every, cfg.clip_norm, share=share,
                                read_every=read_every)
        last = values or last
    return last
