"""Garments on the rest (T-pose) body: which vertices they cover, how far they stand off, colours.

Everything here is a pure function of the rest body of one shape: its vertices (V, 3), rest
normals (V, 3), skinning weights (V, 24) and rest joints (24, 3), in metres, y up, facing +z,
left = +x (see :mod:`scanimate.body.skeleton`). In the T-pose the arms lie along +-x and the legs
hang along -y, so garment borders are simple thresholds on y (torso, legs) or on |x| (sleeves).

A garment is a coverage c(v) in [0, 1] (a soft mask with ~1 cm ramps at its borders) and an
offset profile o(v) in metres (the "ease"): tight where the cloth rests on the body, looser
towards the hems. The clothed rest surface is x(v) = v + d(v) n(v) with
d(v) = max_g c_g(v) o_g(v) over the worn garments (tops over bottoms), smoothed afterwards by
the caller. The skirt is not an offset (it bridges the legs): see :mod:`scanimate.synth.skirt`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanimate.body.skeleton import JOINT_INDEX

ARM_JOINTS = [JOINT_INDEX[n] for n in (
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hand", "right_hand")]  # fmt: skip
HEAD_JOINTS = [JOINT_INDEX["head"]]
RAMP = 0.01  # m, width of a garment border


@dataclass(frozen=True)
class GarmentSpec:
    """One garment type.

    Attributes:
        name: registry key.
        layer: "top" (torso/arms) or "bottom" (pelvis/legs).
        ease: offset where the garment is tightest, metres.
        hem_ease: offset at the hem, metres.
        sleeve: sleeve length as a fraction of shoulder -> wrist (tops only).
        hem: where the garment ends: tops: metres above the crotch; bottoms: "knee+0.10"-style
            anchors resolved by :func:`hem_height`.
        pattern: colour pattern name (see :func:`garment_colors`).
    """

    name: str
    layer: str
    ease: float
    hem_ease: float
    sleeve: float = 0.0
    hem: str = ""
    pattern: str = "solid"


GARMENTS: dict[str, GarmentSpec] = {
    "tshirt": GarmentSpec("tshirt", "top", 0.006, 0.028, sleeve=0.42, hem="crotch+0.11",
                          pattern="stripes"),
    "longsleeve": GarmentSpec("longsleeve", "top", 0.006, 0.024, sleeve=0.96,
                              hem="crotch+0.10", pattern="print"),
    "trousers": GarmentSpec("trousers", "bottom", 0.007, 0.032, hem="ankle+0.04",
                            pattern="checks"),
    "shorts": GarmentSpec("shorts", "bottom", 0.007, 0.035, hem="knee+0.12",
                          pattern="sidestripe"),
    "skirt": GarmentSpec("skirt", "bottom", 0.008, 0.045, hem="knee-0.12", pattern="dots"),
}

PALETTES = {
    "skin": [(0.90, 0.72, 0.60), (0.80, 0.60, 0.46), (0.62, 0.44, 0.32), (0.45, 0.31, 0.22)],
    "hair": [(0.16, 0.11, 0.07), (0.35, 0.22, 0.12), (0.08, 0.07, 0.07), (0.62, 0.47, 0.27)],
    "top": [((0.95, 0.95, 0.92), (0.10, 0.20, 0.55)), ((0.85, 0.15, 0.15), (0.98, 0.92, 0.80)),
            ((0.15, 0.50, 0.30), (0.95, 0.85, 0.30)), ((0.30, 0.30, 0.35), (0.95, 0.55, 0.10))],
    "bottom": [((0.15, 0.22, 0.42), (0.55, 0.62, 0.80)), ((0.55, 0.45, 0.30), (0.90, 0.85, 0.70)),
               ((0.18, 0.18, 0.20), (0.75, 0.10, 0.10)), ((0.45, 0.10, 0.25), (0.95, 0.80, 0.85))],
}


@dataclass(frozen=True)
class Landmarks:
    """Heights and widths of one rest body (metres), derived from its joints and vertices."""

    crotch: float
    waist: float
    chest: float
    neck: float
    knee: float
    ankle: float
    head: np.ndarray  # (3,) head joint
    shoulder_x: float
    wrist_x: float
    centre: np.ndarray  # (2,) pelvis joint (x, z)
    floor: float
    legs: np.ndarray  # (2, 3, 3) [left/right] x [hip, knee, ankle] joints


def landmarks(vertices: np.ndarray, weights: np.ndarray, joints: np.ndarray) -> Landmarks:
    """Landmarks of a rest body: (V, 3) vertices, (V, 24) weights, (24, 3) joints, metres."""
    j = {name: joints[i] for name, i in JOINT_INDEX.items()}
    arm = weights[:, ARM_JOINTS].sum(1) > 0.5
    mid = (np.abs(vertices[:, 0] - j["pelvis"][0]) < 0.015) & ~arm
    low = mid & (vertices[:, 1] < j["spine1"][1]) & (vertices[:, 1] > j["left_knee"][1])
    crotch = float(vertices[low, 1].min()) if low.any() else float(j["left_hip"][1] - 0.08)
    legs = np.stack([
        np.stack([j[f"{s}_hip"], j[f"{s}_knee"], j[f"{s}_ankle"]]) for s in ("left", "right")
    ])
    return Landmarks(
        crotch=crotch,
        waist=float(0.5 * (j["pelvis"][1] + j["spine1"][1]) + 0.01),
        chest=float(j["spine3"][1]),
        neck=float(j["neck"][1]),
        knee=float(0.5 * (j["left_knee"][1] + j["right_knee"][1])),
        ankle=float(0.5 * (j["left_ankle"][1] + j["right_ankle"][1])),
        head=np.asarray(j["head"], dtype=np.float64),
        shoulder_x=float(0.5 * (j["left_shoulder"][0] - j["right_shoulder"][0])),
        wrist_x=float(0.5 * (j["left_wrist"][0] - j["right_wrist"][0])),
        centre=np.array([j["pelvis"][0], j["pelvis"][2]], dtype=np.float64),
        floor=float(vertices[:, 1].min()),
        legs=legs.astype(np.float64),
    )


def hem_height(spec: GarmentSpec, lm: Landmarks) -> float:
    """The hem's rest height y (metres) of a garment, from its ``hem`` anchor string."""
    anchor, _, rest = spec.hem.partition("+")
    sign = 1.0
    if not rest:
        anchor, _, rest = spec.hem.partition("-")
        sign = -1.0
    base = {"crotch": lm.crotch, "knee": lm.knee, "ankle": lm.ankle, "waist": lm.waist}[anchor]
    return base + sign * float(rest or 0.0)


def smoothstep(x: np.ndarray) -> np.ndarray:
    """C1 ramp: 0 for x <= 0, 1 for x >= 1, 3x^2 - 2x^3 between."""
    t = np.clip(x, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _up(t: np.ndarray) -> np.ndarray:
    """Soft step: ~0 for t < -RAMP/2, ~1 for t > RAMP/2."""
    return smoothstep(t / RAMP + 0.5)


def armness(weights: np.ndarray) -> np.ndarray:
    """(V,) soft arm membership in [0, 1] from the summed arm-chain weights."""
    return smoothstep((weights[:, ARM_JOINTS].sum(1) - 0.3) / 0.4)


def top_coverage(
    spec: GarmentSpec, vertices: np.ndarray, weights: np.ndarray, lm: Landmarks, hem_y: float
) -> tuple[np.ndarray, np.ndarray]:
    """Coverage (V,) in [0, 1] and offset profile (V,) in metres of a top (t-shirt...)."""
    x, y, z = vertices.T
    arm = armness(weights)
    scoop = 0.05 * smoothstep((z - lm.head[2]) / 0.08)
    torso = _up(y - hem_y) * _up(lm.neck - 0.025 - scoop - y)
    sleeve_len = spec.sleeve * (lm.wrist_x - lm.shoulder_x)
    along = np.abs(x) - lm.shoulder_x
    sleeve = _up(sleeve_len - along)
    cover = (1.0 - arm) * torso + arm * sleeve
    s_torso = np.clip((lm.chest - y) / max(lm.chest - hem_y, 1e-3), 0.0, 1.0) ** 1.5
    s_arm = np.clip(along / max(sleeve_len, 1e-3), 0.0, 1.0)
    off_torso = spec.ease + (spec.hem_ease - spec.ease) * s_torso
    off_arm = spec.ease + 0.6 * (spec.hem_ease - spec.ease) * s_arm
    return cover, (1.0 - arm) * off_torso + arm * off_arm


def bottom_coverage(
    spec: GarmentSpec, vertices: np.ndarray, weights: np.ndarray, lm: Landmarks, hem_y: float
) -> tuple[np.ndarray, np.ndarray]:
    """Coverage (V,) and offset profile (V,) in metres of trousers or shorts."""
    y = vertices[:, 1]
    arm = armness(weights)
    cover = (1.0 - arm) * _up(lm.waist - y) * _up(y - hem_y)
    s = np.clip((lm.crotch - y) / max(lm.crotch - hem_y, 1e-3), 0.0, 1.0) ** 1.2
    waistband = 0.6 * spec.ease
    above = np.clip((y - lm.crotch) / max(lm.waist - lm.crotch, 1e-3), 0.0, 1.0)
    offset = spec.ease + (spec.hem_ease - spec.ease) * s
    offset = np.where(y > lm.crotch, spec.ease + (waistband - spec.ease) * above, offset)
    return cover, offset


def wrinkle_field(points: np.ndarray, rng: np.random.Generator, amplitude: float) -> np.ndarray:
    """A smooth random scalar field (N,) in metres: a sum of 6 plane waves, wavelengths 8-20 cm.

    Gives each garment a few static (pose-independent) undulations.
    """
    n = 6
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    k = 2.0 * np.pi / rng.uniform(0.08, 0.20, size=n)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=n)
    waves = np.sin(points @ (dirs * k[:, None]).T + phase)
    return amplitude * waves.sum(1) / np.sqrt(n / 2.0)


def leg_frame(vertices: np.ndarray, lm: Landmarks) -> tuple[np.ndarray, np.ndarray]:
    """Angle (V,) around the nearer leg's axis (0 = outwards, radians) and side (V,) +1/-1."""
    side = np.where(vertices[:, 0] >= lm.centre[0], 0, 1)
    y = vertices[:, 1]
    axis = np.zeros((len(vertices), 2))
    for s in (0, 1):
        hip, knee, ankle = lm.legs[s]
        ys = [ankle[1], knee[1], hip[1]]
        for c, comp in enumerate((0, 2)):
            vals = [ankle[comp], knee[comp], hip[comp]]
            axis[side == s, c] = np.interp(y[side == s], ys, vals)
    dx = (vertices[:, 0] - axis[:, 0]) * np.where(side == 0, 1.0, -1.0)
    dz = vertices[:, 2] - axis[:, 1]
    return np.arctan2(dz, dx), np.where(side == 0, 1.0, -1.0)


def pattern_colors(
    pattern: str,
    vertices: np.ndarray,
    normals: np.ndarray,
    lm: Landmarks,
    colors: tuple[tuple[float, float, float], tuple[float, float, float]],
) -> np.ndarray:
    """(V, 3) RGB in [0, 1] of a garment pattern evaluated at rest positions (metres)."""
    base, accent = (np.asarray(c, dtype=np.float64) for c in colors)
    x, y, z = vertices.T
    if pattern == "stripes":  # horizontal on the torso, rings on the sleeves
        coord = np.where(np.abs(x) > lm.shoulder_x + 0.02, np.abs(x), y)
        mix = (np.sin(2 * np.pi * coord / 0.07) > 0.25).astype(float)
    elif pattern == "print":  # solid with a ring and a diamond on the chest
        cx, cy = lm.centre[0], lm.chest - 0.03
        front = smoothstep((normals[:, 2] - 0.3) / 0.3) * (z > lm.head[2] - 0.02)
        r = np.hypot(x - cx, y - cy)
        ring = (np.abs(r - 0.065) < 0.012) | (np.abs(x - cx) + np.abs(y - cy) < 0.035)
        mix = ring * front
    elif pattern == "checks":  # a 3D checkerboard of 5 cm cells, two tones
        cells = np.floor(vertices / 0.05).astype(np.int64).sum(1)
        mix = 0.45 * (cells % 2)
    elif pattern == "sidestripe":
        angle, _ = leg_frame(vertices, lm)
        mix = (np.abs(angle) < 0.35).astype(float)
    else:
        mix = np.zeros(len(vertices))
    return (1.0 - mix)[:, None] * base + mix[:, None] * accent


def skin_colors(
    vertices: np.ndarray, weights: np.ndarray, lm: Landmarks, skin: np.ndarray, hair: np.ndarray
) -> np.ndarray:
    """(V, 3) colours of the unclothed body: skin, hair on the scalp, dark shoes on the feet."""
    x, y, z = vertices.T
    out = np.tile(np.asarray(skin, dtype=np.float64), (len(vertices), 1))
    head = weights[:, HEAD_JOINTS].sum(1) > 0.5
    scalp = head & ((y > lm.head[1] + 0.075) | ((z < lm.head[2] - 0.035) & (y > lm.head[1] - 0.03)))
    out[scalp] = hair
    shoe = y < lm.ankle - 0.015
    out[shoe] = (0.22, 0.22, 0.25)
    out[shoe & (y < lm.floor + 0.015)] = (0.92, 0.92, 0.92)
    return out


def check_garments(names: list[str]) -> list[str]:
    """Validate a garment list: known names, at most one top and one bottom. Returns it."""
    from scanimate.errors import ConfigError

    for name in names:
        if name not in GARMENTS:
            raise ConfigError(f"unknown garment {name!r}; choose from {', '.join(GARMENTS)}")
    for layer in ("top", "bottom"):
        worn = [n for n in names if GARMENTS[n].layer == layer]
        if len(worn) > 1:
            raise ConfigError(f"at most one {layer} garment, got {', '.join(worn)}")
    return list(names)
