"""``stairpilot discover``: which robots' agents are alive on zenoh (one id a line)."""

from __future__ import annotations

import argparse
import math
import sys
import time

from shared.client import RobotWatcher, discover
from shared.errors import UserError
from shared.zenoh_config import add_zenoh_arguments, session_from_args

WATCH_POLL_S = 0.1  # how often --watch prints what changed


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--timeout", type=float, default=1.0, metavar="S",
        help="seconds to wait for every peer to answer (default 1)",
    )
    p.add_argument(
        "--watch", action="store_true",
        help="keep running and print '+ id' / '- id' as agents appear and go (Ctrl-C ends)",
    )
    add_zenoh_arguments(p)


def run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise UserError(f"--timeout {args.timeout!r} is not allowed; use a positive number of seconds")
    with session_from_args(args) as session:
        if not args.watch:
            for robot_id in discover(session, args.timeout):
                print(robot_id)
            return 0
        with RobotWatcher(session) as watcher:
            while True:
                for change in watcher.changes():
                    print(f"{'+' if change.alive else '-'} {change.robot_id}", flush=True)
                sys.stdout.flush()
                time.sleep(WATCH_POLL_S)
