"""The skinning model of a run: the forward net g^c, the inverse net g^s with its per-scan
latent codes, and the canonical body they are anchored to (docs/method.md#skinning-nets)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from scanimate.body import lbs
from scanimate.body.weight_field import sample_weight_grid
from scanimate.config import SkinningNetConfig
from scanimate.nets.mlp import POINT_CHUNK
from scanimate.nets.skinning import (
    PRIOR_FIELDS,
    ForwardSkinningNet,
    InverseSkinningNet,
    prior_weight_grid,
)


class SkinningModel(nn.Module):
    """The two skinning nets of one subject plus the canonical body they are anchored to.

    Args:
        canonical_body: (V, 3) body vertices in the canonical pose (metres).
        body_weights: (V, 24) body-model skinning weights.
        num_scans: rows of the latent table.
        cfg: net sizes, and the body-weight field of the priors (``cfg.prior_field``).
        canonical_box: (2, 3) the run's canonical box (metres), g^c's domain
            (:class:`~scanimate.models.canonical.CanonicalSpace`).
    """

    def __init__(self, canonical_body: Tensor, body_weights: Tensor, num_scans: int,
                 cfg: SkinningNetConfig, canonical_box: Tensor):
        super().__init__()
        if cfg.prior_field not in PRIOR_FIELDS:
            raise ValueError(f"prior_field must be one of {', '.join(PRIOR_FIELDS)}, got "
                             f"{cfg.prior_field!r}")
        if cfg.prior_posed_steps < 0:
            raise ValueError("prior_posed_steps must be >= 0")
        self.prior_field = cfg.prior_field
        self.prior_margin = float(cfg.prior_diffusion_margin)
        self.prior_posed_steps = int(cfg.prior_posed_steps)
        self.register_buffer("canonical_body", canonical_body.float())
        self.register_buffer("body_weights", body_weights.float())
        self.forward_net = ForwardSkinningNet(canonical_box, cfg, canonical_body, body_weights)
        self.inverse_net = InverseSkinningNet(num_scans, cfg)
        # the canonical field ("diffused", "pelvis") the posed priors read: g^c's own grid
        # when it has one (the same grid, not a copy), else built here; not saved (rebuilt
        # from the body)
        if self.prior_field != "nearest" and self.forward_net.prior_grid is None:
            grid = prior_weight_grid(self.canonical_body, self.body_weights,
                                     self.forward_net.box, cfg)
            self.register_buffer("diffused_grid", grid, persistent=False)
        else:
            self.diffused_grid = None

    def codes(self, index: Tensor, pose: Tensor) -> Tensor:
        """(B,) scan rows and (B, 72) poses -> (B, D) codes (whichever the mode uses)."""
        return self.inverse_net.codes(scan_index=index, pose=pose)

    def inverse_weights(self, x: Tensor, box: Tensor, code: Tensor, prior: Tensor | None = None,
                        chunk: int = POINT_CHUNK) -> Tensor:
        """g^s at (B, N, 3) posed points, evaluated in chunks of points; ``prior`` (B, N, 24)
        as :meth:`InverseSkinningNet.forward` takes it."""
        parts = [self.inverse_net(x[:, s:s + chunk], box, code,
                                  None if prior is None else prior[:, s:s + chunk])
                 for s in range(0, x.shape[1], chunk)]
        return torch.cat(parts, dim=1)

    def scan_prior(self, scan, x: Tensor) -> Tensor | None:
        """The weights g^s corrects at (1, N, 3) posed points of ``scan``
        (:meth:`body_prior`), or None when g^s has no prior."""
        if not self.inverse_net.uses_prior:
            return None
        return self.body_prior(scan, x[0])[None]

    def diffused_weights(self, x_c: Tensor) -> Tensor:
        """(..., 3) canonical points -> (..., 24) body-weight field away from the body
        (``prior_field`` other than "nearest")."""
        grid = self.forward_net.prior_grid if self.diffused_grid is None else self.diffused_grid
        return sample_weight_grid(grid, self.forward_net.box, x_c)

    @torch.no_grad()
    def body_prior(self, scan, points: Tensor) -> Tensor:
        """The body's weights at (M, 3) posed points of ``scan``
        (:class:`~scanimate.models.posed_scan.PosedScan`): E_S's target and g^s's prior.

        "nearest" field: the nearest posed body vertex's weights w_near. "diffused" (and
        "pelvis" and "legs", each with its own canonical field as w_diff): w_near within
        ``prior_diffusion_margin`` m of the posed body; from there to twice the margin
        blended linearly (in the distance) into w_diff, the diffused canonical field carried
        to the point by ``prior_posed_steps`` fixed-point steps w <- w_diff(invLBS(x; w))
        from w_near, so that the canonical point x_c = invLBS(x; w) has w_diff(x_c) = w.

        Returns:
            (M, 24) rows summing to 1, on ``body_weights``' device (no gradient).
        """
        nearest = scan.nearest_body(points).to(self.body_weights.device)
        prior = self.body_weights[nearest]
        if self.prior_field == "nearest" or self.prior_posed_steps == 0:
            return prior
        x = points.to(self.body_weights.device, self.body_weights.dtype)
        body = scan.body_vertices.to(x.device, x.dtype)
        gap = (x - body[nearest]).norm(dim=-1)
        share = ((gap - self.prior_margin) / max(self.prior_margin, 1e-6)).clamp(0.0, 1.0)
        far = share > 0
        if not bool(far.any()):
            return prior
        transforms = scan.transforms.to(x.device, x.dtype)[None]
        x_far, w = x[far][None], prior[far][None]
        for _ in range(self.prior_posed_steps):
            x_c = lbs.inverse_lbs(x_far, w, transforms)
            # a nearly singular blended transform: that point keeps its weights
            finite = torch.isfinite(x_c).all(-1, keepdim=True)
            w = torch.where(finite, self.diffused_weights(torch.nan_to_num(x_c, 0.0, 0.0, 0.0)),
                            w)
        mix = share[far, None]
        prior[far] = (1.0 - mix) * prior[far] + mix * w[0]
        return prior

    def forward_weights(self, x: Tensor, chunk: int = POINT_CHUNK) -> Tensor:
        """g^c at (B, N, 3) canonical points, evaluated in chunks."""
        return torch.cat([self.forward_net(x[:, s:s + chunk]) for s in
                          range(0, x.shape[1], chunk)], dim=1)
