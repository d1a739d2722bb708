"""The numpy renderer: z-buffered triangles with Lambert shading, contact sheets, PNG files.

No OpenGL: :mod:`scanimate.render.offscreen` falls back to :func:`render` when pyrender cannot
run, and the pictures of the synthetic subject, training and evaluation use it directly.

Each mesh is seen by an orthographic camera on a horizontal circle around it (``yaw`` radians
about +y; yaw 0 looks along -z at the body's front), y up. Triangles are rasterised
(vectorised over triangles) into a z-buffer; the nearest fragment per pixel wins and is shaded
``colour * (ambient + (1 - ambient) max(0, n . l))``. Back-facing samples (the inside of a
hole's rim) are drawn dark grey, so holes read as gaps or dark patches.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from scanimate.mesh.normals import vertex_normals
from scanimate.utils.io import atomic_write_bytes

BACKGROUND = (245, 245, 245)
"""RGB (0..255) behind the rendered meshes, of both renderers (this one and the offscreen
OpenGL one, :mod:`scanimate.render.offscreen`)."""
LIGHT = np.array([0.35, 0.55, 0.75])


def _fragments(u: np.ndarray, v: np.ndarray, faces: np.ndarray, width: int, height: int):
    """Pixels covered by each triangle, vectorised by bounding-box size class.

    Args:
        u, v: (V,) float pixel coordinates of the vertices; faces: (F, 3).

    Returns:
        face: (P,) face index per fragment; pix: (P,) flat pixel index; bary: (P, 3).
    """
    out_f, out_p, out_b = [], [], []
    tu, tv = u[faces], v[faces]
    lo_u, lo_v = np.floor(tu.min(1)).astype(np.int64), np.floor(tv.min(1)).astype(np.int64)
    span = np.maximum(np.ceil(tu.max(1)) - lo_u, np.ceil(tv.max(1)) - lo_v).astype(np.int64) + 1
    size = 2
    while True:
        sel = np.nonzero((span <= size) & (span > size // 2 if size > 2 else span <= size))[0]
        if len(sel):
            gu, gv = np.meshgrid(np.arange(size), np.arange(size))
            pu = lo_u[sel, None] + gu.reshape(1, -1) + 0.5
            pv = lo_v[sel, None] + gv.reshape(1, -1) + 0.5
            a, b, c = (np.stack([tu[sel, k], tv[sel, k]], -1)[:, None] for k in range(3))
            p = np.stack([pu, pv], -1)
            area = _cross(b - a, c - a)
            ok_area = np.abs(area) > 1e-12
            area = np.where(ok_area, area, 1.0)
            w0, w1 = _cross(c - b, p - b) / area, _cross(a - c, p - c) / area
            w2 = 1.0 - w0 - w1
            inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0) & ok_area
            inside &= (pu >= 0) & (pu < width) & (pv >= 0) & (pv < height)
            fi, gi = np.nonzero(inside)
            out_f.append(sel[fi])
            out_p.append((pv[fi, gi].astype(np.int64)) * width + pu[fi, gi].astype(np.int64))
            out_b.append(np.stack([w0[fi, gi], w1[fi, gi], w2[fi, gi]], 1))
        if size >= span.max(initial=0):
            break
        size *= 2
    if not out_f:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    return np.concatenate(out_f), np.concatenate(out_p), np.concatenate(out_b)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def render(
    vertices: np.ndarray,
    faces: np.ndarray,
    colors: np.ndarray | None,
    size: tuple[int, int] = (240, 320),
    yaw: float = 0.0,
    bounds: np.ndarray | None = None,
) -> np.ndarray:
    """Render one mesh (z-buffered triangles, interpolated colours and normals).

    Args:
        vertices: (V, 3) positions (any unit); faces: (F, 3); colors: (V, 3) in [0, 1] or None.
        size: (width, height) in pixels.
        yaw: camera azimuth about +y, radians.
        bounds: (2, 3) box to frame (default: the mesh's own); framing keeps the aspect ratio.

    Returns:
        (height, width, 3) uint8 image.
    """
    width, height = size
    image = np.empty((height, width, 3), dtype=np.uint8)
    image[:] = BACKGROUND
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not len(vertices) or not len(faces):
        return image
    cols = np.full((len(vertices), 3), 0.7) if colors is None else np.asarray(colors, float)
    normals = vertex_normals(vertices, faces)
    lo, hi = (vertices.min(0), vertices.max(0)) if bounds is None else bounds
    centre = 0.5 * (lo + hi)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])  # world -> camera
    cam = (vertices - centre) @ rot.T
    cam_n = normals @ rot.T
    radius = np.abs(cam[:, 0]).max() if bounds is None else 0.5 * np.linalg.norm(hi - lo)
    scale = 0.94 * min(width / max(2.0 * radius, 1e-9), height / max(hi[1] - lo[1], 1e-9))
    u = width / 2 + cam[:, 0] * scale
    v = height / 2 - cam[:, 1] * scale
    face, pix, bary = _fragments(u, v, faces, width, height)
    if not len(face):
        return image
    corners = faces[face]
    depth = (cam[corners, 2] * bary).sum(1)
    order = np.lexsort((-depth, pix))  # per pixel: the nearest fragment (larger camera z)
    first = order[np.unique(pix[order], return_index=True)[1]]
    f_c, f_b = corners[first], bary[first][:, :, None]
    n = (cam_n[f_c] * f_b).sum(1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    light = LIGHT / np.linalg.norm(LIGHT)
    shade = 0.35 + 0.65 * np.clip(n @ light, 0.0, 1.0)
    rgb = (cols[f_c] * f_b).sum(1) * shade[:, None]
    rgb = np.where((n[:, 2] > 0)[:, None], rgb, 0.22)  # back faces: dark
    flat = image.reshape(-1, 3)
    flat[pix[first]] = np.round(np.clip(rgb, 0.0, 1.0) * 255).astype(np.uint8)
    return image


def render_body_over_scan(
    scan_vertices: np.ndarray,
    scan_faces: np.ndarray,
    body_vertices: np.ndarray,
    body_faces: np.ndarray,
    size: tuple[int, int] = (240, 320),
    yaw: float = 0.0,
    bounds: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`render` of a body ((V, 3) metres, (F, 3) faces) drawn red together with a scan
    drawn grey, so the body shows where it lies outside the scan; returns (H, W, 3) uint8."""
    verts = np.concatenate([scan_vertices, body_vertices])
    faces = np.concatenate([scan_faces, np.asarray(body_faces) + len(scan_vertices)])
    colors = np.concatenate([np.full((len(scan_vertices), 3), 0.8),
                             np.tile([0.85, 0.2, 0.2], (len(body_vertices), 1))])
    return render(verts, faces, colors, size, yaw, bounds)


def contact_sheet(
    tiles: Sequence[np.ndarray], labels: Sequence[str], columns: int = 4
) -> np.ndarray:
    """Arrange (H, W, 3) tiles in a grid with a label under each; returns an (H', W', 3) image."""
    from PIL import Image, ImageDraw

    h, w = tiles[0].shape[:2]
    rows = (len(tiles) + columns - 1) // columns
    label_h = 14
    sheet = Image.new("RGB", (columns * w, rows * (h + label_h)), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for i, (tile, label) in enumerate(zip(tiles, labels, strict=True)):
        x, y = (i % columns) * w, (i // columns) * (h + label_h)
        sheet.paste(Image.fromarray(tile), (x, y))
        draw.text((x + 4, y + h + 1), label, fill=(20, 20, 20))
    return np.asarray(sheet)


def write_png(path: str | Path, image: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image as PNG, atomically and deterministically."""
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG", optimize=False)
    atomic_write_bytes(path, buffer.getvalue())
