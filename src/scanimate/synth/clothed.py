"""The clothed subject in rest and canonical space, with its ground-truth skinning weights.

Construction (all in the rest T-pose of one body shape, metres):

1. the body's rest mesh is subdivided ``subdivisions`` times (midpoints; anny24: 13k -> 53k
   vertices, ~5 mm edges); positions and skinning weights are carried by interpolation;
2. each offset garment gives a coverage c_g and an ease o_g (:mod:`scanimate.synth.garments`);
   the clothed rest surface is x = v + d n with d = max_g c_g o_g (+ static wrinkles), n the
   smoothed rest normals;
3. a skirt replaces the body between the waist and the knees by a tube
   (:mod:`scanimate.synth.skirt`); its vertices take the weights of nearby body vertices;
4. ground-truth weights W = the body weights diffused over the cloth (explicit Laplacian
   steps, ~1.5 cm; ~5 cm on the skirt, which so blends both legs and the pelvis);
5. canonical surface = LBS(x, W, A(theta_vitruvian)), A the rest -> pose transforms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from pykdtree.kdtree import KDTree

from scanimate.body import lbs, lbs_numpy
from scanimate.body.model import BodyModel
from scanimate.body.skeleton import vitruvian_pose
from scanimate.mesh.normals import vertex_normals
from scanimate.mesh.smooth import laplacian_smooth, smoothing_operator
from scanimate.mesh.subdivide import subdivide_n
from scanimate.mesh.topology import compact, unique_edges
from scanimate.synth import garments as G
from scanimate.synth import skirt as K

WEIGHT_SMOOTH_M = 0.015  # diffusion length of the weights on garments, metres
SKIRT_SMOOTH_M = 0.05  # ... on the skirt
WRINKLE_M = 0.002  # amplitude of the static wrinkles, metres


@dataclass
class ClothedBody:
    """One clothed subject. ``V`` clothed vertices, ``F`` faces, metres.

    Attributes:
        garments: names of the worn garments.
        rest_vertices: (V, 3) clothed surface in the rest (T-) pose.
        faces: (F, 3) int64, counter-clockwise from outside.
        weights: (V, 24) ground-truth skinning weights (rows sum to 1).
        body_weights: (V, 24) the body's own weights carried to these vertices, unsmoothed.
        colors: (V, 3) RGB in [0, 1].
        cloth: (V,) garment coverage in [0, 1] (0 = skin).
        hang: (V,) hanging length below the waist of skirt vertices (metres; 0 elsewhere).
        rest_joints: (24, 3) rest joints of the shape.
        canonical_vertices: (V, 3) the same surface in the canonical Vitruvian pose.
        canonical_normals: (V, 3) unit normals there.
        canonical_joints: (24, 3) joints in the canonical pose.
        canonical_pose: (72,) axis-angle of the canonical pose.
        edge_length: mean rest edge length, metres.
        skirt: the skirt's placement, or None.
    """

    garments: tuple[str, ...]
    rest_vertices: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    body_weights: np.ndarray
    colors: np.ndarray
    cloth: np.ndarray
    hang: np.ndarray
    rest_joints: np.ndarray
    canonical_vertices: np.ndarray
    canonical_normals: np.ndarray
    canonical_joints: np.ndarray
    canonical_pose: np.ndarray
    edge_length: float
    skirt: K.SkirtShape | None = None

    @property
    def num_vertices(self) -> int:
        return int(len(self.rest_vertices))


def diffusion_steps(length: float, edge: float, alpha: float = 0.5) -> int:
    """Explicit smoothing steps whose diffusion length is about ``length`` on ``edge`` edges."""
    return max(1, int(round((length / max(edge, 1e-6)) ** 2 / alpha)))


def canonical_transforms(rest_joints: np.ndarray, canonical_pose: np.ndarray, parents) -> tuple:
    """Rest -> canonical skinning transforms (24, 4, 4) and canonical joints (24, 3), float64."""
    pose = torch.as_tensor(canonical_pose, dtype=torch.float64)[None]
    joints = torch.as_tensor(rest_joints, dtype=torch.float64)[None]
    transforms, posed = lbs.pose_transforms(pose, joints, parents)
    return transforms[0].numpy(), posed[0].numpy()


def _palette(rng: np.random.Generator, key: str):
    options = G.PALETTES[key]
    return options[int(rng.integers(len(options)))]


def _skirt_shape(lm: G.Landmarks) -> K.SkirtShape:
    spec = G.GARMENTS["skirt"]
    y_hem = G.hem_height(spec, lm)
    return K.SkirtShape(y_top=lm.waist, y_hem=y_hem, y_cut=lm.knee,
                        ease=spec.ease, hem_ease=spec.hem_ease)


def _offset_garments(names, verts, normals, weights, lm, rng):
    """Per-vertex offset d (V,), coverage (V,), colours (V, 3) of the offset garments."""
    n = len(verts)
    offset, cover_all = np.zeros(n), np.zeros(n)
    colors = G.skin_colors(verts, weights, lm, _palette(rng, "skin"), _palette(rng, "hair"))
    layer_pal = {"top": _palette(rng, "top"), "bottom": _palette(rng, "bottom")}
    wrinkles = rng.integers(2**31, size=len(G.GARMENTS))
    for layer in ("bottom", "top"):  # tops are drawn over bottoms
        for name in names:
            spec = G.GARMENTS[name]
            if spec.layer != layer or name == "skirt":
                continue
            hem = G.hem_height(spec, lm)
            if layer == "top":  # with a skirt, the part below its waist is cut: tucked in
                cover, ease = G.top_coverage(spec, verts, weights, lm, hem)
            else:
                cover, ease = G.bottom_coverage(spec, verts, weights, lm, hem)
            seed = int(wrinkles[list(G.GARMENTS).index(name)])
            ease = ease + G.wrinkle_field(verts, np.random.default_rng(seed), WRINKLE_M)
            offset = np.maximum(offset, cover * np.maximum(ease, 0.003))
            pattern = G.pattern_colors(spec.pattern, verts, normals, lm, layer_pal[layer])
            colors = np.where((cover > 0.5)[:, None], pattern, colors)
            cover_all = np.maximum(cover_all, cover)
    return offset, cover_all, colors, layer_pal["bottom"]


def _add_skirt(verts, clothed, faces, weights, colors, cover, arm, lm, shape, edge, pal):
    """Cut the body and append the skirt tube; returns the grown arrays (+ hang, skirt mask)."""
    keep = K.drop_band(verts, faces, arm, shape)
    faces = faces[keep]
    loop, phi = K.waist_loop(verts, faces, lm.centre, 0.5 * (shape.y_top + shape.y_cut))
    verts, clothed = verts.copy(), clothed.copy()
    verts[loop, 1] = shape.y_top
    clothed[loop, 1] = shape.y_top
    body_pts = verts[arm < 0.5]
    rings = K.tube_rings(clothed[loop], phi, lm.centre, K.ring_heights(shape, edge),
                         body_pts, shape)
    tube = rings.reshape(-1, 3)
    first = len(verts)
    tfaces = K.tube_faces(loop, rings.shape[0], first)
    allv = np.concatenate([clothed, tube])
    tfaces = K.orient_outwards(allv, tfaces, lm.centre)
    body_w = weights[arm < 0.5]
    dist, idx = KDTree(body_pts).query(tube, k=32)
    kern = np.exp(-((dist - dist[:, :1]) ** 2) / (2 * 0.04**2))
    tube_w = np.einsum("nk,nkj->nj", kern / kern.sum(1, keepdims=True), body_w[idx])
    n_t = len(tube)
    hang = np.concatenate([np.zeros(first), shape.y_top - tube[:, 1]])
    in_skirt = np.concatenate([np.zeros(first), np.ones(n_t)])
    in_skirt[loop] = 1.0
    return (
        np.concatenate([verts, tube]), allv, np.concatenate([faces, tfaces]),
        np.concatenate([weights, tube_w]),
        np.concatenate([colors, K.dots_colors(tube, lm.centre, pal)]),
        np.concatenate([cover, np.ones(n_t)]), hang, in_skirt,
    )


def build_clothed(
    body: BodyModel,
    betas: np.ndarray,
    garments: list[str] | tuple[str, ...],
    seed: int = 0,
    subdivisions: int = 1,
    canonical_pose: np.ndarray | None = None,
) -> ClothedBody:
    """Dress one body shape.

    Args:
        body: the body model (anny24 or anny24-small, or any 24-joint model).
        betas: (K,) shape coefficients.
        garments: garment names from :data:`scanimate.synth.garments.GARMENTS`.
        seed: draws colours and static wrinkles.
        subdivisions: midpoint subdivisions of the body mesh.
        canonical_pose: (72,) canonical pose, default Vitruvian.

    Returns:
        :class:`ClothedBody`.
    """
    names = G.check_garments(list(garments))
    v_shaped, joints = body.shape(np.asarray(betas, dtype=np.float64), dtype=torch.float64)
    v0, joints = v_shaped[0].numpy(), joints[0].numpy()
    faces, s = subdivide_n(body.faces, len(v0), subdivisions)
    verts = s @ v0
    weights = s @ body.weights.astype(np.float64)
    edges = unique_edges(faces)
    edge = float(np.linalg.norm(verts[edges[:, 0]] - verts[edges[:, 1]], axis=1).mean())
    op = smoothing_operator(faces, len(verts))
    normals = laplacian_smooth(vertex_normals(verts, faces), op, diffusion_steps(0.015, edge))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    lm = G.landmarks(verts, weights, joints)
    rng = np.random.default_rng([seed, 0x6A12])
    shape = _skirt_shape(lm) if "skirt" in names else None
    offset, cover, colors, bottom_pal = _offset_garments(names, verts, normals, weights, lm, rng)
    offset = laplacian_smooth(offset, op, diffusion_steps(0.004, edge))
    clothed = verts + offset[:, None] * normals
    hang = np.zeros(len(verts))
    in_skirt = np.zeros(len(verts))
    if shape is not None:
        arm = G.armness(weights)
        verts, clothed, faces, weights, colors, cover, hang, in_skirt = _add_skirt(
            verts, clothed, faces, weights, colors, cover, arm, lm, shape, edge, bottom_pal)
        faces, keep = compact(faces, len(verts))
        verts, clothed, weights, colors = verts[keep], clothed[keep], weights[keep], colors[keep]
        cover, hang, in_skirt = cover[keep], hang[keep], in_skirt[keep]
    op = smoothing_operator(faces, len(clothed))
    gt_w = laplacian_smooth(weights, op, diffusion_steps(WEIGHT_SMOOTH_M, edge), mask=cover)
    if shape is not None:
        gt_w = laplacian_smooth(gt_w, op, diffusion_steps(SKIRT_SMOOTH_M, edge), mask=in_skirt)
    gt_w = np.clip(gt_w, 0.0, None)
    gt_w /= gt_w.sum(1, keepdims=True)
    cpose = vitruvian_pose() if canonical_pose is None else np.asarray(canonical_pose, float)
    transforms, cjoints = canonical_transforms(joints, cpose, body.parents)
    canon = lbs_numpy.lbs(clothed, gt_w, transforms[None])[0]
    return ClothedBody(
        garments=tuple(names),
        rest_vertices=clothed,
        faces=faces,
        weights=gt_w,
        body_weights=weights,
        colors=np.clip(colors, 0.0, 1.0),
        cloth=cover,
        hang=hang,
        rest_joints=joints,
        canonical_vertices=canon,
        canonical_normals=vertex_normals(canon, faces),
        canonical_joints=cjoints,
        canonical_pose=cpose,
        edge_length=edge,
        skirt=shape,
    )
