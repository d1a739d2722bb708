"""Write the viewer's static folder: ``index.html`` (with its manifest inline), ``viewer.js``,
three.js (vendored, MIT, see ``assets/three/VERSION.md``) and the GLB files it shows.

Nothing in the folder refers to the network: the page loads its modules and models from the
folder itself, so it works from any local web server (``scanimate view DIR`` serves one). ES
modules and ``fetch`` are not allowed from ``file://`` pages, so it must be served.
"""

from __future__ import annotations

import html
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from scanimate.utils.io import atomic_write_text

ASSETS = Path(__file__).resolve().parent / "assets"
THREE_FILES = (
    "LICENSE", "VERSION.md", "build/three.module.js", "build/three.core.js",
    "examples/jsm/loaders/GLTFLoader.js", "examples/jsm/controls/OrbitControls.js",
    "examples/jsm/utils/BufferGeometryUtils.js", "examples/jsm/utils/SkeletonUtils.js",
)
"""Every vendored file the page needs, relative to ``assets/three``."""


@dataclass
class ViewerManifest:
    """What the page shows (written into index.html as JSON).

    Attributes:
        avatar: file name of the rigged GLB in the folder.
        clips: animation name -> {"fps", "frames", "label"} (labels shown in the picker).
        default_clip: the animation selected at start (None: the first).
        surface: {"file", "fps", "frames", "clip"}: the per-frame SCANimate meshes (one node
            ``frame_KKKKK`` per frame) and the animation of the avatar they were posed with.
        eval: {"file", "max_mm", "frames": [{"split", "id", "mean_mm", "s2m_mm"}]}: the
            evaluated frames coloured by distance to the reference (0 .. max_mm).
        title: the page's title.
    """

    avatar: str
    clips: dict[str, dict] = field(default_factory=dict)
    default_clip: str | None = None
    surface: dict | None = None
    eval: dict | None = None
    title: str = "scanimate viewer"

    def to_json(self) -> str:
        """The manifest as JSON that is safe inside a ``<script>`` element."""
        data = {k: v for k, v in self.__dict__.items() if v is not None}
        return json.dumps(data, indent=1).replace("</", "<\\/")


def _legend_css() -> str:
    from scanimate.render.colormap import HEAT

    return ", ".join(f"rgb({r * 255:.0f},{g * 255:.0f},{b * 255:.0f})" for r, g, b in HEAT)


def copy_into(src: Path, folder: Path, name: str) -> str:
    """Copy ``src`` to ``folder/name`` unless it is already that file; returns ``name``."""
    dst = folder / name
    if not (dst.exists() and dst.resolve() == Path(src).resolve()):
        tmp = folder / f".{name}.tmp"
        shutil.copyfile(src, tmp)
        tmp.replace(dst)
    return name


def write_site(folder: str | Path, manifest: ViewerManifest) -> Path:
    """Write the page, its script and three.js into ``folder`` (the GLBs named in the manifest
    must already be there). Returns the path of index.html."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name in [manifest.avatar] + [m["file"] for m in (manifest.surface, manifest.eval) if m]:
        if not (folder / name).is_file():
            raise FileNotFoundError(f"{folder / name} is missing")
    for rel in THREE_FILES:
        dst = folder / "three" / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ASSETS / "three" / rel, dst)
    shutil.copyfile(ASSETS / "viewer.js", folder / "viewer.js")
    page = (ASSETS / "index.html").read_text(encoding="utf-8")
    page = (page.replace("__TITLE__", html.escape(manifest.title))
            .replace("__LEGEND__", _legend_css())
            .replace("__MANIFEST__", manifest.to_json()))
    index = folder / "index.html"
    atomic_write_text(index, page)
    return index


def is_viewer_folder(path: str | Path) -> bool:
    """True for a folder :func:`write_site` wrote (it can be served as it is)."""
    path = Path(path)
    return (path / "index.html").is_file() and (path / "viewer.js").is_file()
