"""A small HTTP server for a run's page, on 127.0.0.1 only.

The page works from disk; serving it is for a browser that refuses ``file://`` pages or
for a machine reached through an SSH tunnel. It binds the loopback address and nothing
else, serves the files of that one folder (no listings, nothing above it), and logs no
request lines: the command prints its URL once.
"""

from __future__ import annotations

import errno
import functools
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any, Callable

from vinescout.viewer.load import ViewerInputError
from vinescout.viewer.page import PAGE_NAME

HOST = "127.0.0.1"


class _Handler(SimpleHTTPRequestHandler):
    """The folder's files as they are; a folder is its page or nothing."""

    def list_directory(self, path: Any) -> None:
        self.send_error(404, "no listing")
        return None

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the base class's name)
        pass

    def end_headers(self) -> None:
        self.send_header("Cache-Control", "no-store")
        super().end_headers()


class PageServer:
    """Serves ``folder`` on ``127.0.0.1:port`` (0: a free port); ``url`` is the page's."""

    def __init__(self, folder: str | Path, port: int = 0) -> None:
        self.folder = Path(folder).resolve()
        if not (self.folder / PAGE_NAME).is_file():
            raise ViewerInputError(f"{self.folder / PAGE_NAME}: missing; build the page first (vinescout view)")
        if not 0 <= port <= 65535:
            raise ViewerInputError(f"--port must be in 0..65535, got {port}")
        handler = functools.partial(_Handler, directory=str(self.folder))
        try:
            self.httpd = ThreadingHTTPServer((HOST, port), handler)
        except OSError as e:
            if e.errno in (errno.EADDRINUSE, errno.EACCES):
                raise ViewerInputError(f"--port {port}: cannot listen on {HOST}:{port} ({e.strerror}); pick another "
                                       "port, or 0 for a free one") from None
            raise
        self.httpd.daemon_threads = True
        self._thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        return int(self.httpd.server_address[1])

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}/{PAGE_NAME}"

    def start(self) -> "PageServer":
        """Serve from a background thread (for tests and embedding)."""
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="vinescout-view", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        if self._thread is not None:
            self.httpd.shutdown()
            self._thread.join(timeout=5)
            self._thread = None
        self.httpd.server_close()

    def __enter__(self) -> "PageServer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def serve_page(folder: str | Path, port: int = 8000, ready: Callable[[str], None] | None = None) -> None:
    """Serve the page in ``folder`` until interrupted (Ctrl-C); ``ready(url)`` once listening."""
    server = PageServer(folder, port)
    try:
        if ready is not None:
            ready(server.url)
        server.httpd.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
