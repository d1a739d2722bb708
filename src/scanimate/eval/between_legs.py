"""The "between the legs" figure of the surface evaluation (docs/method.md#evaluation).

A dress or a skirt that a model tears into two trouser legs loses only the cloth that bridges
the gap between the thighs, a few per cent of the surface, so the mean D_s2m hardly shows it.
This figure scores that cloth alone: the share of the reference surface in the region between
the thighs that lies within ``threshold`` (10 mm) of the predicted surface.

The region, for one pose. ``H_l``, ``H_r`` are the posed hip joints and ``K_l``, ``K_r`` the
posed knee joints (SMPL order: joints 1, 2, 4, 5; :mod:`scanimate.body.skeleton`), the thighs
the segments ``H_l K_l`` and ``H_r K_r``. A point ``p`` of the reference is in the region when
all of these hold (settings of :class:`BetweenLegsRegion`, defaults in brackets):

1. **below the crotch, above the knees**: its projections on the two thighs' lines,
   ``t = (p - H).(K - H) / |K - H|^2`` (0 at the hip, 1 at the knee, not clamped), are both in
   ``(top, bottom)`` [0.25, 1.0]. Heights are measured along the thighs themselves, not along
   the world's up axis, so the region turns and bends with the legs. The crotch of the
   project's bodies (anny24 in its rest pose) lies 0.20-0.23 of the hip-to-knee length below
   the hip joints, hence 0.25.
2. **in the gap between the thighs**: with ``a_l``, ``a_r`` the closest points of the two
   segments to ``p``, ``w = |a_r - a_l|`` and ``e = (a_r - a_l) / w``, its lateral offset
   ``s = (p - a_l).e`` has ``s > r`` and ``w - s > r`` (``r = thigh_radius`` [0.07 m]): ``p``
   lies in the gap between the two thighs taken as cylinders of radius ``r``, or in front of
   or behind that gap, but not in front of or behind a thigh (cloth there covers a thigh, and
   a trouser leg covers it too). The anny24 thigh's inner side lies 0.06-0.10 m from its axis.
3. **near the thighs**: its distance to the line through ``a_l`` and ``a_r``,
   ``sqrt(|p - a_l|^2 - s^2)``, is under ``depth`` [0.20 m], so that nothing far in front of
   or behind the legs counts.
4. **off the skin**: more than ``skin_margin`` [0.03 m] from the posed body surface when one
   is given (the GT meshes of the simulated garments hold the legs under the dress, which is
   skin, not cloth bridging the legs); without a body, more than ``r + skin_margin`` from both
   thigh segments.

The figure (:func:`between_legs`): the reference is given as area-weighted samples
(:func:`sample_reference`, the same seeded points as the other surface figures); the region's
area is the reference's area times the share of the samples in the region; the figure is the
share of the region's samples within ``threshold`` of the prediction
(:func:`scanimate.mesh.distance.closest_points`). Where the reference has less than
``min_area`` [0.002 m^2, 20 cm^2, about a 4.5 cm square] or fewer than ``min_points`` [10]
samples in the region (trousers, tight clothes, a bare body: no cloth between the legs), the
figure is None ("no cloth there"), not a misleading 1.

Units: metres throughout (areas m^2); :meth:`BetweenLegs.to_json` reports the area in cm^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scanimate.mesh.distance import as_points, as_triangle_mesh, closest_points
from scanimate.mesh.normals import face_areas
from scanimate.mesh.sampling import sample_surface

LEFT_HIP, RIGHT_HIP, LEFT_KNEE, RIGHT_KNEE = 1, 2, 4, 5
"""The joints of the thighs (SMPL order, :data:`scanimate.body.skeleton.JOINT_NAMES`)."""
THRESHOLD = 0.010
"""Distance (m) within which a region point counts as met by the prediction: 10 mm."""
MIN_AREA = 0.002
"""Least reference area (m^2) in the region for a figure: 20 cm^2."""
MIN_POINTS = 10
"""Least reference samples in the region for a figure."""
CM2_PER_M2 = 1e4


@dataclass(frozen=True)
class BetweenLegsRegion:
    """The settings of the region between the thighs (the module docstring defines it).

    Attributes:
        top: start of the region below the hips, fraction of the hip-to-knee length (the
            crotch).
        bottom: end of the region, fraction of the hip-to-knee length (1: the knees).
        thigh_radius: lateral half-width of a thigh about its hip-to-knee segment, metres.
        depth: largest distance in front of or behind the thighs' line, metres.
        skin_margin: least distance from the posed body surface (or, without a body, from
            ``thigh_radius`` about the thigh segments), metres.
    """

    top: float = 0.25
    bottom: float = 1.0
    thigh_radius: float = 0.07
    depth: float = 0.20
    skin_margin: float = 0.03

    def to_json(self) -> dict[str, float]:
        return {"top": self.top, "bottom": self.bottom, "thigh_radius_m": self.thigh_radius,
                "depth_m": self.depth, "skin_margin_m": self.skin_margin}


@dataclass(frozen=True)
class BetweenLegs:
    """The figure of one prediction in one pose.

    Attributes:
        share: share in [0, 1] of the region's reference samples within the threshold of the
            prediction; None where the reference has no cloth in the region (under the minimum
            area or sample count).
        area_m2: the reference's area in the region, m^2.
        points: the reference samples in the region.
    """

    share: float | None
    area_m2: float
    points: int

    def to_json(self) -> dict[str, float | int | None]:
        """``{"between_legs": share or None, "between_legs_cm2": area in cm^2,
        "between_legs_points": samples}``, the keys of a frame's figures in the eval JSON."""
        return {"between_legs": self.share, "between_legs_cm2": self.area_m2 * CM2_PER_M2,
                "between_legs_points": self.points}


def sample_reference(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int
                     ) -> tuple[np.ndarray, float]:
    """The reference's ``n`` area-weighted samples (n, 3), metres (those of
    :func:`scanimate.mesh.sampling.sample_surface` with ``seed``: the same points as the other
    surface figures), and its total area, m^2."""
    v, f = as_triangle_mesh(vertices, faces)
    points, _ = sample_surface(v, f, n, seed)
    return points, float(face_areas(v, f).sum())


def _on_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) points, a segment ``a`` -> ``b`` (3,) -> the points' parameters (N,) on its line
    (0 at ``a``, 1 at ``b``, not clamped) and their closest points (N, 3) on the segment."""
    d = b - a
    t = (p - a) @ d / max(float(d @ d), 1e-18)
    return t, a + np.clip(t, 0.0, 1.0)[:, None] * d


def in_region(points: np.ndarray, joints: np.ndarray, body_vertices: np.ndarray | None = None,
              body_faces: np.ndarray | None = None,
              region: BetweenLegsRegion = BetweenLegsRegion()) -> np.ndarray:
    """Which points lie in the region between the thighs (the module docstring's tests 1-4).

    Args:
        points: (N, 3) points, metres, in the space of ``joints``.
        joints: (J, 3) posed joints, J >= 6, SMPL order (hips 1, 2; knees 4, 5), metres.
        body_vertices, body_faces: the posed body surface in the same space ((Vb, 3) metres,
            (Fb, 3)), or None: then the skin is taken as ``region.thigh_radius`` about the thigh
            segments.
        region: the region's settings.

    Returns:
        (N,) bool.

    Raises:
        ValueError: points not (N, 3), joints not (J >= 6, 3), or only one of the body's arrays.
    """
    p = as_points(points)
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim != 2 or j.shape[1] != 3 or len(j) <= RIGHT_KNEE:
        raise ValueError(f"joints must be (J >= 6, 3) in SMPL order, got {j.shape}")
    if (body_vertices is None) != (body_faces is None):
        raise ValueError("give both the body's vertices and faces, or neither")
    t_l, a_l = _on_segment(p, j[LEFT_HIP], j[LEFT_KNEE])
    t_r, a_r = _on_segment(p, j[RIGHT_HIP], j[RIGHT_KNEE])
    gap = a_r - a_l
    w = np.linalg.norm(gap, axis=1)
    s = np.einsum("nd,nd->n", p - a_l, gap) / np.maximum(w, 1e-12)
    off = np.sqrt(np.maximum(np.einsum("nd,nd->n", p - a_l, p - a_l) - s * s, 0.0))
    r = region.thigh_radius
    keep = ((t_l > region.top) & (t_l < region.bottom) & (t_r > region.top)
            & (t_r < region.bottom) & (s > r) & (w - s > r) & (off < region.depth))
    if body_vertices is None:
        far = r + region.skin_margin
        keep &= (np.linalg.norm(p - a_l, axis=1) > far) & (np.linalg.norm(p - a_r, axis=1) > far)
    elif keep.any():
        skin = closest_points(p[keep], body_vertices, body_faces)[0]
        keep[np.flatnonzero(keep)] = skin > region.skin_margin
    return keep


def between_legs(reference_points: np.ndarray, reference_area: float, joints: np.ndarray,
                 pred_vertices: np.ndarray, pred_faces: np.ndarray,
                 body_vertices: np.ndarray | None = None, body_faces: np.ndarray | None = None,
                 threshold: float = THRESHOLD, min_area: float = MIN_AREA,
                 min_points: int = MIN_POINTS,
                 region: BetweenLegsRegion = BetweenLegsRegion()) -> BetweenLegs:
    """The between-the-legs figure of a prediction against a reference in one pose.

    Args:
        reference_points: (N, 3) area-weighted samples of the reference surface, metres
            (:func:`sample_reference`).
        reference_area: the reference's total area, m^2.
        joints: (J >= 6, 3) posed joints of the pose scored, SMPL order, metres.
        pred_vertices, pred_faces: the predicted mesh ((V, 3) metres, (F > 0, 3)).
        body_vertices, body_faces: the posed body surface, or None (:func:`in_region`).
        threshold: distance (m) within which a region point is met by the prediction.
        min_area: least region area (m^2) for a figure; min_points: least region samples.
        region: the region's settings.

    Returns:
        :class:`BetweenLegs`: the share (None: no cloth there), the region's area and samples.
    """
    inside, area, count = region_points(reference_points, reference_area, joints,
                                        body_vertices, body_faces, min_area, min_points,
                                        region)
    if inside is None:
        return BetweenLegs(None, area, count)
    dist = closest_points(inside, pred_vertices, pred_faces)[0]
    return BetweenLegs(float((dist <= threshold).mean()), area, count)


def region_points(reference_points: np.ndarray, reference_area: float, joints: np.ndarray,
                  body_vertices: np.ndarray | None = None, body_faces: np.ndarray | None = None,
                  min_area: float = MIN_AREA, min_points: int = MIN_POINTS,
                  region: BetweenLegsRegion = BetweenLegsRegion()
                  ) -> tuple[np.ndarray | None, float, int]:
    """The reference samples in the region (:func:`between_legs`'s arguments of the same
    names): the (M, 3) samples in it, or None where the reference has less than ``min_area``
    (m^2) or ``min_points`` samples there; the region's area (m^2) and sample count."""
    p = as_points(reference_points, "reference_points")
    inside = in_region(p, joints, body_vertices, body_faces, region)
    count = int(inside.sum())
    area = float(reference_area) * count / max(len(p), 1)
    if count < min_points or area < min_area:
        return None, area, count
    return p[inside], area, count
