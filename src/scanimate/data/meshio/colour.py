"""Vertex colours: the sRGB transfer curve, colour arrays between uint8 and float, and colours
sampled from texture images.

The project's colours are sRGB-encoded floats in [0, 1] (what a PLY viewer shows); glTF's
``COLOR_0`` is linear, so its readers and writers convert with :func:`linear_to_srgb` and
:func:`srgb_to_linear`, the one home of that curve.
"""

from __future__ import annotations

import numpy as np


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] -> linear, the exact piecewise curve (IEC 61966-2-1).

    Args:
        c: array of any shape; values are clipped to [0, 1] first.

    Returns:
        float64 array of the same shape, in [0, 1].
    """
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear values in [0, 1] -> sRGB-encoded (IEC 61966-2-1); inverse of
    :func:`srgb_to_linear`.

    Args:
        c: array of any shape; values are clipped to [0, 1] first.

    Returns:
        float64 array of the same shape, in [0, 1].
    """
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


def colors_to_uint8(colors: np.ndarray) -> np.ndarray:
    """(V, 3) float colours in [0, 1] -> (V, 3) uint8 (rounded, clipped)."""
    return np.round(np.clip(colors, 0.0, 1.0) * 255).astype(np.uint8)


def colors_to_float(colors: np.ndarray) -> np.ndarray:
    """(V, 3|4) uint8 / uint16 / float colours -> (V, 3) float32 RGB in [0, 1].

    Integers are read on a 0..255 scale (0..65535 when a 16-bit value exceeds 255), floats
    as they are unless one exceeds 1 (then on a 0..255 scale); alpha is dropped.

    Raises:
        ValueError: not a (V, 3) or (V, 4) array.
    """
    colors = np.asarray(colors)
    if colors.ndim != 2 or colors.shape[1] not in (3, 4):
        raise ValueError(f"colors must be (V, 3) or (V, 4), got {colors.shape}")
    colors = colors[:, :3]
    if np.issubdtype(colors.dtype, np.integer):
        big = colors.dtype.itemsize >= 2 and colors.size and colors.max() > 255
        out = colors.astype(np.float64) / (65535.0 if big else 255.0)
    else:
        out = colors.astype(np.float64)
        finite = out[np.isfinite(out)]
        if finite.size and finite.max() > 1.0 + 1e-6:  # floats written on a 0..255 scale
            out = out / 255.0
    return np.ascontiguousarray(np.clip(np.nan_to_num(out), 0.0, 1.0), dtype=np.float32)


def image_array(image) -> np.ndarray:
    """A PIL image -> (H, W, 3) float64 RGB in [0, 1] (sRGB values as stored).

    Raises:
        ValueError: an image with no pixels.
    """
    arr = np.asarray(image.convert("RGB"), dtype=np.float64) / 255.0
    if arr.ndim != 3 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError("empty texture image")
    return arr


def sample_texture(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples (N, C) of an (H, W, C) image at (N, 2) UVs.

    OBJ / trimesh convention: u to the right, v up (v = 0 is the image's bottom row); pixel
    centres sit at ((i + 0.5) / W, 1 - (j + 0.5) / H); UVs outside [0, 1] wrap (repeat), and
    between the outermost pixel centres and the border the edge pixels are held (clamp).
    """
    image = np.asarray(image, dtype=np.float64)
    h, w = image.shape[:2]
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    uv = np.where((uv < 0) | (uv > 1), uv - np.floor(uv), uv)
    x = np.clip(uv[:, 0] * w - 0.5, 0.0, w - 1.0)
    y = np.clip((1.0 - uv[:, 1]) * h - 0.5, 0.0, h - 1.0)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    top = image[y0, x0] * (1 - fx) + image[y0, x1] * fx
    bottom = image[y1, x0] * (1 - fx) + image[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def mean_per_vertex(samples: np.ndarray, index: np.ndarray, n: int) -> np.ndarray:
    """(n, C) mean of the finite rows of ``samples`` (S, C) per ``index`` (S,) in [0, n);
    0.5 grey where a vertex has none."""
    ok = np.all(np.isfinite(samples), axis=1)
    count = np.bincount(index[ok], minlength=n).astype(np.float64)
    out = np.stack([np.bincount(index[ok], samples[ok, c], minlength=n)
                    for c in range(samples.shape[1])], axis=1)
    out[count > 0] /= count[count > 0, None]
    out[count == 0] = 0.5
    return out
