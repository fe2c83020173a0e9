"""``stairpilot console``: open the operator console (Textual TUI) on this machine's zenoh peers.

Before the screen opens it asks the robot for its state (``stairpilot/<id>/state``,
when the robot is named or is the only one alive): a console that joins a robot
another console controls opens as an observer, its stairs form is filled with
the stairs the robot uses, and the event log starts with where the robot stands
(a hold and its reason among it) — what it would have seen had it been there.
"""

from __future__ import annotations

import argparse
import math
import getpass
import re
import socket
from dataclasses import dataclass, field

from shared import keys
from shared.errors import UserError
from shared.messages import ID_PATTERN, ID_RULE, RobotState, StairsInUse
from shared.profiles import load_robot, load_stairs
from shared.security import policy
from shared.zenoh_config import LOOPBACK, add_zenoh_arguments, open_local_session, open_session, zenoh_target

NAME_RULE = "1-64 letters, digits, '_' or '-'"  # keys.check_name: the name goes into the keys


def default_operator(observer: bool = False, config=None) -> str:
    """The operator name: the common name of the certificate ``config`` connects with (on a
    secured network the router allows only that name), else ``user-host`` made into a valid
    name (``-observer`` appended for an observer)."""
    cert = policy.certificate_path(config)
    if cert:
        try:
            from shared.security.certs import common_name_of, load_certificate

            return keys.check_name(common_name_of(load_certificate(cert)))
        except (OSError, ValueError, IndexError):
            pass  # unreadable or not a name: zenoh will say what is wrong with the file
    try:
        user = getpass.getuser()
    except Exception:  # no user name in this environment (a container): any name will do
        user = "operator"
    raw = f"{user}-{socket.gethostname()}"
    ident = re.sub(r"[^A-Za-z0-9_-]", "-", raw)[:55] or "operator"
    return f"{ident}-observer" if observer else ident


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot-id", metavar="ID",
                   help="the robot to open (default: the only one alive; [n] cycles when several are)")
    p.add_argument("--operator", metavar="NAME",
                   help=f"operator name, in every key this console sends on ({NAME_RULE}; default: the "
                        "--zenoh-config certificate's name, else user-host)")
    p.add_argument("--observer", action="store_true",
                   help="watch only: never take control; moving commands are refused here (abort still works)")
    p.add_argument("--robot", default="kenaf", metavar="PROFILE",
                   help="robot profile for the form's checks and the local plan preview (default: kenaf)")
    p.add_argument("--stairs", metavar="PROFILE",
                   help="fill the stairs form from a stair profile, e.g. paper-30-200 (it is not sent until [s])")
    add_zenoh_arguments(p)


def initial_form(stairs_name: str | None) -> dict[str, str] | None:
    if stairs_name is None:
        return None
    from console.presets import Preset

    return Preset.of(stairs_name, load_stairs(stairs_name)).texts()


def form_of(stairs: StairsInUse) -> dict[str, str]:
    """The stairs form's fields (degrees, millimetres, count) for stairs in SI."""
    return {"incline": f"{math.degrees(stairs.incline_rad):.4g}", "pitch": f"{stairs.pitch_m * 1000.0:.4g}",
            "steps": str(stairs.steps)}


@dataclass(frozen=True)
class Join:
    """How this console opens on a robot, from the robot's state when it joins."""

    observer: bool
    form: dict[str, str] | None
    lines: list[str] = field(default_factory=list)  # the first lines of the event log


def join_plan(robot_id: str | None, state: RobotState | None, observer: bool, form: dict[str, str] | None,
              stairs_flag: str | None) -> Join:
    """Pure. A robot that another console controls makes this one an observer (it could only be
    refused control); its stairs fill the form unless the operator named stairs (an observer's form
    always shows the robot's: it cannot send others)."""
    if state is None:
        return Join(observer, form)
    from console.monitor.monitor import describe_state, format_stairs

    lines = [f"{robot_id} when this console joined: {describe_state(state)}"]
    if state.controller and not observer:
        observer = True
        lines.append(f"{robot_id} is controlled by '{state.controller}' from another console: this console "
                     "opened as an observer (it never takes control; abort F9 and pause still work)")
    if state.stairs is not None and (observer or stairs_flag is None):
        form = form_of(state.stairs)
        lines.append(f"stairs form filled with the stairs {robot_id} uses: {format_stairs(state.stairs)}")
    return Join(observer, form, lines)


def _joined_robot(session, robot_id: str | None) -> tuple[str | None, RobotState | None]:
    """The robot this console will open (named, or the only one alive) and its state now."""
    from shared.discovery import discover, fetch_state

    if robot_id is None:
        alive = discover(session, 0.5)
        robot_id = alive[0] if len(alive) == 1 else None
    return robot_id, (fetch_state(session, robot_id) if robot_id is not None else None)


def run(args: argparse.Namespace) -> int:
    if args.robot_id is not None:
        try:
            keys.check_robot_id(args.robot_id)
        except keys.BadRobotId as exc:
            raise UserError(f"--robot-id: {exc}") from None
    config, port = zenoh_target(args)
    operator = args.operator if args.operator is not None else default_operator(args.observer, config)
    try:
        keys.check_name(operator)
    except keys.BadName:
        raise UserError(f"--operator {operator!r} is not allowed; use {NAME_RULE}") from None
    robot = load_robot(args.robot)
    form = initial_form(args.stairs)
    from console.app import make_app  # Textual only once the arguments are good

    status = f"zenoh config {args.zenoh_config}" if args.zenoh_config else f"zenoh {LOOPBACK}:{port}"
    with (open_session(config) if config is not None else open_local_session(port)) as session:
        robot_id, state = _joined_robot(session, args.robot_id)
        join = join_plan(robot_id, state, args.observer, form, args.stairs)
        if join.observer and not args.observer and args.operator is None:
            operator = default_operator(observer=True, config=config)
        app = make_app(session, args.robot_id, operator, join.observer, robot=robot, initial_form=join.form,
                       status_note=status, start_lines=join.lines, open_loopback=policy.open_loopback(config))
        app.run()
    return 0
