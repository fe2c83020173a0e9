"""``stairpilot discover``: which robots' agents are alive on zenoh, and the state each is in.

One robot a line: its id, then its state as its agent answers on
``stairpilot/<id>/state`` (phase and why, supervisor, stairs in use,
controller); ``--ids`` prints the ids alone (for scripts). When none is found
it says so on stderr, naming where it looked, and exits 1: an empty answer
must not look like a broken command.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from console.monitor.monitor import describe_state
from shared import keys
from shared.client import RobotWatcher, discover
from shared.discovery import fetch_states
from shared.errors import UserError
from shared.zenoh_config import LOOPBACK, add_zenoh_arguments, session_from_args, zenoh_target

WATCH_POLL_S = 0.1  # how often --watch prints what changed
NONE_FOUND = 1  # exit status when no robot was found


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--timeout", type=float, default=1.0, metavar="S",
        help="seconds to wait for every peer to answer (default 1)",
    )
    p.add_argument("--ids", action="store_true", help="print the robot ids only, one a line")
    p.add_argument(
        "--watch", action="store_true",
        help="keep running and print '+ id' / '- id' as agents appear and go (Ctrl-C ends)",
    )
    add_zenoh_arguments(p)


def where_looked(args: argparse.Namespace) -> str:
    """Where the zenoh flags point, in words: the rendezvous port or the config file."""
    config_file = getattr(args, "zenoh_config", None)
    if config_file:
        return f"through the zenoh config {config_file!r}"
    _config, port = zenoh_target(args)
    return f"on zenoh rendezvous port {port} ({LOOPBACK} peers)"


def none_found_line(args: argparse.Namespace, timeout_s: float) -> str:
    return (f"stairpilot discover: no robot found: no agent answered within {timeout_s:g} s "
            f"{where_looked(args)}; start one (`stairpilot demo`, or `stairpilot sim` and `stairpilot agent`), "
            f"or look elsewhere with --zenoh-port PORT or --zenoh-config FILE")


def run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise UserError(f"--timeout {args.timeout!r} is not allowed; use a positive number of seconds")
    with session_from_args(args) as session:
        if not args.watch:
            found = discover(session, args.timeout)
            # one query per robot found, never a wildcard: behind a router's access control a
            # client may read only the states of the robots it is granted, each by its own key
            states = {} if args.ids else {rid: st for rid in found
                                          for st in fetch_states(session, rid, args.timeout).values()}
            for robot_id in found:
                if args.ids:
                    print(robot_id)
                elif robot_id in states:
                    print(f"{robot_id}  {describe_state(states[robot_id])}")
                else:
                    print(f"{robot_id}  (state unknown: nothing answered on {keys.state(robot_id)})")
            if not found:
                print(none_found_line(args, args.timeout), file=sys.stderr)
                return NONE_FOUND
            return 0
        with RobotWatcher(session) as watcher:
            said_none_at = time.monotonic() + args.timeout  # tokens already alive arrive first
            while True:
                for change in watcher.changes():
                    print(f"{'+' if change.alive else '-'} {change.robot_id}", flush=True)
                if said_none_at is not None and time.monotonic() >= said_none_at:
                    if not watcher.robots():
                        print(f"stairpilot discover: no robot yet {where_looked(args)}; watching (Ctrl-C ends)",
                              file=sys.stderr, flush=True)
                    said_none_at = None
                sys.stdout.flush()
                time.sleep(WATCH_POLL_S)
