"""Pose-dependent displacement of the clothed surface, a documented deterministic function of pose.

Notation (canonical space, metres): x_c(v) canonical vertex, n_c(v) its unit normal,
W(v, j) ground-truth weights, c(v) garment coverage, T_j(theta) = A_j(theta) A_j(canonical)^-1
the bone transforms of :func:`scanimate.body.lbs.bone_transforms` computed with the root
rotation set to zero (posed space), R_j their rotation blocks.

Folds. For each fold site k (both elbows, knees, hips and armpits; table :data:`FOLD_SITES`)
with driving joint j_k, axis joint a_k (the joint whose bone is measured) and reference parent
p_k:
  * bone axis u_k: unit canonical direction from joint a_k to its child (e.g. elbow -> wrist);
    site centre o_k = canonical joint a_k + offset_k u_k;
  * bend: d_k = R_{p_k}^T R_{a_k} u_k (the bone's direction seen from the parent), angle
    beta_k = arccos(d_k . u_k) for "swing" sites, beta_k = arcsin(clip(d_k.z - u_k.z, 0, 1))
    (forward lift only) for "flexion" sites (hips); bend direction b_k = unit part of d_k - u_k
    orthogonal to u_k (the way the bone moved);
  * amplitude a_k(theta) = A_k smoothstep(beta_k / beta_full_k), A_k up to 1.3 cm;
  * at vertex v: s = (x_c - o_k) . u_k, radial vector r = x_c - o_k - s u_k, |r| = rho;
    gate g = c(v) min(1, sum_{j in members_k} W(v, j)) exp(-(max(0, rho - rho_k) / 3 cm)^2),
    window G = exp(-s^2 / (2 sigma_k^2)), inside-of-the-bend factor q = (1 + r/rho . b_k) / 2;
  * delta_fold(v) = sum_k a_k(theta) g G q cos(2 pi s / lambda_k) n_c(v).
So folds are rings across the limb (wavelength lambda_k ~ 3.5-4.5 cm) that deepen on the
inside of the bend, zero at the rest pose and at the canonical pose (every beta_k = 0 there):
without a skirt, delta vanishes at both.

Sag (skirt only). The skirt was made hanging straight down in the rest pose. With hang length
l(v) (rest height below the waist, metres; 0 off the skirt), l_max its maximum,
g = (0, -1, 0) the posed-space vertical, Q_j = R_j(theta) R_j^c the rest -> posed rotations
(R_j^c those of A_j(canonical)), Qb(v) = sum_j W(v, j) Q_j and Rb(v) = sum_j W(v, j) R_j:
  p(v) = kappa l(v)^2 / l_max (g - Qb(v) g),  kappa = 0.4,
  p <- c tanh(|p| / c) p / |p|,  c = 8 cm (a smooth cap: the legs keep the cloth from
  hanging freely in deep bends),
  delta_sag(v) = Rb(v)^-1 p(v).
After skinning (which applies Rb) this moves the point by p: the hem, which the blended leg
weights swing with the hips, is pulled back a fraction ~kappa l / l_max towards hanging
straight down. Gravity is posed-space vertical (the root rotation does not enter), so the sag,
like the folds, is a function of the body pose alone. It is zero at the rest pose (Qb = I); it is
not zero at the canonical pose, whose spread legs spread the skirt.

delta = delta_fold + delta_sag; the posed surface is x_p = LBS(x_c + delta, W, T(theta)) and the
world surface x = R_0 (x_p - J_0) + J_0 + t (root rotation R_0 about the rest root joint J_0,
translation t), as in :func:`scanimate.body.lbs.apply_global`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from scanimate.body import lbs, lbs_numpy
from scanimate.body.skeleton import JOINT_INDEX as JI
from scanimate.body.skeleton import PARENTS
from scanimate.synth.clothed import ClothedBody, canonical_transforms
from scanimate.synth.garments import smoothstep

SAG_KAPPA = 0.4
SAG_CAP = 0.08  # metres


@dataclass(frozen=True)
class FoldSite:
    """One fold site. Lengths in metres, angles in radians."""

    name: str
    joint: int  # the joint whose bone (joint -> child) is measured
    child: int
    parent: int  # reference frame of the bend
    members: tuple[int, ...]  # joints whose summed weight gates the fold
    measure: str  # "swing" or "flexion"
    amplitude: float
    full_angle: float
    wavelength: float
    offset: float
    sigma: float
    radius: float


def _sites() -> tuple[FoldSite, ...]:
    out = []
    deg = np.deg2rad
    for side in ("left", "right"):
        s = side
        out += [
            FoldSite(f"{s}_elbow", JI[f"{s}_elbow"], JI[f"{s}_wrist"], JI[f"{s}_shoulder"],
                     (JI[f"{s}_shoulder"], JI[f"{s}_elbow"]), "swing",
                     0.012, deg(110), 0.035, 0.0, 0.05, 0.07),
            FoldSite(f"{s}_knee", JI[f"{s}_knee"], JI[f"{s}_ankle"], JI[f"{s}_hip"],
                     (JI[f"{s}_hip"], JI[f"{s}_knee"]), "swing",
                     0.013, deg(110), 0.045, 0.0, 0.06, 0.09),
            FoldSite(f"{s}_hip", JI[f"{s}_hip"], JI[f"{s}_knee"], JI["pelvis"],
                     (JI[f"{s}_hip"],), "flexion",
                     0.009, deg(90), 0.04, 0.07, 0.05, 0.12),
            FoldSite(f"{s}_armpit", JI[f"{s}_shoulder"], JI[f"{s}_elbow"], JI["spine3"],
                     (JI["spine3"], JI[f"{s}_collar"], JI[f"{s}_shoulder"]), "swing",
                     0.008, deg(80), 0.04, 0.03, 0.05, 0.12),
        ]
    return tuple(out)


FOLD_SITES: tuple[FoldSite, ...] = _sites()


@dataclass
class DeformModel:
    """Pose-independent parts of the displacement, precomputed once per subject.

    Attributes:
        axes: (K, 3) unit bone axes u_k (canonical).
        pattern: (K, V) g G cos(2 pi s / lambda) per site and vertex.
        radial: (K, V, 3) unit radial directions r / rho.
        normals: (V, 3) canonical unit normals.
        weights: (V, 24).
        sag: (V,) kappa l^2 / l_max (0 off the skirt).
        rest_rotations: (24, 3, 3) rotation blocks R^c of the rest -> canonical transforms.
        sites: the fold sites.
    """

    axes: np.ndarray
    pattern: np.ndarray
    radial: np.ndarray
    normals: np.ndarray
    weights: np.ndarray
    sag: np.ndarray
    rest_rotations: np.ndarray
    sites: tuple[FoldSite, ...] = FOLD_SITES


def deform_model(clothed: ClothedBody, sites: tuple[FoldSite, ...] = FOLD_SITES) -> DeformModel:
    """Precompute the static fold patterns of a clothed subject."""
    x = clothed.canonical_vertices
    joints = clothed.canonical_joints
    w = clothed.weights
    axes, pattern, radial = [], [], []
    for site in sites:
        u = joints[site.child] - joints[site.joint]
        u = u / np.linalg.norm(u)
        o = joints[site.joint] + site.offset * u
        rel = x - o
        s = rel @ u
        r = rel - s[:, None] * u
        rho = np.linalg.norm(r, axis=1)
        gate = clothed.cloth * np.minimum(1.0, w[:, list(site.members)].sum(1))
        gate = gate * np.exp(-(np.maximum(0.0, rho - site.radius) / 0.03) ** 2)
        window = np.exp(-(s**2) / (2.0 * site.sigma**2))
        axes.append(u)
        pattern.append(gate * window * np.cos(2.0 * np.pi * s / site.wavelength))
        radial.append(r / np.maximum(rho, 1e-9)[:, None])
    hang = clothed.hang
    l_max = float(hang.max()) if hang.size and hang.max() > 0 else 1.0
    return DeformModel(
        axes=np.stack(axes),
        pattern=np.stack(pattern),
        radial=np.stack(radial),
        normals=clothed.canonical_normals,
        weights=w,
        sag=SAG_KAPPA * hang**2 / l_max,
        rest_rotations=canonical_transforms(
            clothed.rest_joints, clothed.canonical_pose, PARENTS)[0][:, :3, :3],
        sites=tuple(sites),
    )


def fold_bends(
    transforms: np.ndarray, axes: np.ndarray, sites: tuple[FoldSite, ...] = FOLD_SITES
) -> tuple[np.ndarray, np.ndarray]:
    """Bend angles and directions of the fold sites.

    Args:
        transforms: (24, 4, 4) bone transforms canonical -> posed (root rotation zero).
        axes: (K, 3) canonical bone axes.

    Returns:
        beta: (K,) radians; direction: (K, 3) unit bend directions (zeros where beta = 0).
    """
    rot = transforms[:, :3, :3]
    beta = np.zeros(len(sites))
    direction = np.zeros((len(sites), 3))
    for k, site in enumerate(sites):
        u = axes[k]
        d = rot[site.parent].T @ rot[site.joint] @ u
        if site.measure == "flexion":
            beta[k] = np.arcsin(np.clip(d[2] - u[2], 0.0, 1.0))
        else:
            beta[k] = np.arccos(np.clip(d @ u, -1.0, 1.0))
        b = d - u
        b = b - (b @ u) * u
        n = np.linalg.norm(b)
        direction[k] = b / n if n > 1e-9 else 0.0
    return beta, direction


def fold_amplitudes(beta: np.ndarray, sites: tuple[FoldSite, ...] = FOLD_SITES) -> np.ndarray:
    """(K,) fold amplitudes a_k = A_k smoothstep(beta_k / beta_full_k), metres."""
    full = np.array([s.full_angle for s in sites])
    amp = np.array([s.amplitude for s in sites])
    return amp * smoothstep(beta / full)


def pose_displacement(model: DeformModel, transforms: np.ndarray) -> np.ndarray:
    """delta(theta) of the module docstring, (V, 3) metres in canonical space.

    Args:
        model: from :func:`deform_model`.
        transforms: (24, 4, 4) float64 bone transforms canonical -> posed with the root
            rotation set to zero (see :func:`local_transforms`).
    """
    beta, direction = fold_bends(transforms, model.axes, model.sites)
    amp = fold_amplitudes(beta, model.sites)
    scalar = np.zeros(model.normals.shape[0])
    for k in np.nonzero(amp > 0)[0]:
        inside = 0.5 * (1.0 + model.radial[k] @ direction[k])
        if not direction[k].any():
            inside = np.ones_like(scalar)
        scalar += amp[k] * model.pattern[k] * inside
    delta = scalar[:, None] * model.normals
    sagging = np.nonzero(model.sag > 0)[0]
    if len(sagging):
        delta[sagging] += sag_displacement(model, transforms, sagging)
    return delta


def sag_displacement(model: DeformModel, transforms: np.ndarray, index: np.ndarray) -> np.ndarray:
    """delta_sag (N, 3) of the vertices ``index`` (module docstring), canonical space."""
    w = model.weights[index]
    rot = transforms[:, :3, :3]
    qb = np.einsum("nj,jrc->nrc", w, rot @ model.rest_rotations)
    rb = np.einsum("nj,jrc->nrc", w, rot)
    g = np.array([0.0, -1.0, 0.0])
    pull = model.sag[index, None] * (g - np.einsum("nrc,c->nr", qb, g))
    size = np.linalg.norm(pull, axis=1, keepdims=True)
    pull = pull * np.where(size > 0, SAG_CAP * np.tanh(size / SAG_CAP) / np.maximum(size, 1e-12),
                           1.0)
    return np.linalg.solve(rb, pull[..., None])[..., 0]


def local_transforms(
    poses: np.ndarray, rest_joints: np.ndarray, canonical_pose: np.ndarray
) -> np.ndarray:
    """Bone transforms canonical -> posed space (root rotation zeroed), (B, 24, 4, 4) float64.

    Args:
        poses: (B, 72) axis-angle, radians; rest_joints: (24, 3); canonical_pose: (72,).
    """
    pose = torch.as_tensor(np.asarray(poses, dtype=np.float64).reshape(-1, 72))
    joints = torch.as_tensor(np.asarray(rest_joints, dtype=np.float64))
    canon = torch.as_tensor(np.asarray(canonical_pose, dtype=np.float64))
    return lbs.posed_space_transforms(pose, joints, PARENTS, canon).numpy()


def posed_surface(
    model: DeformModel,
    canonical_vertices: np.ndarray,
    transforms: np.ndarray,
    global_orient: np.ndarray,
    root_joint: np.ndarray,
    transl: np.ndarray,
) -> np.ndarray:
    """World-space ground-truth surface (V, 3) of one frame (module docstring), metres.

    Args:
        model: the subject's :class:`DeformModel`.
        canonical_vertices: (V, 3).
        transforms: (24, 4, 4) from :func:`local_transforms`.
        global_orient: (3,) root axis-angle; root_joint: (3,) rest root joint; transl: (3,).
    """
    delta = pose_displacement(model, transforms)
    posed = lbs_numpy.lbs(canonical_vertices + delta, model.weights, transforms[None])
    return lbs_numpy.apply_global(posed, np.asarray(global_orient)[None],
                                  np.asarray(root_joint)[None], np.asarray(transl)[None])[0]
