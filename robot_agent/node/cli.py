"""``stairpilot agent``: the robot agent (autonomy core) as a zenoh node.

Argument parsing only; the node is :func:`robot_agent.node.agent_node.main`. SIGTERM
and SIGINT stop it cleanly (one last stop command to the driver, session
closed, rerun flushed), exit 0. Bad input (the robot profile, the robot id, the
zenoh config, a flag) is one line on stderr, exit 2.

Secure unless told otherwise: a ``--zenoh-config`` with an endpoint off loopback
must have TLS with mTLS (and, to listen there, access control), checked by
:func:`shared.security.policy.check_endpoints` before anything is opened; else
exit 2 with one line saying what is missing. ``--insecure`` starts anyway: a
warning on stderr at every start, and the agent says so in an info event at
start and every ``INSECURE_NOTE_PERIOD_S`` (docs/security.md).
"""

from __future__ import annotations

import argparse

from shared.rerun_target import RERUN_CHOICES, parse_rerun
from shared import keys, profiles
from shared.errors import UserError
from shared.logs import node_logger
from shared.proc import stop_on_signals
from shared.security.policy import check_endpoints
from shared.zenoh_config import add_zenoh_arguments, zenoh_target

ACTUATOR_QOS = ("drop", "block")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default="kenaf", help="robot profile name or path (default: kenaf)")
    p.add_argument("--robot-id", metavar="ID", help="zenoh robot id (default: the robot profile's name)")
    p.add_argument("--rerun", default="off", metavar="MODE", help=f"rerun logging: {RERUN_CHOICES} (default off)")
    p.add_argument("--recording-id", metavar="ID",
                   help="rerun recording id (give the simulator the same one to log into one recording)")
    p.add_argument("--no-shock-mitigation", action="store_true",
                   help="keep eq. (5)'s flipper angles through the pitch-down phases (the paper's baseline)")
    p.add_argument("--actuator-qos", default="drop", metavar="|".join(ACTUATOR_QOS),
                   help="congestion control of the actuator commands (default drop: the newest wins)")
    p.add_argument("--insecure", action="store_true",
                   help="start even when a --zenoh-config endpoint off loopback lacks TLS, mTLS or access "
                        "control (a warning at every start, and an info event consoles show)")
    p.add_argument("--stall-on-signal", metavar="S",
                   help="fault injection: each SIGUSR1 stalls the control loop S seconds, its watchdog "
                        "running on (mission --live --inject agent_stall)")
    add_zenoh_arguments(p)


def security_warning(config, insecure: bool) -> str | None:
    """None when the zenoh config may be opened (the loopback defaults always may: ``config``
    None), the warning when only ``insecure`` lets it; InsecureConfig (exit 2) otherwise."""
    if config is None:
        return None
    return check_endpoints(config, insecure=insecure)


def run(args: argparse.Namespace) -> int:
    from robot_agent.node.agent_node import main  # zenoh loads only when the node runs

    robot = profiles.load_robot(args.robot)
    robot_id = args.robot_id or robot.name
    try:
        keys.check_robot_id(robot_id)
    except keys.BadRobotId as exc:
        raise UserError(f"--robot-id: {exc}") from None
    if args.actuator_qos not in ACTUATOR_QOS:
        raise UserError(f"--actuator-qos must be one of {', '.join(ACTUATOR_QOS)}, got {args.actuator_qos!r}")
    stall = None
    if args.stall_on_signal is not None:
        from shared.cli_args import number

        stall = number("--stall-on-signal", args.stall_on_signal, "seconds")
        if not 0.0 < stall <= 10.0:
            raise UserError(f"--stall-on-signal must be more than 0 and at most 10 s, got {args.stall_on_signal!r}")
    target = parse_rerun(args.rerun)
    config, port = zenoh_target(args)
    warning = security_warning(config, args.insecure)  # before anything is opened
    if warning:
        node_logger("agent").warning("warning: %s", warning)
    with stop_on_signals() as stop:
        return main(config, robot, robot_id, target, zenoh_port=port, recording_id=args.recording_id,
                    shock_mitigation=not args.no_shock_mitigation, actuator_congestion=args.actuator_qos,
                    stop=stop, security_note=warning, stall_on_signal_s=stall)
