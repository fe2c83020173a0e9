"""One way for every stairpilot process to log: the standard ``logging`` module, one format, on stderr.

Each node logs under ``stairpilot.<node>`` (``stairpilot.agent``, ``stairpilot.sim``,
``stairpilot.monitor``, ...); ``--log-level`` picks the level. stdout stays free for
what a command prints as its result (JSON, tables).

zenoh's own log is turned on the way zenoh documents it: set ``RUST_LOG`` (e.g.
``RUST_LOG=zenoh=info`` or ``RUST_LOG=zenoh::net::routing::interceptor::access_control=trace``)
and the node calls ``zenoh.init_log_from_env_or`` at start. zenoh writes that log to
stdout (docs/zenoh.md).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

FORMAT = "%(asctime)s.%(msecs)03d %(levelname)s %(name)s: %(message)s"
DATE_FORMAT = "%H:%M:%S"
LEVELS = ("debug", "info", "warning", "error")
DEFAULT_LEVEL = "info"


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is at each record (a test's capture, a TUI's redirect)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property  # type: ignore[override]
    def stream(self):  # noqa: D401
        return sys.stderr

    @stream.setter
    def stream(self, _value) -> None:
        pass


def add_log_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--log-level", default=DEFAULT_LEVEL, metavar="LEVEL",
                   help=f"what this process logs on stderr: {', '.join(LEVELS)} (default {DEFAULT_LEVEL}); "
                        "zenoh's own log: set RUST_LOG (e.g. RUST_LOG=zenoh=info)")


def setup(level: str = DEFAULT_LEVEL) -> None:
    """Log ``stairpilot.*`` at ``level`` to stderr in the one format; zenoh's log if RUST_LOG asks.

    UserError (one line) for a level that is not one of LEVELS."""
    if level not in LEVELS:
        from shared.errors import UserError

        raise UserError(f"--log-level {level!r} is not a level; use one of {', '.join(LEVELS)}")
    root = logging.getLogger("stairpilot")
    root.setLevel(getattr(logging, level.upper()))
    if not any(getattr(h, "_stairpilot", False) for h in root.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter(FORMAT, DATE_FORMAT))
        handler._stairpilot = True  # type: ignore[attr-defined]
        root.addHandler(handler)
    root.propagate = False
    logging.raiseExceptions = False  # a terminal gone (SIGHUP) must not stop a cleanup with a traceback
    if os.environ.get("RUST_LOG"):
        import zenoh

        zenoh.init_log_from_env_or("error")


def node_logger(node: str) -> logging.Logger:
    """The logger of one node kind: ``stairpilot.<node>``."""
    return logging.getLogger(f"stairpilot.{node}")
