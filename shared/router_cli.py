"""``stairpilot router``: a zenoh router (a zenoh-python session in router mode).

    stairpilot router --zenoh-config keys/router.json5          # TLS, mTLS, access control
    stairpilot router --listen tcp/127.0.0.1:7447               # loopback only: no TLS needed

Relays between any number of robots (``stairpilot/<id>/...``), consoles and
monitors. ``--listen ENDPOINT`` (repeatable) replaces the file's listen
endpoints. Secure unless told otherwise: an endpoint off loopback needs TLS
with mTLS and the access control on (shared.security.policy); ``--insecure``
starts anyway with a warning. Prints ``router: ready ...`` on stderr once
listening; runs until SIGTERM or Ctrl-C. Exit 0 when stopped, 2 for a bad or
insecure config (one line). ``RUST_LOG`` turns zenoh's log on (to stdout), e.g.
``RUST_LOG=zenoh::net::routing::interceptor::access_control=trace`` shows every
access-control decision. docs/security.md.
"""

from __future__ import annotations

import argparse
import json
import sys

import zenoh

from shared.errors import UserError
from shared.proc import stop_on_signals
from shared.security.policy import check_endpoints
from shared.zenoh_config import load_config_file, open_session

READY_LINE = "router: ready"  # on stderr once listening (tests and scripts wait for it)
WAIT_S = 0.5  # the main loop's wake-up period while it waits for a stop signal


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on, e.g. tls/0.0.0.0:7447 (repeat; replaces the file's)")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="zenoh JSON5 config, e.g. the router.json5 `stairpilot keys init` writes")
    p.add_argument("--insecure", action="store_true",
                   help="start even when an endpoint off loopback lacks TLS, mTLS or access control")


def router_config(config_file: str | None, listen: list[str]) -> zenoh.Config:
    """The router's config: the file's (or zenoh's defaults with scouting off), in router
    mode, listening on ``listen`` when given. UserError for a file in another mode or no
    endpoint at all."""
    if config_file:
        config = load_config_file(config_file)
        mode = json.loads(config.get_json("mode"))
        if mode not in (None, "router"):
            raise UserError(f"zenoh config file {config_file!r} is for mode {mode!r}; "
                            "a router needs mode \"router\" (e.g. the router.json5 of `stairpilot keys init`)")
    else:
        if not listen:
            raise UserError("give --listen ENDPOINT or a --zenoh-config file")
        config = zenoh.Config()
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("scouting/gossip/enabled", "false")
    config.insert_json5("mode", '"router"')
    if listen:
        try:
            config.insert_json5("listen/endpoints", json.dumps(listen))
        except zenoh.ZError as exc:
            raise UserError(f"--listen {' '.join(listen)!r} is not allowed: {exc}") from None
    return config


def describe(config: zenoh.Config) -> str:
    listen = json.loads(config.get_json("listen/endpoints"))
    if isinstance(listen, dict):
        listen = listen.get("router", [])
    acl = json.loads(config.get_json("access_control"))
    rules = "access control on" if acl.get("enabled") else "no access control"
    if acl.get("enabled"):
        rules += f" ({len(acl.get('subjects') or [])} identities)"
    return f"listening on {', '.join(listen)}; {rules}"


def run(args: argparse.Namespace) -> int:
    config = router_config(args.zenoh_config, args.listen)
    zenoh.try_init_log_from_env()  # only when RUST_LOG is set; access denials are otherwise silent
    warning = check_endpoints(config, insecure=args.insecure)
    if warning:
        print(f"router: warning: {warning}", file=sys.stderr, flush=True)
    with stop_on_signals() as stop, open_session(config):
        print(f"{READY_LINE}, {describe(config)}", file=sys.stderr, flush=True)
        while not stop.wait(WAIT_S):
            pass
    print("router: stopped", file=sys.stderr, flush=True)
    return 0
