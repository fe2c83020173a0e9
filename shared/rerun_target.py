"""Where a rerun recording goes (``--rerun spawn|connect[=ADDR]|serve[=G:W]|save=FILE|off[,save=FILE]``).

Kept apart from :mod:`shared.rerun_log` so that parsing the flag does not
import rerun (over a second of start-up) when rerun is off.

* ``serve``: this process hosts rerun's gRPC server and the web viewer, both on
  127.0.0.1 only (gRPC ``DEFAULT_VIEWER_PORT``, web ``DEFAULT_WEB_PORT``, or
  ``serve=GRPC_PORT:WEB_PORT``); open the printed URL in a browser on this
  machine (or through an SSH tunnel).
* ``connect[=ADDR]``: stream to a viewer or server that listens there.
* ``spawn``: start a native viewer (needs a display).
* ``save=FILE``: write an .rrd file.
* ``,save=FILE`` after ``serve`` or ``connect``: also write the file (what was
  streamed, read back later with ``rerun FILE`` or ``rerun.chunk.RrdReader``).
"""

from __future__ import annotations

from typing import NamedTuple
from urllib.parse import quote, urlsplit

from shared.errors import UserError

DEFAULT_VIEWER_PORT = 9876  # rerun's default gRPC port: what a bare `rerun` listens on
DEFAULT_WEB_PORT = 9090  # rerun's default web viewer port
LOOPBACK = "127.0.0.1"
# Where ``--rerun connect`` streams and what the console's viewer key opens: the one definition.
DEFAULT_VIEWER_URL = f"rerun+http://{LOOPBACK}:{DEFAULT_VIEWER_PORT}/proxy"


class RerunTarget(NamedTuple):
    """Where the recording goes: kind "off", "spawn", "connect" (url), "serve" ("GRPC_PORT:WEB_PORT")
    or "save" (path); ``save``: an extra file beside a "connect" or "serve" stream ("" for none)."""

    kind: str
    where: str = ""
    save: str = ""


RERUN_OFF = RerunTarget("off")
RERUN_CHOICES = "spawn, connect[=ADDR], serve[=GRPC_PORT:WEB_PORT], save=FILE or off (serve and connect take ,save=FILE)"


def parse_rerun(text: str) -> RerunTarget:
    """``--rerun`` text as a target; UserError naming what is allowed."""
    head, comma, extra = text.partition(",")
    save = ""
    if comma:
        if not extra.startswith("save=") or not extra[len("save="):]:
            raise UserError(f"--rerun {text!r} is not allowed; after a comma only save=FILE, e.g. serve,save=run.rrd")
        save = extra[len("save="):]
    kind, sep, value = head.partition("=")
    if save and kind not in ("serve", "connect"):
        raise UserError(f"--rerun {text!r} is not allowed; only serve and connect take ,save=FILE")
    if kind == "off" and not sep:
        return RerunTarget("off")
    if kind == "spawn" and not sep:
        return RerunTarget("spawn")
    if kind == "connect":
        return RerunTarget("connect", viewer_url(value) if sep else DEFAULT_VIEWER_URL, save)
    if kind == "serve":
        grpc, web = serve_ports(value, text) if sep else (DEFAULT_VIEWER_PORT, DEFAULT_WEB_PORT)
        return RerunTarget("serve", f"{grpc}:{web}", save)
    if kind == "save" and value:
        return RerunTarget("save", value)
    raise UserError(f"--rerun {text!r} is not allowed; use {RERUN_CHOICES}")


def serve_ports(value: str, text: str | None = None) -> tuple[int, int]:
    """(gRPC port, web viewer port) of ``serve=GRPC_PORT:WEB_PORT`` (or of a target's ``where``)."""
    grpc, colon, web = value.partition(":")
    try:
        ports = (int(grpc), int(web)) if colon else (-1, -1)
    except ValueError:
        ports = (-1, -1)
    if not all(1 <= p <= 65535 for p in ports) or ports[0] == ports[1]:
        raise UserError(f"--rerun {text or 'serve=' + value!r} is not allowed; use serve or serve=GRPC_PORT:WEB_PORT "
                        f"(two different ports 1-65535, e.g. serve={DEFAULT_VIEWER_PORT}:{DEFAULT_WEB_PORT})")
    return ports


def grpc_url(port: int) -> str:
    """The gRPC URL of a rerun server on this machine's loopback ``port``."""
    return f"rerun+http://{LOOPBACK}:{int(port)}/proxy"


def web_viewer_url(web_port: int, grpc: str) -> str:
    """The page that opens the web viewer on ``grpc`` (the viewer connects only when told where)."""
    return f"http://{LOOPBACK}:{int(web_port)}/?url={quote(grpc, safe='')}"


def viewer_url(addr: str) -> str:
    """A viewer's gRPC URL from ``HOST:PORT``, ``PORT`` or a full ``rerun+http://...`` URL."""
    if "://" in addr:
        url = addr
    elif addr.isdigit():
        url = grpc_url(int(addr))
    else:
        url = f"rerun+http://{addr}/proxy"
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in ("rerun", "rerun+http", "rerun+https") or not parts.hostname or port is None:
        raise UserError(f"--rerun connect={addr!r} is not a viewer address; use HOST:PORT, PORT "
                        f"or rerun+http://HOST:PORT/proxy")
    return url
