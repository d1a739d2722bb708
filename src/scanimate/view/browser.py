"""Headless Chromium driven through chromedriver (W3C WebDriver over plain HTTP with urllib:
no Selenium): one browser session loads pages, waits for the viewer's ``window.viewerReady``,
reads its error list and summary, runs scripts and takes screenshots.

Used by the demo's viewer screenshots and the browser tests. The driver listens on a free port
of 127.0.0.1; ``close()`` (or the end of the ``with`` block) stops it and the browser.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import shutil
import socket
import subprocess
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
DRIVER_NAMES = ("chromedriver",)


def find_tools() -> tuple[str | None, str | None]:
    """(browser, chromedriver) paths found on PATH (None where missing)."""
    def which(names):
        return next((p for p in map(shutil.which, names) if p), None)

    return which(CHROMIUM_NAMES), which(DRIVER_NAMES)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Page:
    """One loaded page: the screenshot (H, W, 3) uint8, the viewer's ready summary (None when
    it never got ready) and its error list."""

    image: np.ndarray
    ready: dict | None
    errors: list[str]


class Browser:
    """One headless Chromium behind chromedriver; use as a context manager."""

    def __init__(self, size: tuple[int, int] = (360, 480), timeout_s: float = 60.0):
        self.browser, self.driver = find_tools()
        if self.browser is None or self.driver is None:
            raise RuntimeError("needs chromium and chromedriver on PATH")
        self.size, self.timeout_s = size, timeout_s
        self.port = _free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None
        self.session: str | None = None

    def _call(self, method: str, path: str, body: dict | None = None, timeout: float = 60.0):
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(self.base + path, data=data, method=method,
                                         headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(request, timeout=timeout) as response:
                return json.loads(response.read())["value"]
        except urllib.error.HTTPError as exc:
            raise RuntimeError(f"webdriver {method} {path}: {exc.read()[:500]!r}") from exc

    def __enter__(self) -> Browser:
        self.proc = subprocess.Popen([self.driver, f"--port={self.port}"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 20
        while True:
            try:
                self._call("GET", "/status", timeout=2)
                break
            except (OSError, RuntimeError):
                if time.monotonic() > deadline:
                    self.close()
                    raise
                time.sleep(0.1)
        args = ["--headless", "--no-sandbox", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--hide-scrollbars", "--mute-audio",
                "--disable-extensions", "--no-first-run",
                f"--window-size={self.size[0]},{self.size[1]}"]
        caps = {"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {"binary": self.browser, "args": args}}}}
        try:
            self.session = self._call("POST", "/session", caps)["sessionId"]
            self._resize()
        except BaseException:
            self.close()
            raise
        return self

    def _resize(self) -> None:
        """Make the page's viewport ``size`` (DevTools' device metrics override)."""
        width, height = self.size
        self._call("POST", f"/session/{self.session}/goog/cdp/execute",
                   {"cmd": "Emulation.setDeviceMetricsOverride",
                    "params": {"width": width, "height": height, "deviceScaleFactor": 1,
                               "mobile": False}})

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """End the session and stop chromedriver (and with it the browser)."""
        if self.session is not None:
            with contextlib.suppress(OSError, RuntimeError):
                self._call("DELETE", f"/session/{self.session}", timeout=10)
            self.session = None
        if self.proc is not None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
            self.proc = None

    def script(self, code: str):
        """Run JavaScript in the page (``return ...`` for a value)."""
        return self._call("POST", f"/session/{self.session}/execute/sync",
                          {"script": code, "args": []})

    def open(self, url: str, wait_for_viewer: bool = True) -> Page:
        """Load ``url``, wait until the viewer is ready (or ``timeout_s``), screenshot it."""
        from PIL import Image

        self._call("POST", f"/session/{self.session}/url", {"url": url})
        deadline = time.monotonic() + self.timeout_s
        state = None
        while wait_for_viewer:
            state = self.script(
                "return {ready: window.viewerReady === true, "
                "errors: (document.getElementById('errors') || {}).textContent || '', "
                "summary: (document.getElementById('state') || {}).textContent || ''};")
            if state["ready"] or state["errors"] or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        if wait_for_viewer and state["ready"]:  # one more frame, then the picture
            self.script("return await new Promise(r => requestAnimationFrame(() => "
                        "requestAnimationFrame(() => r(true))));")
        png = base64.b64decode(self._call("GET", f"/session/{self.session}/screenshot"))
        image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
        ready = json.loads(state["summary"]) if state and state["ready"] else None
        errors = [e for e in (state["errors"].split("\n") if state else []) if e]
        return Page(image, ready, errors)

    def save(self, page: Page, path: Path) -> Path:
        """Write a page's screenshot as PNG (atomically)."""
        from scanimate.utils.io import atomic_write_bytes

        buffer = io.BytesIO()
        from PIL import Image

        Image.fromarray(page.image).save(buffer, format="PNG")
        atomic_write_bytes(path, buffer.getvalue())
        return Path(path)
