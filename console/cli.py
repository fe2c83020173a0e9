"""``stairpilot console``: open the operator console (Textual TUI) on this machine's zenoh peers."""

from __future__ import annotations

import argparse
import getpass
import re
import socket

from shared import keys
from shared.errors import UserError
from shared.messages import ID_PATTERN, ID_RULE
from shared.profiles import load_robot, load_stairs
from shared.zenoh_config import add_zenoh_arguments, session_from_args


def default_operator(observer: bool = False) -> str:
    """``user@host`` made into a valid operator id (``.observer`` appended for an observer)."""
    try:
        user = getpass.getuser()
    except Exception:  # no user name in this environment (a container): any id will do
        user = "operator"
    raw = f"{user}@{socket.gethostname()}"
    ident = re.sub(r"[^A-Za-z0-9_.@-]", "-", raw)[:55] or "operator"
    return f"{ident}.observer" if observer else ident


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot-id", metavar="ID",
                   help="the robot to open (default: the only one alive; [n] cycles when several are)")
    p.add_argument("--operator", metavar="NAME",
                   help=f"operator id shown to the robot and other consoles ({ID_RULE}; default user@host)")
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


def run(args: argparse.Namespace) -> int:
    if args.robot_id is not None:
        try:
            keys.check_robot_id(args.robot_id)
        except keys.BadRobotId as exc:
            raise UserError(f"--robot-id: {exc}") from None
    operator = args.operator if args.operator is not None else default_operator(args.observer)
    if not ID_PATTERN.fullmatch(operator):
        raise UserError(f"--operator {operator!r} is not allowed; use {ID_RULE}")
    robot = load_robot(args.robot)
    form = initial_form(args.stairs)
    from console.app import make_app  # Textual only once the arguments are good

    with session_from_args(args) as session:
        app = make_app(session, args.robot_id, operator, args.observer, robot=robot, initial_form=form)
        app.run()
    return 0
