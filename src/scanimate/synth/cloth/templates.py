"""Rest-pose meshes of the simulated garments: tubes hung around the clothed rest body.

Rest space of one body shape (metres, y up, facing +z, left = +x; see
:mod:`scanimate.synth.garments`). A garment is one or two open tubes of ``around`` vertices per
ring, rings every ``spacing`` metres from a top height y_0 down to the hem y_K (anchors such as
"waist+0.0" or "ankle+0.15" resolved on the body's landmarks by :func:`anchor_height`). Ring k
sits around a vertical axis c(y_k) (the pelvis axis for a tube garment; each leg's
hip-knee-ankle line for the two tubes of wide trousers) with radius, in direction phi,

    r_k(phi) = max(r_{k-1}(phi) + tan(flare) (y_{k-1} - y_k),  R_k(phi) + m_k),

R_k the radial extent of the clothed rest body (arms left out) in a 3 cm band around y_k
(:func:`scanimate.synth.skirt.radial_extent`) and m_k the margin, growing linearly from
``ease`` at the top to ``hem_ease`` at the hem. Leg tubes are also kept 4 mm short of the
body's mid-plane x = c_x on their inner side, so that the two never overlap at rest. The top
``pin_rings`` rings are the pin group (the waistband, held on the body); every other vertex is
left to the solver.

The template also carries (V, 24) skinning weights, a kernel average of the weights of the
nearest clothed body vertices (Gaussian in the distance beyond the nearest, 4 cm): they only
move the pinned rings and give the solver its starting shape, they are not ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pykdtree.kdtree import KDTree

from scanimate.errors import ConfigError
from scanimate.synth import garments as G
from scanimate.synth import skirt as K


@dataclass(frozen=True)
class ClothSpec:
    """One simulated garment type.

    Attributes:
        name: registry key (the ``--garments`` name).
        kind: "tube" (one tube around the pelvis axis) or "legs" (one tube per leg).
        top, hem: anchors of the top ring and the hem, see :func:`anchor_height`.
        ease, hem_ease: margin over the clothed body at the top and at the hem, metres.
        flare_degrees: the smallest outward slope of the tube wall.
        pattern: "dots" (polka dots) or "stripes" (horizontal bands).
        around: vertices per ring; spacing: ring spacing, metres.
        underlayer: formula garments worn under it (:data:`scanimate.synth.garments.GARMENTS`).
        pin_rings: rings from the top that are pinned.
    """

    name: str
    kind: str
    top: str
    hem: str
    ease: float
    hem_ease: float
    flare_degrees: float
    pattern: str
    around: int
    spacing: float
    underlayer: tuple[str, ...] = ()
    pin_rings: int = 2


CLOTH_GARMENTS: dict[str, ClothSpec] = {
    "dress": ClothSpec("dress", "tube", top="chest-0.04", hem="ankle+0.16", ease=0.012,
                       hem_ease=0.07, flare_degrees=12.0, pattern="dots", around=88,
                       spacing=0.022),
    "cloth_skirt": ClothSpec("cloth_skirt", "tube", top="waist+0.0", hem="knee-0.06",
                             ease=0.010, hem_ease=0.06, flare_degrees=14.0, pattern="dots",
                             around=88, spacing=0.02),
    "wide_trousers": ClothSpec("wide_trousers", "legs", top="crotch-0.04", hem="ankle+0.03",
                               ease=0.012, hem_ease=0.05, flare_degrees=4.0, pattern="stripes",
                               around=44, spacing=0.022, underlayer=("shorts",)),
}
"""The simulated garments; each is worn with at most one formula top."""


@dataclass
class ClothTemplate:
    """A garment mesh in the rest pose. ``V`` vertices, ``F`` faces, metres.

    Attributes:
        name: the garment.
        vertices: (V, 3) rest positions.
        faces: (F, 3) int64, counter-clockwise seen from outside.
        pin: (P,) int64 indices of the pinned vertices.
        weights: (V, 24) skinning weights that carry the pins (not ground truth).
        colors: (V, 3) RGB in [0, 1].
        edge_length: mean edge length, metres.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    pin: np.ndarray
    weights: np.ndarray
    colors: np.ndarray
    edge_length: float


def is_cloth(name: str) -> bool:
    """True for the names of :data:`CLOTH_GARMENTS`."""
    return name in CLOTH_GARMENTS


def split_garments(names: list[str] | tuple[str, ...]) -> tuple[list[str], str | None]:
    """(formula garments to build, including the cloth garment's underlayer; the cloth garment).

    Raises:
        ConfigError: two simulated garments, or a simulated one with a formula bottom.
    """
    cloth = [n for n in names if is_cloth(n)]
    if not cloth:
        return list(names), None
    if len(cloth) > 1:
        raise ConfigError(f"at most one simulated garment, got {', '.join(cloth)}")
    formula = [n for n in names if not is_cloth(n)]
    bottoms = [n for n in formula if n in G.GARMENTS and G.GARMENTS[n].layer == "bottom"]
    if bottoms:
        raise ConfigError(f"{cloth[0]} is a bottom garment: drop {', '.join(bottoms)}")
    return formula + list(CLOTH_GARMENTS[cloth[0]].underlayer), cloth[0]


def anchor_height(text: str, lm: G.Landmarks) -> float:
    """Rest height (metres) of an anchor "NAME+D" / "NAME-D", NAME one of crotch, knee,
    ankle, waist, chest."""
    name, plus, offset = text.partition("+")
    sign = 1.0
    if not plus:
        name, minus, offset = text.partition("-")
        sign = -1.0 if minus else 1.0
    offset = offset or "0"
    base = {"crotch": lm.crotch, "knee": lm.knee, "ankle": lm.ankle, "waist": lm.waist,
            "chest": lm.chest}[name]
    return base + sign * float(offset)


def _axis(lm: G.Landmarks, side: int | None, y: float) -> np.ndarray:
    """(2,) (x, z) of the tube axis at height y: the pelvis, or leg ``side``'s joint line."""
    if side is None:
        return lm.centre
    hip, knee, ankle = lm.legs[side]
    ys = [ankle[1], knee[1], hip[1]]
    return np.array([np.interp(y, ys, [ankle[0], knee[0], hip[0]]),
                     np.interp(y, ys, [ankle[2], knee[2], hip[2]])])


def tube_mesh(rings: np.ndarray, first: int = 0) -> np.ndarray:
    """(2 (K-1) M, 3) faces of K rings of M vertices (ring-major), indices from ``first``."""
    k, m = rings.shape[:2]
    idx = first + np.arange(k * m).reshape(k, m)
    a, d = idx[:-1], idx[1:]
    b, c = np.roll(a, -1, axis=1), np.roll(d, -1, axis=1)
    return np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                           np.stack([a, c, d], -1).reshape(-1, 3)]).astype(np.int64)


def _rings(spec: ClothSpec, body: np.ndarray, lm: G.Landmarks, side: int | None) -> np.ndarray:
    """(K, M, 3) ring vertices of one tube around the axis of ``side`` (None: pelvis)."""
    y_top, y_hem = anchor_height(spec.top, lm), anchor_height(spec.hem, lm)
    if not y_top > y_hem + 2 * spec.spacing:
        raise ConfigError(f"{spec.name}: the hem is not below the top on this body")
    n = max(3, int(np.ceil((y_top - y_hem) / spec.spacing)) + 1)
    heights = np.linspace(y_top, y_hem, n)
    phi = np.linspace(-np.pi, np.pi, spec.around, endpoint=False)
    if side is not None:  # this leg's half of the body only
        body = body[(body[:, 0] - lm.centre[0]) * (1 if side == 0 else -1) > 0]
    flare = np.tan(np.deg2rad(spec.flare_degrees))
    r_prev, rings = None, []
    for k, y in enumerate(heights):
        axis = _axis(lm, side, y)
        band = body[np.abs(body[:, 1] - y) < 0.015]
        margin = spec.ease + (spec.hem_ease - spec.ease) * k / (n - 1)
        r = K.radial_extent(band, axis, phi) + margin
        if r_prev is not None:
            r = np.maximum(r, r_prev + flare * (heights[k - 1] - y))
        if side is not None:  # stop 4 mm short of the mid-plane on the inner side
            inward = np.cos(phi) * (1 if side == 0 else -1) < 0
            room = (np.abs(axis[0] - lm.centre[0]) - 0.004) / np.maximum(np.abs(np.cos(phi)),
                                                                          1e-6)
            r = np.where(inward, np.minimum(r, room), r)
        rings.append(np.stack([axis[0] + r * np.cos(phi), np.full_like(r, y),
                               axis[1] + r * np.sin(phi)], axis=1))
        r_prev = r
    return np.stack(rings)


def _colors(spec: ClothSpec, vertices: np.ndarray, lm: G.Landmarks, palette) -> np.ndarray:
    if spec.pattern == "dots":
        return K.dots_colors(vertices, lm.centre, palette)
    base, accent = (np.asarray(c, dtype=np.float64) for c in palette)
    band = (np.sin(2 * np.pi * vertices[:, 1] / 0.09) > 0.55)[:, None]
    return np.where(band, accent, base)


def carry_weights(points: np.ndarray, body: np.ndarray, weights: np.ndarray,
                  k: int = 16, width: float = 0.04) -> np.ndarray:
    """(N, 24) kernel average of the (V, 24) ``weights`` of the ``k`` nearest of ``body``
    (V, 3) to ``points`` (N, 3); Gaussian of ``width`` metres beyond the nearest distance."""
    dist, idx = KDTree(body).query(points, k=k)
    kern = np.exp(-((dist - dist[:, :1]) ** 2) / (2 * width**2))
    out = np.einsum("nk,nkj->nj", kern / kern.sum(1, keepdims=True), weights[idx])
    return out / out.sum(1, keepdims=True)


def build_template(name: str, rest_vertices: np.ndarray, body_weights: np.ndarray,
                   weights: np.ndarray, rest_joints: np.ndarray, seed: int) -> ClothTemplate:
    """The rest-pose mesh of cloth garment ``name`` around a clothed rest body.

    Args:
        rest_vertices: (V, 3) the clothed rest surface (formula garments on), metres.
        body_weights: (V, 24) the body's own weights there (decide what is arm).
        weights: (V, 24) the clothed surface's skinning weights (carried to the pins).
        rest_joints: (24, 3).
        seed: draws the colours.
    """
    spec = CLOTH_GARMENTS[name]
    lm = G.landmarks(rest_vertices, body_weights, rest_joints)
    trunk = rest_vertices[G.armness(body_weights) < 0.5]
    sides = [None] if spec.kind == "tube" else [0, 1]
    parts, faces, pins, first = [], [], [], 0
    for side in sides:
        rings = _rings(spec, trunk, lm, side)
        tube_f = tube_mesh(rings, first)
        verts = rings.reshape(-1, 3)
        centre = _axis(lm, side, float(rings[0, 0, 1]))
        allv = np.concatenate(parts + [verts]) if parts else verts
        faces.append(K.orient_outwards(allv, tube_f, centre))
        pins.append(first + np.arange(spec.pin_rings * rings.shape[1]))
        parts.append(verts)
        first += len(verts)
    vertices = np.concatenate(parts)
    faces = np.concatenate(faces)
    palette = G.PALETTES["bottom"][int(np.random.default_rng([seed, 0xC107]).integers(4))]
    trunk_w = weights[G.armness(body_weights) < 0.5]
    e = vertices[faces[:, [1, 2, 0]]] - vertices[faces]
    return ClothTemplate(
        name=name, vertices=vertices, faces=faces, pin=np.concatenate(pins).astype(np.int64),
        weights=carry_weights(vertices, trunk, trunk_w),
        colors=np.clip(_colors(spec, vertices, lm, palette), 0.0, 1.0),
        edge_length=float(np.linalg.norm(e, axis=-1).mean()),
    )
