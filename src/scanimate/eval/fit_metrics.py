"""How close a body fit is to the true one (subjects made by ``scanimate synth``).

* MPJPE: mean per-joint position error over the 24 joints and every frame (mm), absolute (no
  root alignment: the translation is part of the fit);
* rotation error: mean geodesic angle between fitted and true *global* joint rotations
  (degrees, root included);
* rest-body vertex error: mean distance between the fitted and the true rest-pose body of the
  shape (mm).

The rotation error is also split (:func:`twist_and_swing_deg`) into its twist about each
joint's bone (the rest-pose direction to its first child, or from its parent for a leaf) and
the swing that is left: a clothed surface shows a limb's swing well and its twist hardly.
"""

from __future__ import annotations

import numpy as np
import torch

from scanimate.body.model import BodyModel
from scanimate.body.skeleton import JOINT_NAMES


def posed_joints_and_rotations(body: BodyModel, pose: np.ndarray, betas: np.ndarray,
                               transl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 24, 3) joints (metres) and (N, 24, 3, 3) global joint rotations of N fits.

    Args:
        pose: (N, 72) radians; betas: (K,) shared; transl: (N, 3) metres.
    """
    with torch.no_grad():
        out = body.forward(torch.as_tensor(pose, dtype=torch.float64),
                           torch.as_tensor(betas, dtype=torch.float64),
                           torch.as_tensor(transl, dtype=torch.float64))
    return out.joints.numpy(), out.transforms[..., :3, :3].numpy()


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geodesic angle (degrees) between (..., 3, 3) rotations ``a`` and ``b``."""
    rel = np.einsum("...ji,...jk->...ik", a, b)
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def constant_and_varying_deg(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, the error of (N, J, 3, 3) rotations ``a`` against ``b`` split in two: the
    angle (degrees) of the mean error rotation over the N frames (a^T b, averaged as
    rotations), and the mean angle left once that constant part is taken off each frame's
    error. A constant error of an end segment (a head turned alike in every frame) does not
    make canonical scans disagree, so a surface learned from them cannot show it; the
    varying part does. Returns two (J,) arrays."""
    from scipy.spatial.transform import Rotation

    rel = np.einsum("nqji,nqjk->nqik", a, b)
    constant, varying = np.zeros(rel.shape[1]), np.zeros(rel.shape[1])
    for j in range(rel.shape[1]):
        err = Rotation.from_matrix(rel[:, j])
        mean = err.mean()
        constant[j] = np.degrees(mean.magnitude())
        varying[j] = np.degrees((mean.inv() * err).magnitude()).mean()
    return constant, varying


def bone_axes(rest_joints: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J, 3) unit rest-pose bone direction of each joint: towards its first child, or from
    its parent for a joint without children."""
    axes = np.zeros_like(rest_joints, dtype=np.float64)
    for j in range(len(parents)):
        kids = np.flatnonzero(parents == j)
        d = (rest_joints[kids[0]] - rest_joints[j]) if len(kids) else (
            rest_joints[j] - rest_joints[parents[j]])
        axes[j] = d / max(np.linalg.norm(d), 1e-12)
    return axes


def twist_and_swing_deg(a: np.ndarray, b: np.ndarray, axes: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The rotation from (..., J, 3, 3) global rotations ``a`` to ``b``, ``a^T b`` (in the
    joint's rest frame), split as swing * twist with the twist about the (J, 3) rest bone
    ``axes``: (..., J) twist and swing angles in degrees."""
    rel = np.einsum("...ji,...jk->...ik", a, b)
    w = 0.5 * np.sqrt(np.clip(1.0 + np.trace(rel, axis1=-2, axis2=-1), 0.0, None))
    v = np.stack([rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0],
                  rel[..., 1, 0] - rel[..., 0, 1]], axis=-1) / np.maximum(4.0 * w, 1e-12)[..., None]
    # (w, v) is the unit quaternion of rel (w >= 0, so angles up to 180 degrees); the twist is
    # the part of it about the axis, (w, (v . axis) axis) normalised
    along = (v * axes).sum(-1)
    twist = np.degrees(2.0 * np.arctan2(np.abs(along), w))
    swing = np.degrees(2.0 * np.arccos(np.clip(np.sqrt(w ** 2 + along ** 2), 0.0, 1.0)))
    return twist, swing


def fit_errors(body: BodyModel, fit_pose: np.ndarray, fit_transl: np.ndarray,
               fit_betas: np.ndarray, true_pose: np.ndarray, true_transl: np.ndarray,
               true_betas: np.ndarray, world: tuple[float, np.ndarray] | None = None
               ) -> dict[str, float]:
    """MPJPE (mm), rotation error (deg; also as twist about the bone and swing), rest-body
    vertex error and rest-joint error (mm) of N fitted frames against the truth (metres); per
    joint also the rotation error's constant and varying parts
    (:func:`constant_and_varying_deg`).

    Args:
        world: (k, M) when the fit lives in another world than the truth, x_fit = k M x_true
            (M a rotation); the fitted joints and rotations are mapped back before comparing.
    """
    jf, rf = posed_joints_and_rotations(body, fit_pose, fit_betas, fit_transl)
    if world is not None:
        k, m = world
        jf = jf @ np.asarray(m) / k  # rows: M^T x / k
        rf = np.einsum("ij,nqjk->nqik", np.asarray(m).T, rf)
    jt, rt = posed_joints_and_rotations(body, true_pose, true_betas, true_transl)
    per_joint = np.linalg.norm(jf - jt, axis=-1)
    angles = rotation_angle_deg(rf, rt)
    with torch.no_grad():
        rest_joints = body.shape(torch.as_tensor(true_betas, dtype=torch.float64),
                                 torch.float64)[1][0].numpy()
    twist, swing = twist_and_swing_deg(rf, rt, bone_axes(rest_joints, np.asarray(body.parents)))
    with torch.no_grad():
        vf, jrf = body.shape(torch.as_tensor(fit_betas, dtype=torch.float64), torch.float64)
        vt, jrt = body.shape(torch.as_tensor(true_betas, dtype=torch.float64), torch.float64)
    rest = np.linalg.norm((vf[0] - vt[0]).numpy(), axis=-1)
    rest_joint = np.linalg.norm((jrf[0] - jrt[0]).numpy(), axis=-1)
    constant, varying = constant_and_varying_deg(rf, rt)
    return {
        "mpjpe_mm": float(1000 * per_joint.mean()),
        "rotation_deg": float(angles.mean()),
        "rotation_twist_deg": float(twist.mean()),
        "rotation_swing_deg": float(swing.mean()),
        "rest_vertex_mm": float(1000 * rest.mean()),
        "rest_joint_mm": float(1000 * rest_joint.mean()),
        "per_frame_mpjpe_mm": (1000 * per_joint.mean(axis=1)).round(2).tolist(),
        "per_joint_rotation_deg": dict(zip(JOINT_NAMES, angles.mean(axis=0).round(2).tolist(),
                                           strict=True)),
        "per_joint_twist_deg": dict(zip(JOINT_NAMES, twist.mean(axis=0).round(2).tolist(),
                                        strict=True)),
        "per_joint_rotation_constant_deg": dict(zip(JOINT_NAMES, constant.round(2).tolist(),
                                                    strict=True)),
        "per_joint_rotation_varying_deg": dict(zip(JOINT_NAMES, varying.round(2).tolist(),
                                                   strict=True)),
        "per_joint_mpjpe_mm": dict(zip(JOINT_NAMES, (1000 * per_joint.mean(axis=0)).round(2)
                                       .tolist(), strict=True)),
    }
