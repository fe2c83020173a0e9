"""Every zenoh key expression of stairpilot, declared once.

Layout: ``stairpilot/<robot_id>/<channel>``. The hardware boundary is
``hw/sensors`` (driver -> agent) and ``hw/actuators`` (agent -> driver);
``sim/truth`` is the simulator's ground truth (tests and rerun only).
"""

from __future__ import annotations

import re

ROOT = "stairpilot"
ROBOT_ID_PATTERN = re.compile(r"^[A-Za-z0-9_-]{1,64}$")

SENSORS = "hw/sensors"
ACTUATORS = "hw/actuators"
TRUTH = "sim/truth"
SIM_STATUS = "sim/status"
SIM_FAILURES = "sim/failures"  # ground-truth failures the simulator judged (GroundTruthFailure)
TELEMETRY = "telemetry"
EVENTS = "events"
COMMAND = "cmd"  # queryables: stairpilot/<id>/cmd/<command name>
HEARTBEAT = "operator/heartbeat"
MANUAL = "operator/manual"
ALIVE = "alive"  # liveliness token of an agent
SIM_ALIVE = "sim/alive"  # liveliness token of the simulator driver node (`stairpilot sim`)


class BadRobotId(ValueError):
    pass


def check_robot_id(robot_id: str) -> str:
    if not isinstance(robot_id, str) or not ROBOT_ID_PATTERN.match(robot_id):
        raise BadRobotId(
            f"robot id {robot_id!r} is not allowed; use 1-64 letters, digits, '_' or '-'"
        )
    return robot_id


def key(robot_id: str, channel: str) -> str:
    return f"{ROOT}/{check_robot_id(robot_id)}/{channel}"


def sensors(robot_id: str) -> str:
    return key(robot_id, SENSORS)


def actuators(robot_id: str) -> str:
    return key(robot_id, ACTUATORS)


def truth(robot_id: str) -> str:
    return key(robot_id, TRUTH)


def sim_status(robot_id: str) -> str:
    return key(robot_id, SIM_STATUS)


def sim_failures(robot_id: str) -> str:
    return key(robot_id, SIM_FAILURES)


def telemetry(robot_id: str) -> str:
    return key(robot_id, TELEMETRY)


def events(robot_id: str) -> str:
    return key(robot_id, EVENTS)


def command(robot_id: str, name: str) -> str:
    return key(robot_id, f"{COMMAND}/{name}")


def all_commands(robot_id: str) -> str:
    return key(robot_id, f"{COMMAND}/*")


def heartbeat(robot_id: str) -> str:
    return key(robot_id, HEARTBEAT)


def manual(robot_id: str) -> str:
    return key(robot_id, MANUAL)


def alive(robot_id: str) -> str:
    return key(robot_id, ALIVE)


def sim_alive(robot_id: str) -> str:
    return key(robot_id, SIM_ALIVE)


ALL_ALIVE = f"{ROOT}/*/{ALIVE}"
ALL_TELEMETRY = f"{ROOT}/*/{TELEMETRY}"  # every robot's (monitor)
ALL_EVENTS = f"{ROOT}/*/{EVENTS}"
ALL_SIM_FAILURES = f"{ROOT}/*/{SIM_FAILURES}"


def robot_id_of(key_expr: str) -> str | None:
    """The robot id in a stairpilot key, or None when the key is not ours."""
    parts = str(key_expr).split("/")
    if len(parts) >= 3 and parts[0] == ROOT and ROBOT_ID_PATTERN.match(parts[1]):
        return parts[1]
    return None
