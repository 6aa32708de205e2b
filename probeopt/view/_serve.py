"""Serve a viewer folder on localhost: browsers load ES modules and fetch() files over HTTP
only, not from file:// URLs."""

import functools
import http.server
import os
import threading
from typing import ClassVar

#: The only address the viewer binds: this machine's loopback, never the network.
HOST = "127.0.0.1"


class _Handler(http.server.SimpleHTTPRequestHandler):
    extensions_map: ClassVar[dict[str, str]] = {
        **http.server.SimpleHTTPRequestHandler.extensions_map,
        ".js": "text/javascript",
        ".json": "application/json",
        ".glsl": "text/plain",
        ".glb": "model/gltf-binary",
    }

    def end_headers(self):
        # The page is regenerated in place: a browser must not show a stale copy.
        self.send_header("Cache-Control", "no-store")
        super().end_headers()

    def log_message(self, format, *args):
        pass


def viewer_server(
    folder: "str | os.PathLike[str]", *, port: int = 8000
) -> http.server.ThreadingHTTPServer:
    """An HTTP server of `folder` on 127.0.0.1:`port` (0: any free port; the bound one is
    `server.server_address[1]`), not yet serving: call `serve_forever()` (or `serve_in_thread`)
    and `shutdown()`.

    **Raises:** `OSError` when the port is taken."""
    handler = functools.partial(_Handler, directory=os.fspath(folder))
    return http.server.ThreadingHTTPServer((HOST, port), handler)


def serve_in_thread(server: http.server.ThreadingHTTPServer) -> threading.Thread:
    """Start `server.serve_forever()` in a daemon thread; stop it with `server.shutdown()`."""
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    return thread
