"""Screenshots of a viewer folder with headless Chromium (when installed): the demo's pictures
of the viewer. The folder is served on 127.0.0.1 (a free port) only while the browser runs."""

from __future__ import annotations

import subprocess
import threading
from collections.abc import Sequence
from pathlib import Path

from scanimate.view.browser import Browser, find_tools
from scanimate.view.serve import make_server

DEMO_SHOTS: tuple[tuple[str, str, str], ...] = (
    ("front.png", "t=1&yaw=0", "rigged avatar, first motion at 1 s, front"),
    ("side.png", "t=2&yaw=90", "rigged avatar, first motion at 2 s, side"),
    ("surface.png", "mode=surface&frame=2&yaw=20", "SCANimate surface (pose-dependent), frame 2"),
    ("error.png", "mode=error&eval=0&yaw=0", "evaluation: distance to the ground truth"),
)
"""(file, URL query, caption) of the demo's screenshots."""


def screenshot_viewer(folder: str | Path, shots: Sequence[tuple[str, str, str]] = DEMO_SHOTS,
                      out: str | Path | None = None, size: tuple[int, int] = (480, 600),
                      timeout_s: float = 120.0) -> list[tuple[Path, str]]:
    """Serve ``folder``, load ``index.html?ui=0&play=0&<query>`` per shot in headless Chromium
    (SwiftShader WebGL; one chromedriver session, else one ``chromium --screenshot`` run per
    shot) and save each screenshot under ``out`` (default ``folder/screenshots``). Returns
    (path, caption) of the pictures written; empty when no browser is installed. Raises
    RuntimeError when the browser fails or the page reports an error."""
    browser, driver = find_tools()
    if browser is None:
        return []
    out = Path(out or Path(folder) / "screenshots")
    out.mkdir(parents=True, exist_ok=True)
    server = make_server(folder, port=0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    written = []
    try:
        base = f"http://127.0.0.1:{server.server_address[1]}/index.html?ui=0&play=0&"
        if driver is not None:
            with Browser(size, timeout_s) as session:
                for name, query, caption in shots:
                    page = session.open(base + query)
                    if page.ready is None or page.errors:
                        raise RuntimeError(f"viewer not ready for {query}: {page.errors}")
                    written.append((session.save(page, out / name), caption))
            return written
        for name, query, caption in shots:
            tmp = out / f".{name}.tmp.png"
            cmd = [browser, "--headless", "--no-sandbox", "--use-angle=swiftshader",
                   "--enable-unsafe-swiftshader", "--hide-scrollbars", "--mute-audio",
                   f"--window-size={size[0]},{size[1]}", "--virtual-time-budget=8000",
                   f"--screenshot={tmp}", base + query]
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
            if not tmp.is_file():
                raise RuntimeError(f"chromium wrote no screenshot (exit {proc.returncode}): "
                                   f"{proc.stderr.strip().splitlines()[-1:]}")
            written.append((tmp.replace(out / name), caption))
    finally:
        server.shutdown()
        server.server_close()
    return written
