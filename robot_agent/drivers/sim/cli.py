"""``stairpilot sim``: the simulated robot as a zenoh driver node, in real time.

Argument parsing only; the node is :func:`robot_agent.drivers.sim.node.main`. SIGTERM
and SIGINT stop it cleanly (session closed, rerun flushed), exit 0. Bad input
(a profile, a stair value, the robot id, the zenoh config, a flag) is one line
on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import math

from shared.rerun_target import RERUN_CHOICES, parse_rerun
from shared import profiles
from shared.cli_args import number, seed as parse_seed
from shared.errors import UserError
from shared.proc import stop_on_signals
from shared.zenoh_config import add_zenoh_arguments, zenoh_target

NOISE_PRESETS = ("none", "default", "harsh")
PLACEMENTS = ("ascend", "descend")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default="kenaf", help="robot profile name or path (default: kenaf)")
    p.add_argument("--stairs", required=True, help="stair profile name or path, e.g. paper-30-200")
    p.add_argument("--seed", default="0", metavar="N", help="simulator seed (default 0)")
    p.add_argument("--noise", default="default", metavar="|".join(NOISE_PRESETS),
                   help="sensor noise preset (default: default)")
    p.add_argument("--robot-id", metavar="ID", help="zenoh robot id (default: the robot profile's name)")
    p.add_argument("--placement", default="ascend", metavar="|".join(PLACEMENTS),
                   help="start below the stairs facing them, or on the upper floor backing onto them")
    p.add_argument("--heading-error", default="0", metavar="DEG",
                   help="heading error ϕ at the start in degrees, + = yawed left (default 0)")
    p.add_argument("--rerun", default="off", metavar="MODE", help=f"rerun logging: {RERUN_CHOICES} (default off)")
    p.add_argument("--recording-id", metavar="ID",
                   help="rerun recording id (give the agent the same one to log into one recording)")
    p.add_argument("--duration", metavar="S", help="stop after this much simulated time in seconds")
    p.add_argument("--ros2", action="store_true",
                   help="speak the robot's ROS 2 topics (rmw_zenoh; the profile's [ros2] table) instead of the "
                        "hardware contract's keys: a mock of a ROS 2 robot for `stairpilot driver ros2`")
    add_zenoh_arguments(p)


def _choice(option: str, raw: str, allowed: tuple[str, ...]) -> str:
    if raw not in allowed:
        raise UserError(f"--{option} must be one of {', '.join(allowed)}, got {raw!r}")
    return raw


def run(args: argparse.Namespace) -> int:
    from robot_agent.drivers.sim.node import main  # zenoh and rerun load only when the node runs

    robot = profiles.load_robot(args.robot)
    stairs = profiles.load_stairs(args.stairs)
    seed = parse_seed(args.seed)
    noise = _choice("noise", args.noise, NOISE_PRESETS)
    placement = _choice("placement", args.placement, PLACEMENTS)
    heading_deg = number("--heading-error", args.heading_error, "degrees")
    if not abs(heading_deg) < 90.0:
        raise UserError(f"--heading-error must be within ±90°, got {args.heading_error!r}")
    duration = None
    if args.duration is not None:
        duration = number("--duration", args.duration, "seconds")
        if duration <= 0:
            raise UserError(f"--duration must be more than 0 s, got {args.duration!r}")
    target = parse_rerun(args.rerun)
    hardware: dict = {}
    if args.ros2:
        from robot_agent.drivers.ros2.mapping import require_mapping
        from robot_agent.drivers.sim.ros2_node import Ros2Hardware

        require_mapping(robot)  # one line, exit 2, for a profile without [ros2]
        hardware["hardware"] = Ros2Hardware
    config, port = zenoh_target(args)
    with stop_on_signals() as stop:
        return main(config, robot, stairs, args.robot_id or robot.name, seed, noise=noise, placement=placement,
                    heading_error_rad=math.radians(heading_deg), zenoh_port=port, rerun=target,
                    recording_id=args.recording_id, duration_s=duration, stop=stop, **hardware)
