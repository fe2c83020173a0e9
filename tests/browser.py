"""A real headless browser for the tests that look at rerun's web viewer (not a test module).

Debian's ``chromium`` (``.ci/run`` installs it with apt-get when it is missing),
driven by its own ``--headless --screenshot``: no driver, nothing downloaded.
Chromium shoots at the page's load event, long before the viewer's Wasm has
compiled and drawn, so the page it loads is a wrapper served here on loopback:
the viewer in an iframe, plus an image this server answers only after
``settle_s``, which holds the load event back until the viewer has drawn.
"""

from __future__ import annotations

import html
import http.server
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync")
NOT_INSTALLED = ("no headless browser here: Debian's chromium is not installed (`apt-get update && "
                 "apt-get install -y chromium`, as .ci/run does)")


def chromium() -> str | None:
    """The chromium executable, or None (the caller skips, saying NOT_INSTALLED)."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


class _Wrapper(http.server.ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, target_url: str, settle_s: float) -> None:
        self.target_url, self.settle_s = target_url, settle_s
        super().__init__(("127.0.0.1", 0), _Handler)


class _Handler(http.server.BaseHTTPRequestHandler):
    server: _Wrapper

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        if self.path.startswith("/settled.gif"):
            time.sleep(self.server.settle_s)
            body, kind = b"GIF89a\x01\x00\x01\x00\x00\x00\x00;", "image/gif"
        else:
            src = html.escape(self.server.target_url, quote=True)
            body = (f'<!doctype html><html><body style="margin:0">'
                    f'<iframe src="{src}" style="border:0;width:100vw;height:100vh"></iframe>'
                    f'<img src="/settled.gif" style="position:absolute;width:1px;height:1px">'
                    f"</body></html>").encode()
            kind = "text/html"
        self.send_response(200)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *_args: object) -> None:
        pass


def screenshot(url: str, png: Path, *, settle_s: float = 30.0, size: tuple[int, int] = (1600, 1000),
               timeout_s: float = 180.0) -> subprocess.CompletedProcess:
    """A PNG of ``url`` as headless chromium draws it after ``settle_s`` (s); a new empty profile."""
    exe = chromium()
    if exe is None:
        raise FileNotFoundError(NOT_INSTALLED)
    server = _Wrapper(url, settle_s)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        with tempfile.TemporaryDirectory(prefix="stairpilot-chromium-") as profile:
            argv = [exe, *FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
                    f"--screenshot={png}", f"http://127.0.0.1:{server.server_address[1]}/"]
            return subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s)
    finally:
        server.shutdown()
        server.server_close()


def light_fraction(png: Path) -> float:
    """The share of the picture's pixels that are light (the viewer's UI is light; its loading screen
    and a blank page are dark or uniform)."""
    from PIL import Image

    with Image.open(png) as im:
        grey = im.convert("L")
        hist = grey.histogram()
    return sum(hist[180:]) / max(1, sum(hist))


def distinct_colours(png: Path) -> int:
    from PIL import Image

    with Image.open(png) as im:
        return len(im.convert("RGB").getcolors(maxcolors=1 << 20) or [])
