"""`--serve`: the page over HTTP on 127.0.0.1 only, the folder and nothing above it."""

from __future__ import annotations

import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import pytest

from vinescout.viewer import PageServer, ViewerInputError, build_page

from .conftest import copy_folder


@pytest.fixture(scope="module")
def built(tmp_path_factory, mission_folder):
    folder = copy_folder(mission_folder, tmp_path_factory.mktemp("serve") / "m")
    build_page(folder)
    return folder


def _get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, b""


def test_serves_the_page_on_loopback(built):
    with PageServer(built, port=0).start() as server:
        assert server.httpd.server_address[0] == "127.0.0.1"
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+/index\.html", server.url)
        status, body = _get(server.url)
        assert status == 200 and body == (built / "index.html").read_bytes()
        assert _get(server.url.replace("index.html", ""))[1] == body  # the folder is its page
        assert _get(server.url.replace("index.html", "report.json"))[0] == 200
        assert _get(server.url.replace("index.html", "../../etc/passwd"))[0] == 404


def test_no_listing_of_a_sub_folder(built):
    (built / "sub").mkdir(exist_ok=True)
    with PageServer(built, port=0).start() as server:
        assert _get(server.url.replace("index.html", "sub/"))[0] == 404


def test_a_port_in_use_is_a_clear_error(built):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(ViewerInputError, match=rf"--port {port}: cannot listen on 127\.0\.0\.1:{port}"):
            PageServer(built, port=port)


def test_no_page_to_serve(tmp_path):
    with pytest.raises(ViewerInputError, match="index.html: missing"):
        PageServer(tmp_path)


def test_cli_serve_prints_the_url_and_serves_until_stopped(tmp_path, mission_folder):
    folder = copy_folder(mission_folder, tmp_path / "m")
    cmd = [sys.executable, "-c", "from vinescout.cli import app; app()", "view", str(folder), "--serve",
           "--port", "0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(ln) for ln in proc.stdout], daemon=True).start()
    try:
        url, seen = None, []
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline and proc.poll() is None:
            try:
                seen.append(lines.get(timeout=0.5))
            except queue.Empty:
                continue
            m = re.search(r"serving (http://127\.0\.0\.1:\d+/index\.html)", seen[-1])
            url = m.group(1) if m else None
        assert url, f"no URL printed within 60 s; output: {''.join(seen)!r}"
        status, body = _get(url)
        assert status == 200 and b'id="vs-data"' in body
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    assert (folder / "index.html").is_file()
    if os.name == "posix":
        assert proc.returncode in (0, 143, -signal.SIGTERM)
