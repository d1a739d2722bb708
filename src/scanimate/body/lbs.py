"""Kinematics and linear blend skinning as small pure tensor functions.

Shape names used throughout: ``B`` batch (frames), ``N`` points, ``V`` body vertices,
``J`` joints (24), ``K`` shape coefficients. Units are metres and radians. Rotations act on
column vectors (x' = R x). A "transform" is a (4, 4) rigid or affine matrix in homogeneous
coordinates.

Spaces:
  * rest space: the body model's rest pose (T-pose), where its vertices and joints are defined;
  * canonical space: the body in a chosen canonical pose (scanimate's default is the
    Vitruvian pose of :func:`scanimate.body.skeleton.vitruvian_pose`);
  * posed space: the body in pose theta with the global rotation and translation removed
    (see :func:`remove_global` / :func:`apply_global`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import roma
import torch
from torch import Tensor


def axis_angle_to_matrix(axis_angle: Tensor) -> Tensor:
    """Rodrigues' formula. (..., 3) axis-angle, radians, right-handed -> (..., 3, 3)."""
    return roma.rotvec_to_rotmat(axis_angle)


def matrix_to_axis_angle(rotation: Tensor) -> Tensor:
    """(..., 3, 3) rotation matrix -> (..., 3) axis-angle with angle in [0, pi]."""
    return roma.rotmat_to_rotvec(rotation)


def make_transform(rotation: Tensor, translation: Tensor) -> Tensor:
    """(..., 3, 3) linear part and (..., 3) translation -> (..., 4, 4) homogeneous transform."""
    top = torch.cat([rotation, translation[..., :, None]], dim=-1)
    bottom = torch.zeros_like(top[..., :1, :])
    bottom[..., 0, 3] = 1.0
    return torch.cat([top, bottom], dim=-2)


def invert_rigid(transform: Tensor) -> Tensor:
    """Inverse of a (..., 4, 4) rigid transform, using R^T (exact for rotations only)."""
    rot_t = transform[..., :3, :3].transpose(-1, -2)
    return make_transform(rot_t, -(rot_t @ transform[..., :3, 3:4])[..., 0])


def pose_to_matrices(pose: Tensor) -> Tensor:
    """(B, J*3) or (B, J, 3) axis-angle pose -> (B, J, 3, 3) local joint rotations."""
    if pose.dim() == 2:
        pose = pose.reshape(pose.shape[0], -1, 3)
    return axis_angle_to_matrix(pose)


def forward_kinematics(
    rotations: Tensor, rest_joints: Tensor, parents: Sequence[int] | np.ndarray
) -> tuple[Tensor, Tensor]:
    """Skinning transforms (rest -> posed) for local rotations about the rest joint positions.

    The joint frames are aligned with the world at rest, so each joint rotates its subtree about
    its own rest position: A_j = A_parent [R_j | J_j - R_j J_j] and A_root = [R_root | J_0 - R J_0].
    Composing in this form keeps the rest pose exact (A_j = I bit for bit when R_j = I).

    Args:
        rotations: (B, J, 3, 3) local rotation of each joint.
        rest_joints: (B, J, 3) or (J, 3) joint positions in rest space.
        parents: (J,) parent index per joint, -1 for the root; parents precede children.

    Returns:
        transforms: (B, J, 4, 4), A_j, carrying rest-space points to posed space.
        posed_joints: (B, J, 3), A_j J_j.
    """
    rest_joints = rest_joints.expand(rotations.shape[0], -1, -1)
    par = [int(p) for p in parents]
    about_joint = (rest_joints[..., None] - rotations @ rest_joints[..., None])[..., 0]
    local = make_transform(rotations, about_joint)
    chain = [local[:, 0]]
    for j in range(1, len(par)):
        chain.append(chain[par[j]] @ local[:, j])
    transforms = torch.stack(chain, dim=1)
    posed_joints = (transforms[..., :3, :3] @ rest_joints[..., None])[..., 0] + transforms[
        ..., :3, 3
    ]
    return transforms, posed_joints


def pose_transforms(
    pose: Tensor, rest_joints: Tensor, parents: Sequence[int] | np.ndarray
) -> tuple[Tensor, Tensor]:
    """Skinning transforms from rest space for an axis-angle pose.

    Args:
        pose: (B, J*3) or (B, J, 3) axis-angle, radians; joint 0 is the global orientation.
        rest_joints: (B, J, 3) or (J, 3).
        parents: (J,).

    Returns:
        transforms: (B, J, 4, 4), rest -> posed.
        posed_joints: (B, J, 3).
    """
    return forward_kinematics(pose_to_matrices(pose), rest_joints, parents)


def bone_transforms(
    pose: Tensor,
    rest_joints: Tensor,
    parents: Sequence[int] | np.ndarray,
    canonical_pose: Tensor | None = None,
) -> Tensor:
    """Bone transforms relative to a canonical pose: T_j = A_j(pose) A_j(canonical)^-1.

    Args:
        pose: (B, J*3) axis-angle.
        rest_joints: (B, J, 3) or (J, 3).
        parents: (J,).
        canonical_pose: (J*3,) or (B, J*3) axis-angle; None means the rest pose (T_j = A_j).

    Returns:
        (B, J, 4, 4), canonical -> posed.
    """
    posed, _ = pose_transforms(pose, rest_joints, parents)
    if canonical_pose is None:
        return posed
    canonical_pose = canonical_pose.to(pose).reshape(-1, pose.reshape(pose.shape[0], -1).shape[1])
    canonical_pose = canonical_pose.expand(pose.shape[0], -1)
    canon, _ = pose_transforms(canonical_pose, rest_joints, parents)
    return posed @ invert_rigid(canon)


def root_removed(pose: Tensor) -> Tensor:
    """(B, J*3) axis-angle pose with the root rotation (the first three values) set to zero:
    the pose in posed space, where the fit's global rotation and translation are removed."""
    local = pose.clone()
    local[:, :3] = 0.0
    return local


def posed_space_transforms(
    pose: Tensor,
    rest_joints: Tensor,
    parents: Sequence[int] | np.ndarray,
    canonical_pose: Tensor,
) -> Tensor:
    """Bone transforms canonical -> posed space for a fit's pose: the root rotation removed
    (:func:`root_removed`), then :func:`bone_transforms` relative to ``canonical_pose``.

    Args:
        pose: (B, J*3) axis-angle, radians, root rotation included (it is ignored).
        rest_joints: (B, J, 3) or (J, 3) metres.
        parents: (J,).
        canonical_pose: (J*3,) axis-angle.

    Returns:
        (B, J, 4, 4), canonical -> posed.
    """
    return bone_transforms(root_removed(pose), rest_joints, parents, canonical_pose)


def blend_transforms(weights: Tensor, transforms: Tensor) -> Tensor:
    """Per-point blended transform sum_j w_j T_j.

    Args:
        weights: (B, N, J) or (N, J) skinning weights (rows sum to 1).
        transforms: (B, J, 4, 4).

    Returns:
        (B, N, 4, 4).
    """
    if weights.dim() == 2:
        return torch.einsum("nj,bjrc->bnrc", weights, transforms)
    return torch.einsum("bnj,bjrc->bnrc", weights, transforms)


def apply_transform(points: Tensor, transforms: Tensor) -> Tensor:
    """(B, N, 3) points and (B, N, 4, 4) per-point transforms -> (B, N, 3)."""
    return (transforms[..., :3, :3] @ points[..., None])[..., 0] + transforms[..., :3, 3]


def lbs(points: Tensor, weights: Tensor, transforms: Tensor) -> Tensor:
    """Linear blend skinning x' = (sum_j w_j T_j) x.

    Evaluated as x + (sum_j w_j (T_j - I)) x, which equals the above for weights summing to 1
    and returns the input bit for bit when every T_j is the identity (the rest pose).

    Args:
        points: (B, N, 3) or (N, 3) points in the space the transforms start from.
        weights: (B, N, J) or (N, J).
        transforms: (B, J, 4, 4).

    Returns:
        (B, N, 3).
    """
    points = points.expand(transforms.shape[0], -1, -1)
    eye = torch.eye(4, dtype=transforms.dtype, device=transforms.device)
    return points + apply_transform(points, blend_transforms(weights, transforms - eye))


def inverse_3x3(m: Tensor) -> Tensor:
    """Closed-form inverse of (..., 3, 3) matrices (adjugate / determinant); much faster than
    a batched LAPACK solve for millions of tiny systems, and differentiable."""
    c0 = torch.cross(m[..., 1, :], m[..., 2, :], dim=-1)
    c1 = torch.cross(m[..., 2, :], m[..., 0, :], dim=-1)
    c2 = torch.cross(m[..., 0, :], m[..., 1, :], dim=-1)
    det = (m[..., 0, :] * c0).sum(-1)
    return torch.stack([c0, c1, c2], dim=-1) / det[..., None, None]


def inverse_lbs(points: Tensor, weights: Tensor, transforms: Tensor) -> Tensor:
    """Undo :func:`lbs` for points whose weights are known: x = M^-1 (x' - t), M t blended.

    Args:
        points: (B, N, 3) skinned points.
        weights: (B, N, J) or (N, J) their skinning weights.
        transforms: (B, J, 4, 4) the transforms the points were skinned with.

    Returns:
        (B, N, 3).
    """
    blended = blend_transforms(weights, transforms)
    rhs = (points.expand(transforms.shape[0], -1, -1) - blended[..., :3, 3])[..., None]
    return (inverse_3x3(blended[..., :3, :3]) @ rhs)[..., 0]


def lbs_normals(normals: Tensor, weights: Tensor, transforms: Tensor) -> Tensor:
    """Map unit normals with the blended linear block, then renormalise. Shapes as :func:`lbs`."""
    blended = blend_transforms(weights, transforms)[..., :3, :3]
    out = (blended @ normals.expand(transforms.shape[0], -1, -1)[..., None])[..., 0]
    return torch.nn.functional.normalize(out, dim=-1)


def inverse_lbs_normals(normals: Tensor, weights: Tensor, transforms: Tensor) -> Tensor:
    """Map skinned unit normals back with the inverse blended linear block; renormalised."""
    blended = blend_transforms(weights, transforms)[..., :3, :3]
    rhs = normals.expand(transforms.shape[0], -1, -1)[..., None]
    out = (inverse_3x3(blended) @ rhs)[..., 0]
    return torch.nn.functional.normalize(out, dim=-1)


def remove_global(
    points: Tensor, global_orient: Tensor, root_joint: Tensor, transl: Tensor
) -> Tensor:
    """World space -> posed space: undo the root rotation about the rest root joint and the
    translation, x_p = R0^T (x - t - J0) + J0.

    Args:
        points: (B, N, 3) world points.
        global_orient: (B, 3) axis-angle of joint 0.
        root_joint: (B, 3) rest position of joint 0.
        transl: (B, 3).

    Returns:
        (B, N, 3).
    """
    rot = axis_angle_to_matrix(global_orient)
    centred = points - (transl + root_joint)[:, None]
    return centred @ rot + root_joint[:, None]


def apply_global(
    points: Tensor, global_orient: Tensor, root_joint: Tensor, transl: Tensor
) -> Tensor:
    """Posed space -> world space, the inverse of :func:`remove_global`:
    x = R0 (x_p - J0) + J0 + t. Shapes as :func:`remove_global`."""
    rot = axis_angle_to_matrix(global_orient)
    centred = points - root_joint[:, None]
    return centred @ rot.transpose(-1, -2) + (root_joint + transl)[:, None]


def rotate_directions(directions: Tensor, global_orient: Tensor, inverse: bool = False) -> Tensor:
    """Rotate (B, N, 3) directions (normals) by the (B, 3) root rotation, or its inverse."""
    rot = axis_angle_to_matrix(global_orient)
    return directions @ rot if inverse else directions @ rot.transpose(-1, -2)


def canonical_to_world(
    points: Tensor,
    weights: Tensor,
    pose: Tensor,
    transl: Tensor,
    rest_joints: Tensor,
    parents: Sequence[int] | np.ndarray,
    canonical_pose: Tensor,
    normals: Tensor | None = None,
) -> tuple[Tensor, Tensor | None]:
    """Canonical space -> world space for a fit's pose: :func:`posed_space_transforms`
    (bones relative to the canonical pose, root rotation removed), :func:`lbs`, then
    :func:`apply_global` (the root rotation and translation put back).

    Args:
        points: (B, N, 3) canonical points, metres; weights: (B, N, J) or (N, J).
        pose: (B, J*3) axis-angle, radians; transl: (B, 3) metres.
        rest_joints: (J, 3) rest joints of the shape, metres.
        canonical_pose: (J*3,) axis-angle of the canonical pose.
        normals: optional (B, N, 3) unit canonical normals, carried with the same blend.

    Returns:
        world points (B, N, 3) and their unit normals (B, N, 3) (None without ``normals``).
    """
    t = posed_space_transforms(pose, rest_joints, parents, canonical_pose)
    world = apply_global(lbs(points, weights, t), pose[:, :3], rest_joints[None, 0], transl)
    if normals is None:
        return world, None
    return world, rotate_directions(lbs_normals(normals, weights, t), pose[:, :3])
