"""One SMPL-like body model interface shared by the open ``anny24`` body and SMPL.

A :class:`BodyModel` holds plain arrays (template, shape directions, optional pose correctives,
joint regressor, skinning weights, faces) and evaluates them with the pure functions of
:mod:`scanimate.body.lbs`. Both implementations use 24 joints in SMPL order (see
:mod:`scanimate.body.skeleton`), metres, y up, facing +z, T-pose at rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from scanimate.body import lbs
from scanimate.body.skeleton import NUM_JOINTS, PARENTS, vitruvian_pose


@dataclass
class BodyOutput:
    """Result of posing a body.

    Attributes:
        vertices: (B, V, 3) posed vertices (global rotation and translation applied).
        joints: (B, J, 3) posed joint positions (same space as ``vertices``).
        transforms: (B, J, 4, 4) skinning transforms rest -> posed space, without ``transl``.
        v_shaped: (B, V, 3) rest-pose vertices of this shape.
        rest_joints: (B, J, 3) rest-pose joints of this shape.
    """

    vertices: Tensor
    joints: Tensor
    transforms: Tensor
    v_shaped: Tensor
    rest_joints: Tensor


@dataclass
class BodyModel:
    """An SMPL-like body: v(beta, theta) = LBS(v_template + S beta + P(theta); J(beta), W).

    Attributes:
        name: "anny24", "anny24-small" or "smpl".
        v_template: (V, 3) float32 rest vertices, metres.
        faces: (F, 3) int64 triangle indices.
        shapedirs: (V, 3, K) linear shape directions (K may be 0).
        J_regressor: (J, V) joints as a linear function of the vertices.
        weights: (V, J) skinning weights, rows sum to 1.
        posedirs: (V, 3, 9*(J-1)) pose corrective directions, or None (anny24 has none).
        parents: (J,) parent per joint, -1 for the root.
        betas_std: (K,) standard deviation of each shape coefficient over the build's samples
            (ones when unknown), used to draw plausible random shapes.
        info: free-form provenance (source, licence, build settings).
    """

    name: str
    v_template: np.ndarray
    faces: np.ndarray
    shapedirs: np.ndarray
    J_regressor: np.ndarray
    weights: np.ndarray
    posedirs: np.ndarray | None = None
    parents: np.ndarray = field(default_factory=lambda: PARENTS.copy())
    betas_std: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        v = self.v_template.shape[0]
        if self.v_template.shape != (v, 3):
            raise ValueError(f"v_template must be (V, 3), got {self.v_template.shape}")
        if self.weights.shape != (v, NUM_JOINTS):
            raise ValueError(f"weights must be ({v}, {NUM_JOINTS}), got {self.weights.shape}")
        if self.J_regressor.shape != (NUM_JOINTS, v):
            raise ValueError(f"J_regressor must be (24, {v}), got {self.J_regressor.shape}")
        if self.shapedirs.ndim != 3 or self.shapedirs.shape[:2] != (v, 3):
            raise ValueError(f"shapedirs must be ({v}, 3, K), got {self.shapedirs.shape}")
        if self.betas_std is None:
            self.betas_std = np.ones(self.shapedirs.shape[2])
        self.faces = np.asarray(self.faces, dtype=np.int64)
        self._cache: dict[str, Tensor] = {}

    # ------------------------------------------------------------------ sizes
    @property
    def num_vertices(self) -> int:
        return int(self.v_template.shape[0])

    @property
    def num_betas(self) -> int:
        return int(self.shapedirs.shape[2])

    @property
    def has_pose_correctives(self) -> bool:
        return self.posedirs is not None

    def joint_shapedirs(self) -> np.ndarray:
        """(J, 3, K) float64: the rest joints' change per unit of each beta, metres (the rest
        joints are linear in the betas: J(beta) = J_regressor (v_template + shapedirs beta))."""
        return np.einsum("jv,vck->jck", np.asarray(self.J_regressor, dtype=np.float64),
                         np.asarray(self.shapedirs, dtype=np.float64))

    # ---------------------------------------------------------------- tensors
    def tensor(self, key: str, dtype: torch.dtype = torch.float32) -> Tensor:
        """The named array as a (cached) CPU tensor of ``dtype``."""
        cache_key = f"{key}:{dtype}"
        if cache_key not in self._cache:
            self._cache[cache_key] = torch.as_tensor(np.asarray(getattr(self, key)), dtype=dtype)
        return self._cache[cache_key]

    def _betas(self, betas: Tensor | np.ndarray | None, batch: int, ref: Tensor) -> Tensor:
        if betas is None:
            return torch.zeros(batch, self.num_betas, dtype=ref.dtype, device=ref.device)
        betas = torch.as_tensor(betas, dtype=ref.dtype, device=ref.device)
        if betas.dim() == 1:
            betas = betas[None]
        if betas.shape[1] > self.num_betas:
            raise ValueError(f"{self.name} has {self.num_betas} shape coefficients, "
                             f"got {betas.shape[1]}")
        if betas.shape[1] < self.num_betas:
            pad = torch.zeros(betas.shape[0], self.num_betas - betas.shape[1]).to(betas)
            betas = torch.cat([betas, pad], dim=1)
        return betas.expand(batch, -1)

    def shape(
        self, betas: Tensor | np.ndarray | None = None, dtype: torch.dtype = torch.float32
    ) -> tuple[Tensor, Tensor]:
        """Rest-pose vertices and joints of a shape.

        Args:
            betas: (B, K') or (K',) with K' <= K (missing ones are 0), or None for the template.

        Returns:
            v_shaped: (B, V, 3) and rest_joints: (B, J, 3).
        """
        ref = torch.zeros((), dtype=dtype)
        b = 1 if betas is None else (1 if np.ndim(betas) == 1 else len(betas))
        betas_t = self._betas(betas, b, ref)
        v_shaped = self.tensor("v_template", dtype) + torch.einsum(
            "bk,vck->bvc", betas_t, self.tensor("shapedirs", dtype)
        )
        joints = torch.einsum("jv,bvc->bjc", self.tensor("J_regressor", dtype), v_shaped)
        return v_shaped, joints

    def pose_offsets(self, pose: Tensor) -> Tensor:
        """Pose-corrective offsets (B, V, 3) for a (B, 72) pose; zeros without posedirs."""
        batch = pose.shape[0]
        if self.posedirs is None:
            return torch.zeros(batch, self.num_vertices, 3, dtype=pose.dtype)
        rot = lbs.pose_to_matrices(pose)[:, 1:]
        eye = torch.eye(3, dtype=pose.dtype)
        feature = (rot - eye).reshape(batch, -1)
        return torch.einsum("bp,vcp->bvc", feature, self.tensor("posedirs", pose.dtype))

    def forward(
        self,
        pose: Tensor | np.ndarray,
        betas: Tensor | np.ndarray | None = None,
        transl: Tensor | np.ndarray | None = None,
    ) -> BodyOutput:
        """Pose the body.

        Args:
            pose: (B, 72) or (72,) axis-angle, radians, SMPL joint order.
            betas: (B, K') / (K',) shape coefficients or None.
            transl: (B, 3) / (3,) translation added last, or None.

        Returns:
            :class:`BodyOutput`.
        """
        pose = torch.as_tensor(pose, dtype=torch.float32) if not torch.is_tensor(pose) else pose
        if pose.dim() == 1:
            pose = pose[None]
        if pose.shape[-1] != 3 * NUM_JOINTS:
            raise ValueError(f"pose must have {3 * NUM_JOINTS} values, got {pose.shape[-1]}")
        batch = pose.shape[0]
        v_shaped, rest_joints = self.shape(
            betas if betas is None or np.ndim(betas) == 1 else betas, dtype=pose.dtype
        )
        v_shaped = v_shaped.expand(batch, -1, -1)
        rest_joints = rest_joints.expand(batch, -1, -1)
        transforms, joints = lbs.pose_transforms(pose, rest_joints, self.parents)
        v_posed = v_shaped + self.pose_offsets(pose)
        vertices = lbs.lbs(v_posed, self.tensor("weights", pose.dtype), transforms)
        if transl is not None:
            t = torch.as_tensor(transl, dtype=pose.dtype).reshape(-1, 3)
            vertices = vertices + t[:, None]
            joints = joints + t[:, None]
        return BodyOutput(vertices, joints, transforms, v_shaped, rest_joints)

    __call__ = forward

    def canonical(
        self, betas: Tensor | np.ndarray | None = None, canonical_pose: np.ndarray | None = None
    ) -> BodyOutput:
        """The body in the canonical pose (default: Vitruvian), pose correctives included."""
        pose = vitruvian_pose() if canonical_pose is None else canonical_pose
        return self.forward(torch.as_tensor(pose, dtype=torch.float32)[None], betas)

    def to_trimesh(self, vertices: Tensor | np.ndarray | None = None):
        """A ``trimesh.Trimesh`` of the given (V, 3) vertices (default: template)."""
        import trimesh

        verts = self.v_template if vertices is None else np.asarray(vertices)
        return trimesh.Trimesh(verts, self.faces, process=False)

    def to_smpl_dict(self) -> dict[str, np.ndarray]:
        """Arrays under SMPL's own key names (the layout ``smplx`` reads from a model file)."""
        num_pose = 9 * (NUM_JOINTS - 1)
        posedirs = self.posedirs
        if posedirs is None:
            posedirs = np.zeros((self.num_vertices, 3, num_pose))
        kintree = np.stack([self.parents, np.arange(NUM_JOINTS)]).astype(np.int64)
        kintree[0, 0] = 4294967295  # SMPL's files store the root's parent as uint32 -1
        return {
            "v_template": self.v_template.astype(np.float64),
            "shapedirs": self.shapedirs.astype(np.float64),
            "posedirs": posedirs.astype(np.float64),
            "J_regressor": np.asarray(self.J_regressor, dtype=np.float64),
            "weights": self.weights.astype(np.float64),
            "kintree_table": kintree,
            "f": self.faces.astype(np.int64),
        }
