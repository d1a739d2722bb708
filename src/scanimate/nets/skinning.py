"""Skinning fields: the forward net g^c(x) in canonical space and the inverse net g^s(x, z_i)
in posed space, both predicting softmax weights over the 24 joints (METHOD.md section 2)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from scanimate.body import lbs
from scanimate.nets.encoding import PositionalEncoding, enlarge_box, normalize_to_box
from scanimate.nets.mlp import SkipMLP

NUM_JOINTS = 24


@dataclass
class SkinningNetConfig:
    """Sizes of the two skinning nets (paper defaults)."""

    widths: tuple[int, ...] = (256, 256, 256)
    """Hidden widths; a final layer of 24 outputs is added."""
    skip_layer: int = 1
    """The encoded input is concatenated again into this layer (1 = the 2nd hidden layer)."""
    forward_freqs: int = 6
    """Positional-encoding octaves L of g^c."""
    inverse_freqs: int = 8
    """Positional-encoding octaves L of g^s."""
    latent_dim: int = 64
    """Size of the per-scan latent code z_i."""
    inverse_box_margin: float = 0.2
    """g^s normalises by the posed body's box enlarged by this fraction per side."""
    forward_box_margin: float = 0.2
    """g^c normalises by the canonical body's box enlarged by this fraction per side."""
    inverse_mode: str = "latent"
    """"latent": auto-decoded per-scan codes; "pose": codes regressed from the pose (ablation)."""


class ForwardSkinningNet(nn.Module):
    """g^c: canonical point -> skinning weights.

    Args:
        canonical_box: (2, 3) box of the canonical body (before the margin).
        cfg: sizes.
    """

    def __init__(self, canonical_box: Tensor, cfg: SkinningNetConfig | None = None):
        super().__init__()
        cfg = cfg or SkinningNetConfig()
        self.register_buffer("box", enlarge_box(canonical_box.float(), cfg.forward_box_margin))
        self.encoding = PositionalEncoding(cfg.forward_freqs)
        self.mlp = SkipMLP(self.encoding.out_dim, (*cfg.widths, NUM_JOINTS), cfg.skip_layer)

    def forward(self, x: Tensor) -> Tensor:
        """(B, N, 3) or (N, 3) canonical points -> same leading dims x 24, rows sum to 1."""
        h = self.encoding(normalize_to_box(x, self.box))
        return torch.softmax(self.mlp(h), dim=-1)


def pose_features(pose: Tensor) -> Tensor:
    """(B, 72) axis-angle -> (B, 207) flattened R_j - I of the 23 non-root joints."""
    rot = lbs.pose_to_matrices(pose)[:, 1:]
    return (rot - torch.eye(3, dtype=rot.dtype, device=rot.device)).flatten(1)


class InverseSkinningNet(nn.Module):
    """g^s: posed point + per-scan code -> skinning weights.

    Args:
        num_scans: rows of the latent table (auto-decoding).
        cfg: sizes; ``cfg.inverse_mode == "pose"`` regresses the code from the pose instead.
    """

    def __init__(self, num_scans: int, cfg: SkinningNetConfig | None = None):
        super().__init__()
        cfg = cfg or SkinningNetConfig()
        self.cfg = cfg
        self.encoding = PositionalEncoding(cfg.inverse_freqs)
        if cfg.inverse_mode == "latent":
            self.latents = nn.Embedding(num_scans, cfg.latent_dim)
            nn.init.normal_(self.latents.weight, 0.0, 1.0 / cfg.latent_dim**0.5)
            self.pose_encoder = None
        elif cfg.inverse_mode == "pose":
            self.latents = None
            self.pose_encoder = nn.Linear(9 * (NUM_JOINTS - 1), cfg.latent_dim)
        else:
            raise ValueError(f"inverse_mode must be 'latent' or 'pose', got {cfg.inverse_mode!r}")
        in_dim = self.encoding.out_dim + cfg.latent_dim
        self.mlp = SkipMLP(in_dim, (*cfg.widths, NUM_JOINTS), cfg.skip_layer)

    def codes(self, scan_index: Tensor | None = None, pose: Tensor | None = None) -> Tensor:
        """(B,) scan indices (latent mode) or (B, 72) poses (pose mode) -> (B, latent_dim)."""
        if self.latents is not None:
            if scan_index is None:
                raise ValueError("latent mode needs scan indices")
            return self.latents(scan_index)
        if pose is None:
            raise ValueError("pose mode needs the poses")
        return self.pose_encoder(pose_features(pose))

    def forward(self, x: Tensor, box: Tensor, code: Tensor) -> Tensor:
        """Weights at posed points.

        Args:
            x: (B, N, 3) points in posed space.
            box: (B, 2, 3) posed body boxes (the margin is added here).
            code: (B, latent_dim) from :meth:`codes`.

        Returns:
            (B, N, 24), rows sum to 1.
        """
        box = enlarge_box(box, self.cfg.inverse_box_margin)
        h = self.encoding(normalize_to_box(x, box))
        h = torch.cat([h, code[:, None].expand(-1, x.shape[1], -1)], dim=-1)
        return torch.softmax(self.mlp(h), dim=-1)
