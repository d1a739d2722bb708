import numpy as np
import torch

from scanimate.models.posed_scan import diffused_prior


def _strip(n: int = 41):
    """A 1 m x 0.05 m strip of triangles along x (vertices on a 2 x n grid, 2.5 cm apart)."""
    xs = np.linspace(-0.5, 0.5, n)
    v = np.concatenate([np.stack([xs, np.zeros(n), np.zeros(n)], 1),
                        np.stack([xs, np.full(n, 0.05), np.zeros(n)], 1)])
    f = []
    for i in range(n - 1):
        f += [[i, i + 1, n + i], [i + 1, n + i + 1, n + i]]
    return torch.as_tensor(v, dtype=torch.float32), torch.as_tensor(f, dtype=torch.int64)


def test_diffused_prior_blends_across_the_gap_and_keeps_rows_summing_to_one():
    verts, faces = _strip()
    # two "legs": body vertices under the strip's left and right halves, one joint each
    body = torch.tensor([[-0.3, -0.1, 0.0], [0.3, -0.1, 0.0]])
    w = np.zeros((2, 24))
    w[0, 1], w[1, 2] = 1.0, 1.0
    plain = diffused_prior(verts, faces, body, w, 1e-9)  # a single smoothing step
    smooth = diffused_prior(verts, faces, body, w, 0.2)
    assert torch.allclose(smooth.sum(1), torch.ones(len(verts)), atol=1e-5)
    middle = verts[:, 0].abs() < 0.03
    ends = verts[:, 0].abs() > 0.45
    # hardly diffused, a vertex 5 cm from the middle follows its leg; diffused, the middle
    # blends both legs
    assert (plain[(verts[:, 0].abs() > 0.04) & (verts[:, 0].abs() < 0.06)].max(1).values
            > 0.99).all()
    assert (smooth[middle, 1] > 0.3).all() and (smooth[middle, 2] > 0.3).all()
    assert (smooth[ends].max(1).values > 0.9).all()
