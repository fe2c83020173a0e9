"""Where a rerun recording goes (``--rerun spawn|connect[=ADDR]|save=FILE|off``).

Kept apart from :mod:`robot_agent.drivers.sim.rerun_log` so that parsing the flag does not
import rerun (over a second of start-up) when rerun is off.
"""

from __future__ import annotations

from typing import NamedTuple
from urllib.parse import urlsplit

from shared.errors import UserError

DEFAULT_VIEWER_PORT = 9876  # rerun's default gRPC port: what a bare `rerun` listens on
# Where ``--rerun connect`` streams and what the console's viewer key opens: the one definition.
DEFAULT_VIEWER_URL = f"rerun+http://127.0.0.1:{DEFAULT_VIEWER_PORT}/proxy"


class RerunTarget(NamedTuple):
    """Where the recording goes: kind "off", "spawn", "connect" (url) or "save" (path)."""

    kind: str
    where: str = ""


RERUN_OFF = RerunTarget("off")
RERUN_CHOICES = "spawn, connect[=ADDR], save=FILE or off"


def parse_rerun(text: str) -> RerunTarget:
    """``--rerun`` text as a target; UserError naming what is allowed."""
    kind, sep, value = text.partition("=")
    if kind == "off" and not sep:
        return RerunTarget("off")
    if kind == "spawn" and not sep:
        return RerunTarget("spawn")
    if kind == "connect":
        return RerunTarget("connect", viewer_url(value) if sep else DEFAULT_VIEWER_URL)
    if kind == "save" and value:
        return RerunTarget("save", value)
    raise UserError(f"--rerun {text!r} is not allowed; use {RERUN_CHOICES}")


def viewer_url(addr: str) -> str:
    """A viewer's gRPC URL from ``HOST:PORT``, ``PORT`` or a full ``rerun+http://...`` URL."""
    if "://" in addr:
        url = addr
    elif addr.isdigit():
        url = f"rerun+http://127.0.0.1:{addr}/proxy"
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
