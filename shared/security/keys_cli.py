"""``stairpilot keys init DIR``: a CA, a certificate and key and a zenoh config per identity.

    stairpilot keys init keys/ --robot kenaf-1 --operator alice --observer bob \\
        --router-endpoint tls/192.168.1.10:7447

Exit 0 when the files are written, 2 for bad input or when a file exists
(one line; ``--force`` replaces them all). docs/security.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from shared.errors import UserError
from shared.security import certs
from shared.security.keyset import identities_from, parse_grant, write_key_set
from shared.security.zenoh_files import CA, DEFAULT_ROUTER_ENDPOINT, ROBOT_LOCAL_PORT, ROUTER
from shared.zenoh_config import check_port

MAX_VALID_DAYS = 3650


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="keys_command", metavar="ACTION", required=True)
    init = sub.add_parser("init", help="make a CA and every identity's certificate, key and zenoh config",
                          description="Make a CA and, for the router and every robot, operator and observer, "
                          "a certificate (CN = the identity), a private key (0600) and a zenoh config "
                          "(DIR/<name>.json5) with TLS, mTLS and, for the router, the access control.")
    init.add_argument("directory", metavar="DIR", help="where the files go (made 0700 if new)")
    init.add_argument("--robot", action="append", default=[], metavar="ID", help="a robot id (repeat)")
    init.add_argument("--operator", action="append", default=[], metavar="NAME[=ID,...]",
                      help="an operator, granted every robot or the ones listed (repeat)")
    init.add_argument("--observer", action="append", default=[], metavar="NAME[=ID,...]",
                      help="an observer (watches; may only abort and pause), granted every robot "
                      "or the ones listed (repeat)")
    init.add_argument("--router-endpoint", default=DEFAULT_ROUTER_ENDPOINT, metavar="tls/HOST:PORT",
                      help=f"where the router listens and everyone connects (default {DEFAULT_ROUTER_ENDPOINT})")
    init.add_argument("--robot-local-port", metavar="PORT",
                      help=f"loopback port of each robot's driver, which its agent connects to "
                      f"(default {ROBOT_LOCAL_PORT}, the rendezvous port)")
    init.add_argument("--install-dir", metavar="PATH",
                      help="absolute directory the files will be in on the machines (default: DIR)")
    init.add_argument("--days", metavar="N", default=str(certs.DEFAULT_VALID_DAYS),
                      help=f"certificate validity in days (default {certs.DEFAULT_VALID_DAYS})")
    init.add_argument("--force", action="store_true",
                      help="replace existing files (a new CA: every identity needs its new files)")


def _days(raw: str) -> int:
    if not raw.strip().isdigit() or not 1 <= int(raw) <= MAX_VALID_DAYS:
        raise UserError(f"--days {raw!r} is not allowed; use a whole number of days 1-{MAX_VALID_DAYS}")
    return int(raw)


def run(args: argparse.Namespace) -> int:
    identities = identities_from(
        args.robot,
        [parse_grant(g, "--operator") for g in args.operator],
        [parse_grant(g, "--observer") for g in args.observer],
    )
    local_port = (ROBOT_LOCAL_PORT if args.robot_local_port is None
                  else check_port(args.robot_local_port, source="--robot-local-port"))
    directory = Path(args.directory)
    written = write_key_set(directory, identities, router_endpoint=args.router_endpoint,
                            install_dir=args.install_dir, robot_local_port=local_port,
                            valid_days=_days(args.days), force=args.force)
    print(f"wrote {len(written)} files in {directory}:")
    print(f"  {'router':9} {ROUTER}.json5  listens on {args.router_endpoint}")
    for role, name in identities.names():
        grant = ""
        if role != "robot":
            granted = (identities.operators if role == "operator" else identities.observers)[name]
            grant = f"  robots {', '.join(granted)}"
        print(f"  {role:9} {name}.json5{grant}")
    print(f"Each machine needs {CA}.pem and its own .pem, .key and .json5; keep {CA}.key offline "
          "(nothing at run time needs it).", file=sys.stderr)
    return 0
