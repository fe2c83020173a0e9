"""``stairpilot console``: open the operator console (Textual TUI) on this machine's zenoh peers."""

from __future__ import annotations

import argparse
import getpass
import math
import re
import socket

from shared import keys
from shared.errors import UserError
from shared.profiles import load_robot, load_stairs
from shared.security import policy
from shared.zenoh_config import add_zenoh_arguments, open_local_session, open_session, zenoh_target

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
    s = load_stairs(stairs_name)
    return {"incline": f"{math.degrees(s.incline):.4g}", "pitch": f"{s.pitch * 1000.0:.4g}", "steps": str(s.steps)}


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

    with (open_session(config) if config is not None else open_local_session(port)) as session:
        app = make_app(session, args.robot_id, operator, args.observer, robot=robot, initial_form=form,
                       open_loopback=policy.open_loopback(config))
        app.run()
    return 0
