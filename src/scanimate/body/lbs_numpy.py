"""The numpy twin of :mod:`scanimate.body.lbs`, for the synthetic scanner and the BVH reader.

Same names, shapes and conventions as the torch module (read its docstring: ``B`` batch, ``N``
points, ``J`` joints; metres and radians; rotations act on column vectors; a transform is a
(4, 4) homogeneous matrix), and a function here returns what its torch namesake returns up to
rounding (``tests/body/test_lbs_numpy.py``). Only the functions numpy callers need are here.
Inputs are converted to float64.

Why a twin, and why its rounding is its own: the synthetic subject's frames are rendered in
worker processes as plain numpy, and the scanner's re-meshing (grid clustering, ray casting)
is discontinuous, so a change in the last bit of the ground-truth surface changes a scan's
vertices and faces. The evaluation order below is therefore fixed, and it is the one the
subjects were generated with (not always the torch one: :func:`lbs` blends ``T_j``, not
``T_j - I``, and the kinematics chain offsets rather than transforms, as the BVH reader always
did). Products are ``np.einsum`` without ``optimize`` (C loops, no BLAS) or 3 x 3 matrix
products, so a result does not depend on the thread count or the process.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def axis_angle_to_matrix(axis_angle: np.ndarray) -> np.ndarray:
    """Rodrigues' formula. (..., 3) axis-angle, radians, right-handed -> (..., 3, 3).

    R = I + sin(a) K + (1 - cos(a)) K^2 with K the cross-product matrix of the unit axis; an
    angle below 1e-12 rad gives the identity exactly. Evaluated one rotation at a time.
    """
    aa = np.asarray(axis_angle, dtype=np.float64)
    flat = aa.reshape(-1, 3)
    out = np.empty((len(flat), 3, 3))
    for i, row in enumerate(flat):
        angle = float(np.linalg.norm(row))
        if angle < 1e-12:
            out[i] = np.eye(3)
            continue
        k = row / angle
        cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        out[i] = np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * (cross @ cross)
    return out.reshape(aa.shape[:-1] + (3, 3))


def forward_kinematics_offsets(
    rotations: np.ndarray, offsets: np.ndarray, parents: Sequence[int] | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics written with joint offsets: W_j = W_parent R_j and
    P_j = P_parent + W_parent O_j, the root taking W_0 = R_0 and P_0 = O_0.

    With offsets O_j = J_j - J_parent of rest joints J (O_0 = J_0), W_j and P_j are the
    rotation blocks and the posed joints of :func:`scanimate.body.lbs.forward_kinematics`
    (the same rotations about the rest joints); offsets may also vary per frame (a BVH's
    position channels).

    Args:
        rotations: (B, J, 3, 3) local rotation of each joint.
        offsets: (B, J, 3) offset of each joint from its parent (the root's: its position).
        parents: (J,) parent index per joint, -1 for a root; parents precede children.

    Returns:
        world_rotations: (B, J, 3, 3); world_positions: (B, J, 3), in the offsets' units.
    """
    rotations = np.asarray(rotations, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    world_rot = np.empty_like(rotations)
    world_pos = np.empty_like(offsets)
    for j, p in enumerate(parents):
        if p < 0:
            world_rot[:, j] = rotations[:, j]
            world_pos[:, j] = offsets[:, j]
        else:
            world_rot[:, j] = world_rot[:, p] @ rotations[:, j]
            world_pos[:, j] = world_pos[:, p] + (world_rot[:, p] @ offsets[:, j, :, None])[
                ..., 0
            ]
    return world_rot, world_pos


def lbs(points: np.ndarray, weights: np.ndarray, transforms: np.ndarray) -> np.ndarray:
    """Linear blend skinning x' = (sum_j w_j T_j) x.

    Evaluated as written (blend the transforms, then apply), which equals
    :func:`scanimate.body.lbs.lbs` up to rounding for weights summing to 1; unlike it, the
    rest pose returns the input only up to rounding.

    Args:
        points: (B, N, 3) or (N, 3).
        weights: (B, N, J) or (N, J).
        transforms: (B, J, 4, 4).

    Returns:
        (B, N, 3) float64.
    """
    transforms = np.asarray(transforms, dtype=np.float64)
    b = transforms.shape[0]
    x = np.asarray(points, dtype=np.float64)
    x = np.broadcast_to(x, (b,) + x.shape[-2:])
    w = np.asarray(weights, dtype=np.float64)
    w = np.broadcast_to(w, (b,) + w.shape[-2:])
    out = np.empty(x.shape)
    for i in range(b):
        blended = np.einsum("nj,jrc->nrc", w[i], transforms[i, :, :3, :])
        out[i] = np.einsum("nrc,nc->nr", blended[:, :, :3], x[i]) + blended[:, :, 3]
    return out


def apply_global(
    points: np.ndarray, global_orient: np.ndarray, root_joint: np.ndarray, transl: np.ndarray
) -> np.ndarray:
    """Posed space -> world space: x = R0 (x_p - J0) + J0 + t, R0 the root rotation about the
    rest root joint J0 (evaluated in that order, left to right).

    Args:
        points: (B, N, 3) posed points.
        global_orient: (B, 3) axis-angle of joint 0.
        root_joint: (B, 3) rest position of joint 0.
        transl: (B, 3).

    Returns:
        (B, N, 3) float64.
    """
    rot = axis_angle_to_matrix(global_orient)
    root = np.asarray(root_joint, dtype=np.float64)
    t = np.asarray(transl, dtype=np.float64)
    x = np.asarray(points, dtype=np.float64)
    out = np.empty(x.shape)
    for i in range(len(rot)):
        out[i] = (x[i] - root[i]) @ rot[i].T + root[i] + t[i]
    return out
