"""Colour ramps for error heat maps (no matplotlib), and a colour bar.

A ramp is an (S, 3) array of sRGB stops in [0, 1], spaced evenly over [vmin, vmax];
:func:`colormap` interpolates linearly between them. Every error colouring in scanimate goes
through :func:`colormap` with one of the ramps below.
"""

from __future__ import annotations

import numpy as np

# viridis sampled at 0, 0.25, 0.5, 0.75, 1: the render command's error views
VIRIDIS = np.array([
    [0.267, 0.005, 0.329],
    [0.229, 0.322, 0.546],
    [0.128, 0.567, 0.551],
    [0.369, 0.789, 0.383],
    [0.993, 0.906, 0.144],
])

# blue, cyan, green, yellow, red: the evaluation's error pictures and videos
HEAT = np.array([
    [0.15, 0.25, 0.85],
    [0.1, 0.7, 0.9],
    [0.2, 0.8, 0.3],
    [0.95, 0.85, 0.1],
    [0.85, 0.1, 0.1],
])

# blue, yellow, red: the canonicalisation error picture
BLUE_YELLOW_RED = np.array([
    [0.2, 0.35, 0.9],
    [0.95, 0.85, 0.2],
    [0.85, 0.1, 0.1],
])


def colormap(values: np.ndarray, vmax: float, vmin: float = 0.0,
             stops: np.ndarray = VIRIDIS) -> np.ndarray:
    """Map values to colours by linear interpolation between ``stops``.

    Args:
        values: (N,) values in any unit (e.g. errors in metres or mm); NaN maps to grey (0.5).
        vmax, vmin: the values mapped to the last and first stop (clipped outside), in the
            unit of ``values``.
        stops: (S, 3) colours in [0, 1], S >= 2, placed at vmin + k (vmax - vmin) / (S - 1).

    Returns:
        (N, 3) float64 colours in [0, 1].
    """
    values = np.asarray(values, dtype=np.float64)
    t = np.clip((values - vmin) / max(vmax - vmin, 1e-12), 0.0, 1.0)
    t = np.nan_to_num(t, nan=0.0)
    pos = t * (len(stops) - 1)
    lo = np.minimum(np.floor(pos).astype(int), len(stops) - 2)
    frac = (pos - lo)[:, None]
    out = stops[lo] * (1 - frac) + stops[lo + 1] * frac
    out[np.isnan(values)] = 0.5
    return out


def draw_colorbar(image: np.ndarray, vmax: float, unit_scale: float = 100.0,
                  unit: str = "cm") -> np.ndarray:
    """A copy of an (H, W, 3) uint8 image with a vertical colour bar at its right edge.

    The bar runs from 0 (bottom) to ``vmax`` (top), labelled in ``unit`` (``vmax *
    unit_scale``).
    """
    from PIL import Image, ImageDraw

    h, w = image.shape[:2]
    out = np.array(image, copy=True)
    bar_h, bar_w = max(h // 3, 8), max(w // 40, 6)
    x0, y0 = w - bar_w - 8, h - bar_h - 20
    ramp = colormap(np.linspace(vmax, 0.0, bar_h), vmax)
    out[y0:y0 + bar_h, x0:x0 + bar_w] = np.round(ramp * 255).astype(np.uint8)[:, None]
    canvas = Image.fromarray(out)
    draw = ImageDraw.Draw(canvas)
    top = f"{vmax * unit_scale:g} {unit}"
    width = draw.textlength(top)
    draw.text((max(x0 + bar_w - width, 0), y0 - 12), top, fill=(20, 20, 20))
    draw.text((x0, y0 + bar_h + 3), "0", fill=(20, 20, 20))
    return np.asarray(canvas)
