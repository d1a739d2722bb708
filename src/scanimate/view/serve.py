"""A static file server for a viewer folder, bound to the local machine (127.0.0.1)."""

from __future__ import annotations

import functools
import http.server
from pathlib import Path


class QuietHandler(http.server.SimpleHTTPRequestHandler):
    """Static files with the MIME types the page needs, no log line per request."""

    extensions_map = {**http.server.SimpleHTTPRequestHandler.extensions_map,
                      ".js": "text/javascript", ".glb": "model/gltf-binary",
                      ".mp4": "video/mp4", ".json": "application/json"}

    def log_message(self, format, *args) -> None:  # noqa: A002 (the base class's name)
        pass


def make_server(folder: str | Path, port: int = 8000, host: str = "127.0.0.1"
                ) -> http.server.ThreadingHTTPServer:
    """A threading HTTP server for ``folder`` bound to ``host``:``port`` (0: any free port)."""
    handler = functools.partial(QuietHandler, directory=str(Path(folder).resolve()))
    return http.server.ThreadingHTTPServer((host, port), handler)
