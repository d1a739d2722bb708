"""The geometry model of a run: the pose-conditioned implicit surface f(x, p(x)) in canonical
space with its normalisation and pose encoding (docs/method.md#geometry).

Units: f works in normalised coordinates x_n = (x - centre) / scale with one isotropic
``scale`` (so distances stay distances): f in metres = scale * f_n. Negative inside.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch
from torch import Tensor, nn

from scanimate.config import GeometryConfig
from scanimate.mesh.distance import MeshDistance
from scanimate.mesh.distance_torch import TorchMeshDistance
from scanimate.nets.motion_encoding import MotionEncoding, motion_features
from scanimate.nets.pose_encoding import GlobalPoseEncoding, LocalPoseEncoding, ancestor_map
from scanimate.nets.sdf import SDFNet


class GeometryModel(nn.Module):
    """f(x, p(x)) with its normalisation box and pose encoding; g^c is passed in, frozen.

    Args:
        canonical_box: (2, 3) the run's canonical box (metres): f's normalisation and domain.
        cfg: settings.
        canonical_body: (V, 3) canonical body vertices and body_faces: (F, 3) its triangles;
            needed when ``cfg.prior == "body"``.
    """

    def __init__(self, canonical_box: Tensor, cfg: GeometryConfig,
                 canonical_body: Tensor | None = None,
                 body_faces: Tensor | np.ndarray | None = None):
        super().__init__()
        self.cfg = cfg
        if cfg.prior not in ("none", "body"):
            raise ValueError(f"geometry.prior must be 'none' or 'body', got {cfg.prior!r}")
        self.body_distance = None
        self._device_distance: TorchMeshDistance | None = None
        net_cfg = cfg.net
        if cfg.prior == "body":
            if body_faces is None or canonical_body is None:
                raise ValueError("geometry.prior 'body' needs the canonical body and its faces")
            # rebuilt from the body at construction, not saved in the state dict
            self.body_distance = MeshDistance(canonical_body, body_faces)
            net_cfg = replace(cfg.net, zero_output=True)
        lo, hi = canonical_box[0].float(), canonical_box[1].float()
        self.register_buffer("box", torch.stack([lo, hi]).float())
        self.register_buffer("centre", (0.5 * (lo + hi)).float())
        self.register_buffer("scale", (0.5 * (hi - lo)).max().float())
        if cfg.pose_encoding == "local":
            # a run's saved map (the state dict's pose_encoding.pose_map) replaces this one
            self.pose_encoding = LocalPoseEncoding(
                ancestor_map(levels=cfg.pose_map_levels, sees=cfg.pose_map_sees))
        elif cfg.pose_encoding == "global":
            self.pose_encoding = GlobalPoseEncoding()
        else:
            raise ValueError(f"pose_encoding must be 'local' or 'global', "
                             f"got {cfg.pose_encoding!r}")
        lags = tuple(float(lag) for lag in cfg.motion_lags)
        if any(not lag > 0 for lag in lags):
            raise ValueError(f"geometry.motion_lags must be positive seconds, got {lags}")
        self.motion_lags = lags
        self.motion_encoding = MotionEncoding(len(lags)) if lags else None
        if self.motion_encoding is not None:
            net_cfg = replace(net_cfg, cond_dim=net_cfg.cond_dim + self.motion_encoding.out_dim)
        self.sdf_net = SDFNet(net_cfg)

    def normalize(self, x: Tensor) -> Tensor:
        return (x - self.centre) / self.scale

    def normalized_sdf(self, x_n: Tensor, cond: Tensor) -> tuple[Tensor, Tensor]:
        """f in normalised units at (B, N, 3) normalised points: (B, N, 1), and the (B, N, H)
        feature; the body's distance is added when the model has the body prior."""
        f, h = self.sdf_net(x_n, cond)
        if self.body_distance is not None:
            distance = self.body_distance_on(x_n.device)
            f = f + distance(self.centre + self.scale * x_n)[..., None] / self.scale
        return f, h

    def body_distance_on(self, device: torch.device) -> MeshDistance | TorchMeshDistance:
        """The body prior's signed distance for queries on ``device``: libigl's search on the
        host for CPU tensors, :class:`TorchMeshDistance` (made at first use) on any other
        device, so that a step on a GPU needs no round trip through the host."""
        if self.body_distance is None:
            raise ValueError("this geometry model has no body prior")
        if device.type == "cpu":
            return self.body_distance
        if self._device_distance is None or self._device_distance.device != device:
            self._device_distance = TorchMeshDistance(self.body_distance.vertices,
                                                      self.body_distance.faces, device=device)
        return self._device_distance

    def normalized_gradient(self, x_n: Tensor, cond: Tensor, create_graph: bool = True
                            ) -> tuple[Tensor, Tensor]:
        """f (B, N, 1) and df/dx_n (B, N, 3) in normalised units, ``cond`` held fixed.

        The net's gradient is its explicit reverse pass (:meth:`SDFNet.value_and_gradient`),
        differentiable in the weights (the eikonal and normal terms); the body prior adds its
        distance and that distance's gradient, the unit direction from the closest body point
        (constant in the weights). Without ``create_graph`` both come back detached."""
        f, _, grad = self.sdf_net.value_and_gradient(x_n.detach(), cond)
        if self.body_distance is not None:
            d, direction = self.body_distance_on(x_n.device).value_and_direction(
                self.centre + self.scale * x_n.detach())
            f = f + d[..., None] / self.scale
            grad = grad + direction
        return (f, grad) if create_graph else (f.detach(), grad.detach())

    def encode(self, weights: Tensor, features: Tensor, motion: Tensor | None = None) -> Tensor:
        """f's conditioning (B, N, C) from the points' (B, N, J) g^c weights, the (B, 23, 4)
        pose features and, when the model sees the recent motion, its (B, L, 99) motion
        features (:func:`scanimate.nets.motion_encoding.motion_features`; None: a body that
        held still). C is 92 for the pose alone, 92 + 99 L with the motion."""
        if self.motion_encoding is None:
            if motion is not None:
                raise ValueError("this geometry model does not see the motion "
                                 "(geometry.motion_lags is empty)")
            return self.pose_encoding(weights, features)
        if motion is None:
            motion = self.motion_encoding.still(features.shape[0], features.device)
        if isinstance(self.pose_encoding, LocalPoseEncoding):  # one mask for pose and motion
            mask = self.pose_encoding.joint_mask(weights)
            cond = self.pose_encoding.masked(mask, features)
        else:
            mask, cond = None, self.pose_encoding(weights, features)
        return torch.cat([cond, self.motion_encoding(motion, weights.shape[1], mask)], dim=-1)

    def condition(self, x: Tensor, features: Tensor, forward_net: nn.Module,
                  motion: Tensor | None = None) -> Tensor:
        """(B, N, C) conditioning of canonical points (B, N, 3) for (B, 23, 4) features and
        the optional (B, L, 99) motion (:meth:`encode`)."""
        with torch.no_grad():
            w = forward_net(x)
        return self.encode(w, features, motion)

    def sdf(self, x: Tensor, features: Tensor, forward_net: nn.Module,
            motion: Tensor | None = None) -> Tensor:
        """Signed distance in metres at (B, N, 3) canonical points -> (B, N), differentiable
        in ``x`` (the pose encoding's weights held fixed)."""
        cond = self.condition(x, features, forward_net, motion)
        return self.normalized_sdf(self.normalize(x), cond)[0][..., 0] * self.scale

    def pose_independent_terms(self, x: Tensor, forward_net: nn.Module
                               ) -> tuple[Tensor, Tensor | None]:
        """What f needs at (B, N, 3) canonical points that no pose changes: g^c's skinning
        weights (B, N, J), which the pose encoding masks with, and the body's signed distance
        (B, N) in metres (None without the body prior). A caller that evaluates many poses at
        the same points (animation) computes them once and passes them to
        :meth:`sdf_from_terms`. Not differentiable."""
        with torch.no_grad():
            w = forward_net(x)
            d = None if self.body_distance is None else self.body_distance_on(x.device)(x)
        return w, d

    def sdf_from_terms(self, x: Tensor, features: Tensor, weights: Tensor,
                       body_distance: Tensor | None, motion: Tensor | None = None) -> Tensor:
        """Signed distance in metres -> (B, N) at (B, N, 3) canonical points for (B, 23, 4)
        pose features (and the optional (B, L, 99) motion), given the points'
        :meth:`pose_independent_terms` (the same value as :meth:`sdf`)."""
        return self.sdf_from_condition(x, self.encode(weights, features, motion), body_distance)

    def sdf_from_condition(self, x: Tensor, cond: Tensor, body_distance: Tensor | None
                           ) -> Tensor:
        """Signed distance in metres -> (B, N) at (B, N, 3) canonical points given their
        (B, N, C) conditioning (:meth:`encode`) and (B, N) body distance (None without the
        body prior): the net's part, which points of different poses can share one call
        for."""
        if (body_distance is None) != (self.body_distance is None):
            raise ValueError("body_distance must be given exactly when the model has the body "
                             "prior")
        f, _ = self.sdf_net(self.normalize(x), cond)
        f = f[..., 0] * self.scale
        return f if body_distance is None else f + body_distance


def sequence_motions(poses: np.ndarray, trans: np.ndarray, times: np.ndarray,
                     lags: tuple[float, ...]) -> Tensor:
    """The recent-motion features of every frame of one sequence.

    Args:
        poses: (T, 72) axis-angle, radians; trans: (T, 3) metres; times: (T,) seconds,
            increasing.
        lags: L lags, seconds.

    Returns:
        (T, L, 99) float32 (:func:`scanimate.nets.motion_encoding.motion_features`).
    """
    from scanimate.data.motion_history import past_poses

    past_p, past_t = past_poses(poses, trans, times, lags)
    return motion_features(torch.as_tensor(np.asarray(poses), dtype=torch.float32),
                           torch.as_tensor(np.asarray(trans), dtype=torch.float32),
                           torch.as_tensor(past_p, dtype=torch.float32),
                           torch.as_tensor(past_t, dtype=torch.float32))


def subject_motions(root, lags: tuple[float, ...], metres_per_unit: float = 1.0,
                    break_speed: float = float("inf")) -> dict[str, Tensor]:
    """frame id -> (L, 99) float32 recent-motion features of every frame of the subject
    folder ``root`` (every split), from its body fits
    (:func:`scanimate.data.motion_history.subject_history`; ``metres_per_unit``: the fits'
    translation unit; ``break_speed``: rad/s, ``geometry.motion_break_speed``); empty without
    lags."""
    from scanimate.data.motion_history import subject_history

    if not lags:
        return {}
    history = subject_history(root, tuple(lags), metres_per_unit, break_speed)
    ids = list(history)
    if not ids:
        return {}
    stack = [np.stack([history[i][k] for i in ids]) for k in range(4)]
    feats = motion_features(*(torch.as_tensor(a, dtype=torch.float32) for a in stack))
    return {frame: feats[k] for k, frame in enumerate(ids)}


def frame_unit(frame) -> float:
    """Metres per unit of a :class:`~scanimate.data.dataset.Frame`'s files (its fit's
    translation unit)."""
    from scanimate.data.units import UNITS

    return UNITS.get(getattr(frame, "units", "m"), 1.0)
