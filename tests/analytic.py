"""An analytic avatar: a real :class:`~scanimate.animate.avatar.Avatar` over a run whose nets are
replaced by closed-form modules, so that what it poses is known exactly.

* geometry: the run's own :class:`~scanimate.models.geometry.GeometryModel` (normalisation, pose
  encoding, scale) with its SDF net swapped for a capsule's exact signed distance;
* forward skinning g^c: a constant one-hot field, or the body's own weights (nearest canonical
  body vertex, exact at the vertices);
* no texture.

The capsule lies along the canonical left forearm (left elbow -> left wrist) and is skinned
one-hot to the left elbow, so every pose moves it rigidly with the forearm. The reference of that
motion does not use the avatar's code: it is the rigid transform (Kabsch) that carries the
canonical body's vertices weighted wholly to the elbow onto the same vertices posed by
``BodyModel.forward`` (global rotation and translation included).
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch
import trimesh
from pykdtree.kdtree import KDTree
from torch import nn

from scanimate.body import load_body_model
from scanimate.body.skeleton import JOINT_INDEX
from scanimate.config import load_config
from scanimate.data.meshio import Mesh, write_mesh
from scanimate.models.trained_run import TrainedRun

ELBOW = JOINT_INDEX["left_elbow"]
WRIST = JOINT_INDEX["left_wrist"]
RADIUS = 0.04
"""Capsule radius, metres."""


class OneHotWeights(nn.Module):
    """g^c giving all the weight to one joint, everywhere."""

    def __init__(self, joint: int):
        super().__init__()
        self.joint = joint

    def forward(self, x):
        w = torch.zeros(*x.shape[:-1], 24, dtype=x.dtype, device=x.device)
        w[..., self.joint] = 1.0
        return w


class NearestBodyWeights(nn.Module):
    """g^c = the weights of the nearest canonical body vertex (the body's own at its vertices)."""

    def __init__(self, canonical_vertices: np.ndarray, weights: np.ndarray):
        super().__init__()
        self.tree = KDTree(np.asarray(canonical_vertices, dtype=np.float64))
        self.weights = torch.as_tensor(np.asarray(weights), dtype=torch.float32)

    def forward(self, x):
        flat = x.detach().reshape(-1, 3).double().cpu().numpy()
        _, idx = self.tree.query(flat, k=1)
        return self.weights[torch.as_tensor(idx.astype(np.int64))].reshape(*x.shape[:-1], 24)


def capsule_sdf(x: torch.Tensor, a: torch.Tensor, b: torch.Tensor, radius: float) -> torch.Tensor:
    """Exact signed distance (..., ) of (..., 3) points to the capsule of segment a-b."""
    ab = b - a
    t = ((x - a) @ ab / ab.dot(ab)).clamp(0.0, 1.0)
    return (x - a - t[..., None] * ab).norm(dim=-1) - radius


class CapsuleSDFNet(nn.Module):
    """Stands in for :class:`~scanimate.nets.sdf.SDFNet` inside a GeometryModel: takes the
    normalised point x_n = (x - centre) / scale and returns f_n = sign * d(x) / scale, with d the
    capsule's distance in metres (so the model's ``sdf`` gives d back in metres)."""

    def __init__(self, centre, scale, a, b, radius: float = RADIUS, sign: float = 1.0):
        super().__init__()
        self.centre, self.scale = centre.float(), float(scale)
        self.a, self.b = torch.as_tensor(a).float(), torch.as_tensor(b).float()
        self.radius, self.sign = radius, sign
        self.conds: list[tuple[int, ...]] = []

    def forward(self, x_n, cond=None):
        self.conds.append(tuple(cond.shape))
        x = self.centre + self.scale * x_n
        d = capsule_sdf(x, self.a, self.b, self.radius)
        return (self.sign * d / self.scale)[..., None], x_n


def canonical_forearm(body, canonical_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Canonical (elbow, wrist) joint positions (3,), (3,) of the template shape."""
    joints = body.canonical(None, canonical_pose).joints[0].double().numpy()
    return joints[ELBOW], joints[WRIST]


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R (3, 3) and translation t (3,) minimising |R src + t - dst| (rows are points)."""
    cs, cd = src.mean(0), dst.mean(0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rot, cd - rot @ cs


def elbow_motion(body, pose: np.ndarray, transl: np.ndarray, canonical_pose: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The rigid motion canonical -> world of what is skinned wholly to the left elbow, from
    the body model alone: Kabsch between its elbow-only vertices, canonical and posed."""
    only = body.weights[:, ELBOW] > 0.999
    canon = body.canonical(None, canonical_pose).vertices[0].double().numpy()[only]
    posed = body.forward(torch.as_tensor(pose, dtype=torch.float32)[None], None,
                         torch.as_tensor(transl, dtype=torch.float32)[None]
                         ).vertices[0].double().numpy()[only]
    rot, t = kabsch(canon, posed)
    assert np.abs(canon @ rot.T + t - posed).max() < 1e-5  # they do move rigidly
    return rot, t


def capsule_mesh(a: np.ndarray, b: np.ndarray, radius: float, count: int = 96) -> trimesh.Trimesh:
    """A fine triangle mesh of the capsule of segment a-b (outward winding)."""
    axis = b - a
    mesh = trimesh.creation.capsule(height=float(np.linalg.norm(axis)), radius=radius,
                                    count=[count, count])
    mesh.apply_transform(trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis))
    mesh.apply_translation(0.5 * (a + b))
    return mesh


def random_poses(num: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(num, 72) poses (a bent left elbow, a turned body) and (num, 3) translations."""
    rng = np.random.default_rng(seed)
    poses = np.zeros((num, 72))
    poses[:, 3:] = rng.normal(0.0, 0.2, (num, 69))
    poses[:, :3] = rng.normal(0.0, 0.4, (num, 3))
    poses[:, 3 * ELBOW + 1] = -rng.uniform(0.5, 1.5, num)  # the elbow bends
    return poses, rng.normal(0.0, 0.2, (num, 3))


def write_capsule_subject(root: Path, offsets: dict[str, float], num_frames: int = 3,
                          seed: int = 0) -> Path:
    """A subject whose GT of every frame is the capsule moved by :func:`elbow_motion`.

    ``offsets`` maps a split name to the GT capsule's extra radius (metres) in that split, so
    one split's GT is exactly what the analytic avatar gives and another's lies a known
    distance outside it. The scans are the posed body; the first frame is also the train split.
    """
    body = load_body_model("anny24-small")
    canonical_pose = load_canonical_pose()
    a, b = canonical_forearm(body, canonical_pose)
    poses, transl = random_poses(num_frames, seed)
    (root / "frames").mkdir(parents=True)
    (root / "gt").mkdir()

    def write_frame(fid: str, i: int) -> None:
        out = body.forward(torch.as_tensor(poses[i], dtype=torch.float32)[None], None,
                           torch.as_tensor(transl[i], dtype=torch.float32)[None])
        write_mesh(root / "frames" / f"{fid}.ply",
                   Mesh(out.vertices[0].double().numpy(), body.faces))
        np.savez(root / "frames" / f"{fid}.npz", pose=poses[i], transl=transl[i],
                 betas=np.zeros(10))

    write_frame("seq_0000", 0)
    split: dict[str, list[str]] = {"train": ["seq_0000"]}
    for name, offset in offsets.items():
        split[name] = [f"{name}_{i:04d}" for i in range(num_frames)]
        for i, fid in enumerate(split[name]):
            write_frame(fid, i)
            rot, t = elbow_motion(body, poses[i], transl[i], canonical_pose)
            gt = capsule_mesh(a, b, RADIUS + offset)
            world = np.asarray(gt.vertices) @ rot.T + t
            write_mesh(root / "gt" / f"{fid}.ply", Mesh(world, np.asarray(gt.faces)))
    meta = {"name": "capsule", "body_model": "anny24-small", "betas": [0.0] * 10, "units": "m",
            "fps": 30.0, "split": split}
    (root / "subject.json").write_text(json.dumps(meta))
    return root


def load_canonical_pose() -> np.ndarray:
    from scanimate.models.canonical import canonical_pose

    return canonical_pose(analytic_config().canonical)


def analytic_config(overrides: tuple[str, ...] = ()):
    """A config whose geometry net is small (it is replaced anyway) and has no prior."""
    return load_config("fast", ["device=cpu", "geometry.prior=none",
                                "geometry.net.widths=[8,8,8,8]", "geometry.net.skip_layer=2",
                                "geometry.net.num_freqs=0", *overrides])


class AnalyticRun(TrainedRun):
    """A TrainedRun whose loaders hand out analytic modules instead of reading checkpoints.

    Args:
        subject_dir: the subject (its first train frame gives the body and shape).
        forward_net: the g^c to use (default: one-hot on the left elbow).
        sign: -1 flips the SDF's sign (a broken avatar: the same surface, inside out).
        radius: the capsule radius (metres).
        overrides: config overrides (e.g. ``canonical.hip_degrees=0``).
    """

    def __init__(self, root: Path, subject_dir: Path, forward_net: nn.Module | None = None,
                 sign: float = 1.0, radius: float = RADIUS, overrides: tuple[str, ...] = ()):
        super().__init__(root, analytic_config(overrides), subject_dir)
        self.forward_net = forward_net or OneHotWeights(ELBOW)
        self.sign, self.radius = sign, radius
        self.sdf_net: CapsuleSDFNet | None = None

    def load_skinning(self, subject, space, device="cpu"):
        return SimpleNamespace(forward_net=self.forward_net), {}

    def load_geometry(self, subject, space, device="cpu"):
        model = self.build_geometry(subject, space)
        a, b = canonical_forearm(subject.body, space.pose)
        self.sdf_net = CapsuleSDFNet(model.centre, model.scale, a, b, self.radius, self.sign)
        model.sdf_net = self.sdf_net
        return model.eval()

    def load_texture(self, geometry, device="cpu"):
        return None


def analytic_avatar(root: Path, subject_dir: Path, **kwargs):
    from scanimate.animate.avatar import Avatar

    return Avatar(AnalyticRun(root, subject_dir, **kwargs))
