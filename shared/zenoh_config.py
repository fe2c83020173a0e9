"""Zenoh configuration for stairpilot: peers on loopback that find each other with no router.

Topology on one machine (multicast scouting is always off):

* There is one well-known *rendezvous port* (:data:`DEFAULT_PORT`, or
  ``STAIRPILOT_ZENOH_PORT``, or ``--zenoh-port``). :func:`open_local_session`
  first tries to listen on it; the first process to start (whichever it is:
  sim, agent, console, monitor, a test) gets it and becomes the *hub*.
* Every later process finds the port taken, so it listens on an ephemeral port
  of its own and connects to the hub. Gossip scouting then tells each peer the
  others' locators and they connect to each other directly (a full mesh: peers
  do not forward for one another).
* If the hub exits, the mesh stays up; the others keep retrying the rendezvous
  port, and the next process to start becomes the new hub and is connected to
  by all of them.

``--zenoh-config FILE`` (JSON5) replaces all of this with the file's own
configuration, e.g. client mode to a router on another machine (docs/zenoh.md).
"""

from __future__ import annotations

import argparse
import json
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import zenoh

from shared.errors import UserError

DEFAULT_PORT = 7448  # one above zenoh's own 7447, so a zenohd on this machine does not clash
PORT_ENV = "STAIRPILOT_ZENOH_PORT"
LOOPBACK = "127.0.0.1"
MODES = ("peer", "client", "router")

# Shorter than zenoh's 10 s so a partitioned or stopped peer's liveliness token
# (robot discovery) goes away sooner; link loss itself is judged by the
# application heartbeat, not by this lease.
SESSION_LEASE_MS = 5000
# A peer's open() waits for its connections at most this long. On loopback they
# take a few ms, but zenoh often misses that they are up and waits out the whole
# delay (500 ms by default), which made every process start half a second late.
SCOUTING_DELAY_MS = 200
# How often a peer retries the rendezvous port while nobody holds it.
CONNECT_RETRY_JSON5 = "{period_init_ms: 250, period_max_ms: 2000, period_increase_factor: 2}"


def endpoint(port: int) -> str:
    """The loopback TCP endpoint of ``port`` (0 = an ephemeral port chosen at open)."""
    return f"tcp/{LOOPBACK}:{int(port)}"


def check_port(value: object, *, source: str) -> int:
    """``value`` as a TCP port number 1-65535, else a UserError naming ``source``."""
    try:
        port = int(str(value).strip())
    except ValueError:
        port = -1
    if not 1 <= port <= 65535:
        raise UserError(f"{source}: zenoh port {value!r} is not allowed; use an integer 1-65535")
    return port


def resolve_port(flag: int | str | None = None, env: Mapping[str, str] | None = None) -> int:
    """The rendezvous port: ``--zenoh-port`` if given, else ``$STAIRPILOT_ZENOH_PORT``, else the default."""
    if flag is not None:
        return check_port(flag, source="--zenoh-port")
    env = os.environ if env is None else env
    if env.get(PORT_ENV, "").strip():
        return check_port(env[PORT_ENV], source=PORT_ENV)
    return DEFAULT_PORT


def _insert(config: zenoh.Config, key: str, value_json5: str) -> None:
    config.insert_json5(key, value_json5)


def make_config(
    *,
    listen_port: int | None = None,
    connect_ports: Iterable[int] = (),
    config_file: str | os.PathLike | None = None,
    mode: str = "peer",
) -> zenoh.Config:
    """A zenoh configuration on loopback with multicast scouting off.

    ``listen_port``: the TCP port to listen on (None or 0 = an ephemeral one;
    a client never listens). ``connect_ports``: loopback ports to connect to.
    ``config_file``: a JSON5 zenoh config that replaces everything else (it may
    not be combined with ports). Raises UserError for a bad file or mode.
    """
    connect_ports = list(connect_ports)
    if config_file is not None:
        if listen_port is not None or connect_ports:
            raise ValueError("a zenoh config file replaces the defaults; do not pass ports with it")
        return load_config_file(config_file)
    if mode not in MODES:
        raise UserError(f"zenoh mode {mode!r} is not allowed; use one of {', '.join(MODES)}")
    c = zenoh.Config()
    _insert(c, "mode", json.dumps(mode))
    _insert(c, "scouting/multicast/enabled", "false")
    _insert(c, "transport/link/tx/lease", str(SESSION_LEASE_MS))
    _insert(c, "connect/endpoints", json.dumps([endpoint(p) for p in connect_ports]))
    if mode != "client":
        _insert(c, "listen/endpoints", json.dumps([endpoint(listen_port or 0)]))
        _insert(c, "scouting/gossip/enabled", "true")
        _insert(c, "scouting/delay", str(SCOUTING_DELAY_MS))
        _insert(c, "connect/exit_on_failure", "false")
        _insert(c, "connect/retry", CONNECT_RETRY_JSON5)
    return c


_RUST_LOCATION = re.compile(r"\s+at /\S+\.rs:\d+\.?")
_JSON_MSG = re.compile(r'msg: "(?P<msg>.*?)", location: Some\(Location \{ line: (?P<l>\d+), column: (?P<c>\d+) \}\)')
_PEST_MSG = re.compile(r"-->\s*(?P<l>\d+):(?P<c>\d+).*=\s*(?P<msg>.+)$", re.S)


def zenoh_error_text(exc: BaseException) -> str:
    """A zenoh error as one readable line (no Rust source locations, no line art)."""
    text = _RUST_LOCATION.sub("", str(exc)).strip()
    if m := _JSON_MSG.search(text):
        return f"{m['msg']} (line {m['l']}, column {m['c']})"
    if m := _PEST_MSG.search(text):
        return f"JSON5 syntax error at line {m['l']}, column {m['c']}: {' '.join(m['msg'].split())}"
    return " ".join(text.split()) or type(exc).__name__


def load_config_file(path: str | os.PathLike) -> zenoh.Config:
    """A zenoh config read from a JSON5 file; a bad file is a one-line UserError."""
    p = Path(path)
    if not p.is_file():
        raise UserError(f"zenoh config file {str(p)!r} does not exist or is not a file")
    try:
        return zenoh.Config.from_file(str(p))
    except zenoh.ZError as exc:
        raise UserError(f"zenoh config file {str(p)!r} is not valid: {zenoh_error_text(exc)}") from None


def open_session(config: zenoh.Config) -> zenoh.Session:
    """``zenoh.open(config)``; a failure (bad endpoint, port in use, no router) is a UserError."""
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise UserError(f"could not open the zenoh session: {zenoh_error_text(exc)}") from None


def open_local_session(port: int | None = None) -> zenoh.Session:
    """Join the stairpilot peers of this machine through the rendezvous ``port``.

    Becomes the hub (listens on ``port``) when the port is free, otherwise
    listens on an ephemeral port and connects to the hub (see the module doc).
    """
    port = resolve_port() if port is None else check_port(port, source="rendezvous port")
    try:
        return zenoh.open(make_config(listen_port=port))
    except zenoh.ZError as exc:
        if "in use" not in str(exc):
            raise UserError(f"could not open the zenoh session: {zenoh_error_text(exc)}") from None
    return open_session(make_config(connect_ports=[port]))


def open_hub_session(port: int | None = None) -> zenoh.Session:
    """Listen on the rendezvous ``port`` and so be the hub of this machine's peers, or refuse.

    For a process that must be *the* rendezvous (``stairpilot demo``): joining someone
    else's hub would mix its robots with theirs. A port that is taken is a one-line
    UserError naming the port and what to do.
    """
    port = resolve_port() if port is None else check_port(port, source="rendezvous port")
    try:
        return zenoh.open(make_config(listen_port=port))
    except zenoh.ZError as exc:
        if "in use" in str(exc):
            raise UserError(
                f"zenoh rendezvous port {port} on {LOOPBACK} is taken (another demo, or a stairpilot "
                f"process started before this one, holds it); stop it or choose another port with "
                f"--zenoh-port PORT") from None
        raise UserError(f"could not open the zenoh session: {zenoh_error_text(exc)}") from None


# ---------------------------------------------------------------- CLI edge


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    """The zenoh flags every networked subcommand takes."""
    g = parser.add_argument_group("zenoh")
    x = g.add_mutually_exclusive_group()
    x.add_argument(
        "--zenoh-port",
        metavar="PORT",  # checked by resolve_port: one line saying what is allowed, not argparse's usage
        help=f"loopback rendezvous port of this machine's stairpilot peers "
        f"(default ${PORT_ENV} or {DEFAULT_PORT})",
    )
    x.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="zenoh JSON5 config file; replaces the loopback defaults entirely (e.g. a router elsewhere)",
    )


def zenoh_target(args: argparse.Namespace) -> tuple[zenoh.Config | None, int | None]:
    """What the zenoh flags ask for: (the --zenoh-config file's config, None), or
    (None, the loopback rendezvous port). Bad values raise UserError."""
    config_file = getattr(args, "zenoh_config", None)
    if config_file:
        return load_config_file(config_file), None
    return None, resolve_port(getattr(args, "zenoh_port", None))


def session_from_args(args: argparse.Namespace) -> zenoh.Session:
    """Open the session the zenoh flags ask for (see :func:`add_zenoh_arguments`)."""
    config, port = zenoh_target(args)
    return open_session(config) if config is not None else open_local_session(port)
