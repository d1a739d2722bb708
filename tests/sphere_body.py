"""A sphere as a stand-in body for the geometry model's tests (models and train)."""

import torch


class UniformWeights(torch.nn.Module):
    """A stand-in g^c: the same weights everywhere."""

    def forward(self, x):
        return torch.full((*x.shape[:-1], 24), 1.0 / 24)


def sphere_body(radius: float = 0.3):
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    return torch.as_tensor(s.vertices, dtype=torch.float32), torch.as_tensor(s.faces)


def canonical_box(v):
    """The canonical box a run would give a body with vertices ``v``."""
    from scanimate.config import CanonicalConfig
    from scanimate.models.canonical import CanonicalSpace

    return torch.as_tensor(CanonicalSpace.for_body(v.numpy(), CanonicalConfig()).box)


def small_geometry_config(prior: str):
    from scanimate.config import GeometryConfig
    from scanimate.nets.sdf import SDFNetConfig

    return GeometryConfig(net=SDFNetConfig(widths=(64, 64, 64), skip_layer=2, skip_reduce=False,
                                           num_freqs=2, init_radius=0.5),
                          prior=prior, lr=0.003, lr_milestones=())
