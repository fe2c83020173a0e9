"""The ``stairpilot`` command: one entry point, one subcommand per job.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``run(args) -> int``; it is imported only when chosen, so ``--help`` is quick
and one subcommand's dependencies never slow another. The table names those
modules as strings and this module imports them by name (``importlib``) only
when chosen: that is how the bottom layer can offer every command without
importing the layers above it (docs/architecture.md). Every subcommand takes
``--log-level`` (:mod:`shared.logs`).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from shared import logs
from shared.errors import UserError

# name -> (module, one-line help). Declaration order is the order in --help.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "profiles": ("shared.profiles_cli", "list and show robot and stair profiles"),
    "bench": ("robot_agent.bench.cli", "benchmarks: sim, lockstep, missions, latency, estimation, envelope, recovery, stress"),
    "discover": ("console.monitor.discover_cli", "list the robots whose agent is alive on zenoh"),
    "plan": ("robot_agent.laws.plan_cli", "check stairs against a robot and show the plan"),
    "mission": ("robot_agent.mission.cli", "run a scripted stair mission on the simulated robot"),
    "console": ("console.cli", "open the operator console (Textual TUI)"),
    "sim": ("robot_agent.drivers.sim.cli", "run the simulated robot as a zenoh driver node (real time)"),
    "driver": ("robot_agent.drivers.ros2.cli", "run a real robot's hardware driver: ros2 (a ROS 2 robot over rmw_zenoh)"),
    "agent": ("robot_agent.node.cli", "run the robot agent (autonomy core) as a zenoh node"),
    "monitor": ("console.monitor.cli", "headless remote monitoring: status line per second, events, recording"),
    "demo": ("console.demo.cli", "start the simulated robot and agent, and open the console on them"),
    "keys": ("shared.security.keys_cli", "make the CA, certificates, keys and zenoh configs of a deployment"),
    "router": ("shared.router_cli", "run a zenoh router (TLS, mTLS and access control from keys init)"),
}


def _top_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="stairpilot",
        description="Shared autonomy for 4-DOF tracked robots climbing known stairs "
        "on internal sensors only (Endo, Watanabe & Nagatani 2017).",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, help_text) in SUBCOMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in SUBCOMMANDS:
        parser = _top_parser()
        if not argv:
            parser.print_help()
            return 2
        parser.parse_args(argv)  # prints help, or a clear error and exits 2
        return 2
    name = argv[0]
    module = importlib.import_module(SUBCOMMANDS[name][0])
    parser = argparse.ArgumentParser(prog=f"stairpilot {name}", description=SUBCOMMANDS[name][1])
    module.add_arguments(parser)
    logs.add_log_arguments(parser)
    args = parser.parse_args(argv[1:])
    try:
        logs.setup(args.log_level)
        return int(module.run(args) or 0)
    except UserError as exc:
        print(f"stairpilot {name}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
