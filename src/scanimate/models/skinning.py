"""The skinning model of a run: the forward net g^c, the inverse net g^s with its per-scan
latent codes, and the canonical body they are anchored to (docs/method.md#skinning-nets)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from scanimate.config import SkinningNetConfig
from scanimate.nets.mlp import POINT_CHUNK
from scanimate.nets.skinning import ForwardSkinningNet, InverseSkinningNet


class SkinningModel(nn.Module):
    """The two skinning nets of one subject plus the canonical body they are anchored to.

    Args:
        canonical_body: (V, 3) body vertices in the canonical pose (metres).
        body_weights: (V, 24) body-model skinning weights.
        num_scans: rows of the latent table.
        cfg: net sizes.
        canonical_box: (2, 3) the run's canonical box (metres), g^c's domain
            (:class:`~scanimate.models.canonical.CanonicalSpace`).
    """

    def __init__(self, canonical_body: Tensor, body_weights: Tensor, num_scans: int,
                 cfg: SkinningNetConfig, canonical_box: Tensor):
        super().__init__()
        self.register_buffer("canonical_body", canonical_body.float())
        self.register_buffer("body_weights", body_weights.float())
        self.forward_net = ForwardSkinningNet(canonical_box, cfg, canonical_body, body_weights)
        self.inverse_net = InverseSkinningNet(num_scans, cfg)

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
        """The weights g^s corrects at (1, N, 3) posed points of ``scan`` (its nearest posed
        body vertex's), or None when g^s has no prior."""
        if not self.inverse_net.uses_prior:
            return None
        return scan.nearest_body_weights(self.body_weights, x[0])[None]

    def forward_weights(self, x: Tensor, chunk: int = POINT_CHUNK) -> Tensor:
        """g^c at (B, N, 3) canonical points, evaluated in chunks."""
        return torch.cat([self.forward_net(x[:, s:s + chunk]) for s in
                          range(0, x.shape[1], chunk)], dim=1)
