"""A texture atlas baked from the colour field, for tools that ignore vertex colours.

Every triangle gets its own square cell of ``texels`` x ``texels`` pixels in a grid: its three
corners are placed at (m, m), (c - m, m), (m, c - m) inside the cell (c = ``texels``, m = one
texel), so bilinear filtering never reads another triangle's cell. Each texel centre p (pixel
coordinates) has barycentric coordinates b with respect to its cell's triangle; b is clamped to
the triangle (negative parts set to 0, renormalised), so the texels outside the triangle repeat
its nearest colours (a built-in dilation). The texel's colour is the colour function at the 3D
point b . (v0, v1, v2), or the barycentric blend of the vertex colours when no function is given.

UV convention (glTF): u = x / W, v = y / H with y the image row counted from the top.
The mesh must be split at the atlas seams: every face gets three vertices of its own
(``source`` gives the original vertex of each), so the file has 3F vertices.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass
class TextureAtlas:
    """A baked atlas.

    Attributes:
        source: (3F,) int64 original vertex of each split vertex.
        faces: (F, 3) int64 faces over the split vertices (face f uses 3f, 3f + 1, 3f + 2).
        uvs: (3F, 2) float64 texture coordinates in [0, 1] (glTF convention, v down).
        image: (H, W, 3) uint8 sRGB image.
    """

    source: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray
    image: np.ndarray

    def png(self) -> bytes:
        """The image encoded as PNG."""
        from PIL import Image

        buffer = io.BytesIO()
        Image.fromarray(self.image).save(buffer, format="PNG")
        return buffer.getvalue()


def bake_atlas(
    vertices: np.ndarray,
    faces: np.ndarray,
    colors: np.ndarray | None = None,
    color_fn: Callable[[np.ndarray], np.ndarray] | None = None,
    texels: int = 8,
    chunk: int = 65536,
) -> TextureAtlas:
    """Bake a per-triangle atlas (see the module docstring).

    Args:
        vertices: (V, 3) the points ``color_fn`` is evaluated in (e.g. canonical space), metres.
        faces: (F, 3) triangles.
        colors: (V, 3) sRGB vertex colours in [0, 1], used when ``color_fn`` is None.
        color_fn: points (M, 3) float32 -> (M, 3) sRGB colours in [0, 1] (the colour field).
        texels: cell size in pixels (>= 4).
        chunk: points per ``color_fn`` call.

    Returns:
        the atlas; the image is about sqrt(F) * ``texels`` pixels square.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if texels < 4:
        raise ValueError(f"texels must be >= 4, got {texels}")
    if not len(faces):
        raise ValueError("cannot bake an atlas for a mesh without faces")
    if color_fn is None and colors is None:
        raise ValueError("bake_atlas needs vertex colours or a colour function")
    n = len(faces)
    cols = int(np.ceil(np.sqrt(n)))
    rows = int(np.ceil(n / cols))
    width, height = cols * texels, rows * texels
    cell = np.stack([np.arange(n) % cols, np.arange(n) // cols], axis=1) * texels  # (F, 2) x, y
    m, c = 1.0, float(texels)
    corners = np.array([[m, m], [c - m, m], [m, c - m]])  # (3, 2) in the cell, pixels
    uv_pixels = cell[:, None, :] + corners[None]  # (F, 3, 2)
    uvs = (uv_pixels / np.array([width, height])).reshape(-1, 2)
    # barycentrics of the texel centres, the same for every cell
    centres = np.stack(np.meshgrid(np.arange(texels) + 0.5, np.arange(texels) + 0.5,
                                   indexing="xy"), axis=-1).reshape(-1, 2)  # (T, 2) x, y
    a = (centres[:, 0] - m) / (c - 2 * m)
    b = (centres[:, 1] - m) / (c - 2 * m)
    bary = np.clip(np.stack([1.0 - a - b, a, b], axis=1), 0.0, None)
    bary /= bary.sum(1, keepdims=True)  # (T, 3)
    tri = vertices[faces]  # (F, 3, 3)
    if color_fn is not None:
        points = np.einsum("tk,fkd->ftd", bary, tri).reshape(-1, 3).astype(np.float32)
        values = np.concatenate([np.asarray(color_fn(points[s:s + chunk]), dtype=np.float64)
                                 for s in range(0, len(points), chunk)])
    else:
        vc = np.asarray(colors, dtype=np.float64)[:, :3][faces]  # (F, 3, 3)
        values = np.einsum("tk,fkd->ftd", bary, vc).reshape(-1, 3)
    texel_colors = values.reshape(n, texels, texels, 3)  # (F, row, col, 3)
    image = np.zeros((height, width, 3), dtype=np.uint8)
    tiles = np.round(np.clip(texel_colors, 0.0, 1.0) * 255).astype(np.uint8)
    grid = np.zeros((rows * cols, texels, texels, 3), dtype=np.uint8)
    grid[:n] = tiles
    image[:] = grid.reshape(rows, cols, texels, texels, 3).transpose(0, 2, 1, 3, 4).reshape(
        height, width, 3)
    split_faces = np.arange(3 * n, dtype=np.int64).reshape(n, 3)
    return TextureAtlas(faces.reshape(-1).copy(), split_faces, uvs, image)


def sample_atlas(atlas: TextureAtlas, uvs: np.ndarray) -> np.ndarray:
    """(M, 2) texture coordinates -> (M, 3) colours in [0, 1], bilinear between texel centres
    (what a renderer's linear filter does; for tests)."""
    image = atlas.image.astype(np.float64) / 255.0
    height, width = image.shape[:2]
    x = np.clip(np.asarray(uvs)[:, 0] * width - 0.5, 0, width - 1)
    y = np.clip(np.asarray(uvs)[:, 1] * height - 0.5, 0, height - 1)
    x0, y0 = np.minimum(x.astype(int), width - 2), np.minimum(y.astype(int), height - 2)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    top = image[y0, x0] * (1 - fx) + image[y0, x0 + 1] * fx
    bottom = image[y0 + 1, x0] * (1 - fx) + image[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy
