"""Scans in posed space, ready for the skinning nets: tensors and nearest-body priors.

Posed space = world space with the fit's global rotation (about the rest root joint) and
translation removed (docs/method.md#spaces-and-inputs). Bone transforms map the canonical
(Vitruvian) body to the posed body of each frame.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch
from pykdtree.kdtree import KDTree
from torch import Tensor

from scanimate.body import BodyModel, lbs
from scanimate.mesh.boundary import boundary_vertex_mask_torch
from scanimate.mesh.curvature import concave_vertices
from scanimate.mesh.nearest import nearest_vertex
from scanimate.mesh.normals import face_areas_torch, vertex_normals_torch
from scanimate.mesh.topology import unique_edges_torch


@dataclass
class PosedScan:
    """One frame in posed space.

    Attributes:
        id: frame id.
        index: row of the frame in the latent table.
        vertices: (N, 3) float32 scan vertices, posed space.
        faces: (F, 3) int64.
        face_areas: (F,) float32, m^2.
        concave_faces: (F,) bool, a corner in a concave region.
        boundary_vertices: (N,) bool, on a hole's boundary.
        pose: (72,) float32 with the root rotation kept (for the pose ablation / records).
        transl: (3,) float32.
        transforms: (24, 4, 4) float32 canonical -> posed bone transforms (root removed).
        body_vertices: (V, 3) float32 posed body (root removed).
        box: (2, 3) float32 posed body box.
        colors: (N, 3) float32 or None.
    """

    id: str
    index: int
    vertices: Tensor
    faces: Tensor
    face_areas: Tensor
    concave_faces: Tensor
    boundary_vertices: Tensor
    pose: Tensor
    transl: Tensor
    transforms: Tensor
    body_vertices: Tensor
    box: Tensor
    colors: Tensor | None
    _tree: KDTree | None = None
    _vertex_nearest: Tensor | None = None

    def nearest_body(self, points: Tensor) -> Tensor:
        """Index (M,) int64 of the nearest posed body vertex of (M, 3) points, on the points'
        device (a KD-tree built once on the CPU, a brute-force search on a GPU:
        :func:`scanimate.mesh.nearest.nearest_vertex`)."""
        points = torch.as_tensor(points)
        if points.device.type == "cpu" and self._tree is None:
            self._tree = KDTree(self.body_vertices.detach().cpu().numpy().astype(np.float64))
        return nearest_vertex(points, self.body_vertices, self._tree)

    def nearest_body_weights(self, body_weights: Tensor, points: Tensor) -> Tensor:
        """(M, J) rows of ``body_weights`` (V, J) at the nearest posed body vertex of (M, 3)
        points, on ``body_weights``' device: E_S's target, g^s's prior, the baseline. The
        search runs on the points' device."""
        return body_weights[self.nearest_body(points).to(body_weights.device)]

    def vertex_nearest_body(self) -> Tensor:
        """(N,) int64 nearest posed body vertex of each scan vertex (computed once), on the
        scan's device."""
        if self._vertex_nearest is None:
            self._vertex_nearest = self.nearest_body(self.vertices)
        return self._vertex_nearest

    def to(self, device: torch.device | str) -> PosedScan:
        """A copy with every tensor on ``device`` (this scan itself when it is there)."""
        device = torch.device(device)
        if self.vertices.device == device:
            return self
        moved = {f.name: getattr(self, f.name) for f in fields(self)}
        for name, value in moved.items():
            if isinstance(value, Tensor):
                moved[name] = value.to(device)
        moved["_tree"] = None
        return PosedScan(**moved)


def posed_body(
    body: BodyModel, pose: Tensor, betas: Tensor | None, canonical_pose: Tensor
) -> tuple[Tensor, Tensor, Tensor]:
    """Posed body (root rotation removed) and bone transforms relative to the canonical pose.

    Args:
        pose: (B, 72); betas: (K,) or None; canonical_pose: (72,).

    Returns:
        body_vertices (B, V, 3), transforms (B, 24, 4, 4) canonical -> posed, rest_joints (J, 3).
    """
    out = body.forward(lbs.root_removed(pose), betas)
    rest_joints = out.rest_joints[0]
    transforms = lbs.posed_space_transforms(pose, rest_joints, body.parents, canonical_pose)
    return out.vertices, transforms, rest_joints


def prepare_scans(
    frames, body: BodyModel, canonical_pose: np.ndarray, concave_threshold: float = 0.2,
    curvature_scale: float = 20.0, curvature_offset: float = 0.5,
) -> list[PosedScan]:
    """Turn dataset frames (``scanimate.data.dataset.Frame``) into :class:`PosedScan` s, with
    bone transforms relative to the run's (72,) ``canonical_pose``."""
    canon = torch.as_tensor(canonical_pose, dtype=torch.float32)
    scans = []
    for i, frame in enumerate(frames):
        pose = torch.as_tensor(frame.pose, dtype=torch.float32)[None]
        transl = torch.as_tensor(frame.transl, dtype=torch.float32)[None]
        betas = torch.as_tensor(frame.betas, dtype=torch.float32) if len(frame.betas) else None
        body_v, transforms, rest_joints = posed_body(body, pose, betas, canon)
        world = torch.as_tensor(frame.scan.vertices, dtype=torch.float32)[None]
        verts = lbs.remove_global(world, pose[:, :3], rest_joints[None, 0], transl)[0]
        faces = torch.as_tensor(frame.scan.faces, dtype=torch.int64)
        normals = vertex_normals_torch(verts, faces)
        concave_v = concave_vertices(verts, normals, unique_edges_torch(faces),
                                     concave_threshold, curvature_scale, curvature_offset)
        colors = None
        if frame.scan.colors is not None:
            colors = torch.as_tensor(frame.scan.colors, dtype=torch.float32)
        scans.append(PosedScan(
            id=frame.id, index=i, vertices=verts, faces=faces,
            face_areas=face_areas_torch(verts, faces), concave_faces=concave_v[faces].any(dim=1),
            boundary_vertices=boundary_vertex_mask_torch(faces, verts.shape[0]),
            pose=pose[0], transl=transl[0], transforms=transforms[0], body_vertices=body_v[0],
            box=torch.stack([body_v[0].amin(0), body_v[0].amax(0)]), colors=colors,
        ))
    return scans
