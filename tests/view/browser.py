"""Browser helpers of the viewer tests: skip without Chromium, a bounded local web server on
127.0.0.1, and the foreground mask of a screenshot. The browser itself is
:class:`scanimate.view.browser.Browser` (chromedriver over HTTP)."""

from __future__ import annotations

import contextlib
import functools
import http.server
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from scanimate.view.browser import Browser, Page, find_tools

__all__ = ["Browser", "Page", "foreground", "local_server", "require_chromium"]


def require_chromium() -> tuple[str, str]:
    """(browser, driver) paths, or skip the test with the reason."""
    browser, driver = find_tools()
    if browser is None or driver is None:
        missing = " and ".join(n for n, p in (("chromium", browser), ("chromedriver", driver))
                               if p is None)
        pytest.skip(f"{missing} not installed (make install runs apt-get install chromium "
                    "chromium-driver)")
    return browser, driver


class _Quiet(http.server.SimpleHTTPRequestHandler):
    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map,
                      ".js": "text/javascript", ".glb": "model/gltf-binary",
                      ".mp4": "video/mp4"}

    def log_message(self, format, *args) -> None:  # noqa: A002
        pass


@contextlib.contextmanager
def local_server(folder: Path) -> Iterator[str]:
    """Serve ``folder`` on 127.0.0.1 (a free port) while the block runs; yields the base URL."""
    handler = functools.partial(_Quiet, directory=str(folder))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    server.daemon_threads = True
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1},
                              daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)


def foreground(image: np.ndarray, background: tuple[int, int, int] = (244, 244, 244),
               tolerance: int = 12) -> np.ndarray:
    """(H, W) bool: pixels that differ from the page background by more than ``tolerance``."""
    diff = np.abs(image.astype(np.int32) - np.array(background)).max(-1)
    return diff > tolerance
