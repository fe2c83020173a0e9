"""``stairpilot driver ros2``: a ROS 2 robot (rmw_zenoh) as stairpilot's hardware driver.

Argument parsing only; the node is :func:`robot_agent.drivers.ros2.node.main`.
SIGTERM and SIGINT stop it cleanly (every token taken away, session closed,
one report line), exit 0. Bad input (a profile, a profile without ``[ros2]``,
the robot id, the domain, the namespace, the zenoh config, a flag) is one
line on stderr, exit 2. docs/ros2.md.
"""

from __future__ import annotations

import argparse

from shared import keys, profiles
from shared.errors import UserError
from shared.proc import stop_on_signals
from shared.zenoh_config import add_zenoh_arguments, zenoh_target

KINDS = ("ros2",)
DOMAIN_RANGE = (0, 232)  # ROS_DOMAIN_ID, as the profile's [ros2] domain_id


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("kind", metavar="KIND", help=f"the robot's software: {', '.join(KINDS)}")
    p.add_argument("--robot", default="kenaf", help="robot profile name or path, with a [ros2] table (default: kenaf)")
    p.add_argument("--robot-id", metavar="ID", help="zenoh robot id (default: the robot profile's name)")
    p.add_argument("--ros-domain", metavar="N", help="ROS_DOMAIN_ID of the robot (default: the profile's domain_id)")
    p.add_argument("--namespace", metavar="NS", help="the driver node's namespace (default: the profile's)")
    add_zenoh_arguments(p)


def _domain(raw: str | None) -> int | None:
    if raw is None:
        return None
    lo, hi = DOMAIN_RANGE
    try:
        value = int(raw.strip())
    except ValueError:
        value = -1
    if not lo <= value <= hi:
        raise UserError(f"--ros-domain must be a whole number {lo}-{hi} (ROS_DOMAIN_ID), got {raw!r}")
    return value


def _namespace(raw: str | None) -> str | None:
    from shared.ros2.names import NAMESPACE_RULE, is_namespace

    if raw is None:
        return None
    if not is_namespace(raw):
        raise UserError(f"--namespace must be {NAMESPACE_RULE}, got {raw!r}")
    return raw


def run(args: argparse.Namespace) -> int:
    if args.kind not in KINDS:
        raise UserError(f"driver kind must be one of {', '.join(KINDS)}, got {args.kind!r}")
    from robot_agent.drivers.ros2.mapping import require_mapping

    robot = profiles.load_robot(args.robot)
    require_mapping(robot)  # before zenoh loads: a profile without [ros2] is one line, exit 2
    robot_id = args.robot_id or robot.name
    try:
        keys.check_robot_id(robot_id)
    except keys.BadRobotId as exc:
        raise UserError(f"--robot-id: {exc}") from None
    domain, namespace = _domain(args.ros_domain), _namespace(args.namespace)
    config, port = zenoh_target(args)
    from robot_agent.drivers.ros2.node import main  # zenoh and rosbags load only when the node runs

    with stop_on_signals() as stop:
        return main(config, robot, robot_id, domain_id=domain, namespace=namespace, zenoh_port=port, stop=stop)
