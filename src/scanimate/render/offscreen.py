"""Headless mesh rendering: pyrender over EGL or OSMesa, with a numpy fallback.

Conventions (those of the body models): y up, the subject faces +z. The camera sits on a sphere
around the framed box's centre: ``yaw`` (radians) turns it about +y and ``elevation`` (radians)
raises it, so ``yaw = elevation = 0`` puts it in front of the subject (on +z) looking along -z,
and ``yaw = pi / 2`` looks at the subject's left side (+x). A directional light follows the
camera (tilted a little up and to the left so that shapes read), and vertex colours are shaded
so that a surface facing the light comes out close to its own colour.

Backends, tried in order on the first call and then kept for the process:
  1. pyrender with ``PYOPENGL_PLATFORM=egl`` (or the platform the environment already names),
  2. pyrender with ``PYOPENGL_PLATFORM=osmesa``,
  3. :func:`scanimate.render.raster.render`, a numpy rasteriser (orthographic; a one-line
     warning is logged when it is used because OpenGL is unavailable).

``SCANIMATE_RENDER_BACKEND=numpy`` (or ``pyrender``) forces a backend. On Debian the OpenGL
backends need ``apt-get install -y libegl1 libgl1 libosmesa6``, ``pip install pyrender`` and
then ``pip install -U pyopengl`` (pyrender pins PyOpenGL 3.1.0, with which OSMesa fails).
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import os
import sys
import time
from collections.abc import Sequence

import numpy as np

from scanimate.mesh.normals import vertex_normals
from scanimate.render.raster import BACKGROUND

log = logging.getLogger(__name__)

GREY = (0.7, 0.7, 0.7)
YFOV = math.radians(30.0)  # perspective camera's vertical field of view
AMBIENT = 0.3  # linear ambient light; the directional light brings a facing surface to ~1
LIGHT_TILT = (math.radians(18.0), math.radians(14.0))  # light above / left of the camera
MARGIN = 1.06  # framing margin around the box

_STATE: dict = {"backend": None, "renderer": None, "size": None, "platform": None}


# ------------------------------------------------------------------------------- camera
def frame_box(bounds: np.ndarray, elevation: float = 0.0) -> tuple[np.ndarray, float, float]:
    """Yaw-invariant framing of a box.

    Args:
        bounds: (2, 3) [min, max] corners.
        elevation: camera elevation, radians.

    Returns:
        centre (3,), half_height (projected half extent along the image's vertical axis) and
        radius (the box's horizontal radius about the vertical axis through its centre), in the
        units of ``bounds``. Any yaw sees the box inside ``[-radius, radius] x
        [-half_height, half_height]`` (up to perspective).
    """
    lo, hi = np.asarray(bounds, dtype=np.float64)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * float(np.hypot(hi[0] - lo[0], hi[2] - lo[2]))
    half_y = 0.5 * float(hi[1] - lo[1])
    half_height = half_y * abs(math.cos(elevation)) + radius * abs(math.sin(elevation))
    return centre, max(half_height, 1e-9), max(radius, 1e-9)


def camera_rotation(yaw: float, elevation: float) -> np.ndarray:
    """(3, 3) camera-to-world rotation; columns are the camera's x (right), y (up), z (back)."""
    cy, sy, ce, se = math.cos(yaw), math.sin(yaw), math.cos(elevation), math.sin(elevation)
    back = np.array([sy * ce, se, cy * ce])  # from the target towards the camera
    right = np.array([cy, 0.0, -sy])
    up = np.cross(back, right)
    return np.stack([right, up, back], axis=1)


def _fit_distance(half_height: float, radius: float, aspect: float) -> float:
    """Distance of a perspective camera that frames the yaw-invariant cylinder of a box."""
    tan_y = math.tan(YFOV / 2)
    tan_x = tan_y * aspect
    return radius + MARGIN * max(half_height / tan_y, radius / tan_x)


# ------------------------------------------------------------------------------ backends
def _purge_opengl_modules() -> None:
    """Forget imported PyOpenGL / pyrender modules so another platform can be tried."""
    for name in list(sys.modules):
        if name.split(".")[0] in ("OpenGL", "pyrender"):
            del sys.modules[name]


def _try_pyrender(width: int, height: int):
    """An ``OffscreenRenderer`` of the given size on the first platform that works, or None."""
    named = os.environ.get("PYOPENGL_PLATFORM")
    platforms = [named] if named else []
    platforms += [p for p in ("egl", "osmesa") if p not in platforms]
    errors = []
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # its INFO lines are noise here
    for platform in platforms:
        if _STATE["platform"] not in (None, platform):
            _purge_opengl_modules()
        os.environ["PYOPENGL_PLATFORM"] = platform
        _STATE["platform"] = platform
        try:
            import pyrender

            renderer = pyrender.OffscreenRenderer(width, height)
            probe = pyrender.Scene()
            probe.add(pyrender.PerspectiveCamera(yfov=YFOV))
            renderer.render(probe)  # make sure the context really draws
            log.debug("rendering with pyrender over %s", platform)
            return renderer
        except Exception as exc:  # noqa: BLE001 - any failure means "try the next one"
            errors.append(f"{platform}: {type(exc).__name__}: {exc}".splitlines()[0])
    log.warning("scanimate.render: no OpenGL (%s); using the slower numpy rasteriser",
                "; ".join(errors)[:300])
    return None


def backend() -> str:
    """The backend in use ("pyrender" or "numpy"), resolving it on first use."""
    if os.environ.get("SCANIMATE_RENDER_BACKEND", "auto").lower() == "numpy":
        return "numpy"
    if _STATE["backend"] is None:
        _renderer((64, 64))
    return _STATE["backend"]


def _renderer(size: tuple[int, int]):
    """The cached pyrender ``OffscreenRenderer`` for ``size`` (W, H), or None for numpy."""
    forced = os.environ.get("SCANIMATE_RENDER_BACKEND", "auto").lower()
    if forced == "numpy":
        return None
    if _STATE["backend"] == "numpy" and forced != "pyrender":
        return None
    renderer = _STATE["renderer"]
    if renderer is not None and _STATE["size"] == tuple(size):
        return renderer
    if renderer is not None:
        renderer.viewport_width, renderer.viewport_height = size
        _STATE["size"] = tuple(size)
        return renderer
    renderer = _try_pyrender(*size)
    if renderer is None:
        if forced == "pyrender":
            raise RuntimeError("SCANIMATE_RENDER_BACKEND=pyrender but no OpenGL platform works")
        _STATE["backend"] = "numpy"
        return None
    _STATE.update(backend="pyrender", renderer=renderer, size=tuple(size))
    if not _STATE.get("atexit"):
        atexit.register(_close_quietly)
        _STATE["atexit"] = True
    return renderer


def close() -> None:
    """Release the OpenGL context (a later render creates a new one)."""
    renderer = _STATE["renderer"]
    if renderer is not None:
        renderer.delete()
    _STATE.update(renderer=None, size=None, backend=None)


def _close_quietly() -> None:
    with contextlib.suppress(Exception):
        close()


# ------------------------------------------------------------------------------- render
def render_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    colors: np.ndarray | None = None,
    size: tuple[int, int] = (256, 256),
    yaw: float = 0.0,
    elevation: float = 0.0,
    distance: float | None = None,
    bounds: np.ndarray | None = None,
    projection: str = "perspective",
) -> np.ndarray:
    """Render one mesh, shaded, on a light grey background.

    Args:
        vertices: (V, 3) positions (metres or any unit); faces: (F, 3) triangle indices.
        colors: (V, 3) RGB in [0, 1] (sRGB, as stored in PLY files), or None for flat grey.
        size: (width, height) in pixels.
        yaw, elevation: camera azimuth about +y and elevation, radians (see the module doc).
        distance: camera distance from the framed centre (units of ``vertices``); None fits the
            box in the view. For ``orthographic`` it only places the camera.
        bounds: (2, 3) box to frame (default: the mesh's own). Pass one box for all frames of a
            sequence so the framing stays fixed.
        projection: "perspective" (30 degree vertical field of view) or "orthographic".

    Returns:
        (height, width, 3) uint8 image. The numpy fallback is always orthographic, ignores
        ``distance`` and draws back faces dark grey.
    """
    width, height = int(size[0]), int(size[1])
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if projection not in ("perspective", "orthographic"):
        raise ValueError(f"projection must be perspective or orthographic, got {projection!r}")
    if colors is not None:
        colors = np.clip(np.asarray(colors, dtype=np.float64).reshape(-1, 3), 0.0, 1.0)
        if len(colors) != len(vertices):
            raise ValueError(f"colors must be ({len(vertices)}, 3), got {colors.shape}")
    if bounds is None:
        bounds = (np.stack([vertices.min(0), vertices.max(0)]) if len(vertices)
                  else np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]))
    renderer = _renderer((width, height))
    if renderer is None:
        return _render_numpy(vertices, faces, colors, (width, height), yaw, elevation, bounds)
    return _render_pyrender(renderer, vertices, faces, colors, (width, height), yaw, elevation,
                            distance, bounds, projection)


def _render_pyrender(renderer, vertices, faces, colors, size, yaw, elevation, distance, bounds,
                     projection) -> np.ndarray:
    import pyrender

    width, height = size
    aspect = width / height
    centre, half_height, radius = frame_box(bounds, elevation)
    rot = camera_rotation(yaw, elevation)
    if distance is None:
        distance = _fit_distance(half_height, radius, aspect)
    pose = np.eye(4)
    pose[:3, :3] = rot
    pose[:3, 3] = centre + distance * rot[:, 2]
    bg = [c / 255 for c in BACKGROUND] + [1.0]
    scene = pyrender.Scene(bg_color=bg, ambient_light=[AMBIENT] * 3)
    if len(vertices) and len(faces):
        scene.add(_pyrender_mesh(vertices, faces, colors))
    near, far = max(distance - 2.5 * (radius + half_height), 1e-3 * distance), distance * 4
    far = max(far, distance + 3 * (radius + half_height))
    if projection == "perspective":
        camera = pyrender.PerspectiveCamera(yfov=YFOV, aspectRatio=aspect, znear=near, zfar=far)
    else:
        ymag = MARGIN * max(half_height, radius / aspect)
        camera = pyrender.OrthographicCamera(xmag=ymag * aspect, ymag=ymag, znear=near, zfar=far)
    scene.add(camera, pose=pose)
    up, left = LIGHT_TILT
    tilt = camera_rotation(-left, up)  # a light direction slightly above and left of the view
    light_pose = np.eye(4)
    light_pose[:3, :3] = rot @ tilt
    # diffuse = 0.96 / pi * intensity at normal incidence; with the ambient term this is ~1
    scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=(1 - AMBIENT) * math.pi / 0.96),
              pose=light_pose)
    color, _ = renderer.render(scene)
    return np.ascontiguousarray(color[:, :, :3], dtype=np.uint8)


def _pyrender_mesh(vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray | None):
    """A double-sided pyrender mesh with smooth normals and linearised vertex colours."""
    import pyrender

    normals = vertex_normals(vertices, faces)
    rgb = np.broadcast_to(np.asarray(GREY), vertices.shape) if colors is None else colors
    # pyrender multiplies linear colours and outputs color^(1/2.2): pass the colour linearised
    rgba = np.concatenate([np.power(rgb, 2.2), np.ones((len(vertices), 1))], axis=1)
    material = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=0.9,
        doubleSided=True,
    )
    primitive = pyrender.Primitive(
        positions=vertices.astype(np.float32), normals=normals.astype(np.float32),
        indices=faces.astype(np.uint32), color_0=rgba.astype(np.float32), material=material,
    )
    return pyrender.Mesh([primitive])


def _render_numpy(vertices, faces, colors, size, yaw, elevation, bounds) -> np.ndarray:
    """The numpy rasteriser, with the elevation applied by turning the mesh instead."""
    from scanimate.render.raster import render

    centre, half_height, radius = frame_box(bounds, elevation)
    if elevation:
        # rotate about the camera's x axis (after the yaw) so the view tilts down by elevation
        rot = camera_rotation(yaw, elevation)
        flat = camera_rotation(yaw, 0.0)
        vertices = (vertices - centre) @ rot @ flat.T + centre
    half = np.array([radius / math.sqrt(2), half_height, radius / math.sqrt(2)])
    return render(vertices, faces, colors, size, yaw, np.stack([centre - half, centre + half]))


def turntable(
    vertices: np.ndarray,
    faces: np.ndarray,
    colors: np.ndarray | None = None,
    n_views: int = 8,
    size: tuple[int, int] = (256, 256),
    elevation: float = 0.0,
    **kwargs,
) -> list[np.ndarray]:
    """``n_views`` renders at yaw = 2 pi k / n_views, k = 0..n-1, all with the same framing.

    Args:
        vertices: (V, 3); faces: (F, 3); colors: (V, 3) in [0, 1] or None.
        kwargs: passed to :func:`render_mesh` (``bounds``, ``distance``, ``projection``).

    Returns:
        list of (H, W, 3) uint8 images.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    if kwargs.get("bounds") is None and len(vertices):
        kwargs["bounds"] = np.stack([vertices.min(0), vertices.max(0)])
    return [render_mesh(vertices, faces, colors, size, yaw=2 * math.pi * k / n_views,
                        elevation=elevation, **kwargs) for k in range(n_views)]


def time_per_frame(vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray | None = None,
                   size: tuple[int, int] = (256, 256), repeats: int = 5) -> float:
    """Median seconds per :func:`render_mesh` call after one warm-up frame."""
    render_mesh(vertices, faces, colors, size)
    times = []
    for k in range(repeats):
        t0 = time.perf_counter()
        render_mesh(vertices, faces, colors, size, yaw=0.3 * k)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def grid_labels(n_views: int) -> Sequence[str]:
    """Labels "yaw 0", "yaw 45", ... (degrees) for a turntable of ``n_views``."""
    return [f"yaw {round(360 * k / n_views):d}" for k in range(n_views)]
