"""Every zenoh key expression of stairpilot, declared once.

Layout: ``stairpilot/<robot_id>/<channel>``. The hardware boundary is
``hw/sensors`` (driver -> agent) and ``hw/actuators`` (agent -> driver);
``sim/truth`` is the simulator's ground truth (tests and rerun only).

Operator-bound keys (docs/security.md): a heartbeat, a manual setpoint or a
command carries the operator's (or observer's) name in its key, so the
router's access control can allow operator alice's certificate only the keys
with ``<name>`` = alice: ``op/<name>/heartbeat``, ``op/<name>/manual``,
``cmd/<command>/<name>``. The agent subscribes and serves them with the
``any_operator_*`` wildcards and acts for the name in the key (:func:`operator_of`).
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
STATE = "state"  # queryable: the robot's state now (RobotState), for late joiners
COMMAND = "cmd"  # queryables: stairpilot/<id>/cmd/<command name>
HEARTBEAT = "operator/heartbeat"
MANUAL = "operator/manual"
ALIVE = "alive"  # liveliness token of an agent
SIM_ALIVE = "sim/alive"  # liveliness token of the simulator driver node (`stairpilot sim`)
OPERATOR = "op"  # operator-bound puts: stairpilot/<id>/op/<name>/heartbeat|manual
OPERATOR_HEARTBEAT = "heartbeat"
OPERATOR_MANUAL = "manual"
HARDWARE = "hw"  # stairpilot/<id>/hw/**: robot-local only, never from the network
# An identity name (operator, observer) is one key chunk, like a robot id: no '/',
# no wildcard, no '@' or '$' (zenoh's verbatim and DSL markers).
NAME_PATTERN = ROBOT_ID_PATTERN


class BadRobotId(ValueError):
    pass


class BadName(ValueError):
    pass


def check_robot_id(robot_id: str) -> str:
    if not isinstance(robot_id, str) or not ROBOT_ID_PATTERN.match(robot_id):
        raise BadRobotId(
            f"robot id {robot_id!r} is not allowed; use 1-64 letters, digits, '_' or '-'"
        )
    return robot_id


def check_name(name: str, what: str = "operator name") -> str:
    """``name`` if it may stand in a key as an operator's or observer's name, else BadName."""
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise BadName(f"{what} {name!r} is not allowed; use 1-64 letters, digits, '_' or '-'")
    return name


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


def state(robot_id: str) -> str:
    """``stairpilot/<id>/state``: the agent's queryable snapshot of the robot's state."""
    return key(robot_id, STATE)


# The unbound keys of schema 1 (no name in the key). Nothing serves or subscribes them any more:
# the client and the agent use the operator-bound keys below, and the router's access control
# allows them to no one. Kept so that tests can show both (tests/test_router_acl.py).


def command(robot_id: str, name: str) -> str:
    """Legacy ``cmd/<name>`` (unbound): nobody serves it; use :func:`operator_command`."""
    return key(robot_id, f"{COMMAND}/{name}")


def all_commands(robot_id: str) -> str:
    """Legacy ``cmd/*`` (unbound); the agent serves :func:`any_operator_command`."""
    return key(robot_id, f"{COMMAND}/*")


def heartbeat(robot_id: str) -> str:
    """Legacy ``operator/heartbeat`` (unbound): nobody subscribes; use :func:`operator_heartbeat`."""
    return key(robot_id, HEARTBEAT)


def manual(robot_id: str) -> str:
    """Legacy ``operator/manual`` (unbound): nobody subscribes; use :func:`operator_manual`."""
    return key(robot_id, MANUAL)


def alive(robot_id: str) -> str:
    return key(robot_id, ALIVE)


def sim_alive(robot_id: str) -> str:
    return key(robot_id, SIM_ALIVE)


def operator_heartbeat(robot_id: str, name: str) -> str:
    """``stairpilot/<id>/op/<name>/heartbeat``: operator ``name``'s heartbeat to this robot."""
    return key(robot_id, f"{OPERATOR}/{check_name(name)}/{OPERATOR_HEARTBEAT}")


def operator_manual(robot_id: str, name: str) -> str:
    """``stairpilot/<id>/op/<name>/manual``: operator ``name``'s manual setpoints."""
    return key(robot_id, f"{OPERATOR}/{check_name(name)}/{OPERATOR_MANUAL}")


def operator_command(robot_id: str, command: str, name: str) -> str:
    """``stairpilot/<id>/cmd/<command>/<name>``: ``command`` (a tag) queried by ``name``."""
    return key(robot_id, f"{COMMAND}/{check_name(command, 'command name')}/{check_name(name)}")


def any_operator_heartbeat(robot_id: str) -> str:
    """What the agent subscribes: every operator's heartbeat to this robot."""
    return key(robot_id, f"{OPERATOR}/*/{OPERATOR_HEARTBEAT}")


def any_operator_manual(robot_id: str) -> str:
    return key(robot_id, f"{OPERATOR}/*/{OPERATOR_MANUAL}")


def any_operator_command(robot_id: str) -> str:
    """What the agent serves: every command from every operator (``cmd/*/*``)."""
    return key(robot_id, f"{COMMAND}/*/*")


AGENT_PAIRING = "hw/agent"  # liveliness: stairpilot/<id>/hw/agent/<key id>, the agent's signing key
KEY_ID_PATTERN = re.compile(r"^[0-9a-f]{64}$")  # an Ed25519 public key, hex


def agent_pairing(robot_id: str, key_id: str) -> str:
    """``stairpilot/<id>/hw/agent/<key id>``: the liveliness token by which an agent offers its
    drivers the public key its actuator commands are signed with (shared.security.hwlink).
    Under ``hw/``: robot-local, denied at the router."""
    if not isinstance(key_id, str) or not KEY_ID_PATTERN.match(key_id):
        raise ValueError(f"key id {key_id!r} is not allowed; use 64 lowercase hex digits")
    return key(robot_id, f"{AGENT_PAIRING}/{key_id}")


def any_agent_pairing(robot_id: str) -> str:
    """What a driver watches (liveliness, with history): every agent's pairing token for its robot."""
    return key(robot_id, f"{AGENT_PAIRING}/*")


def pairing_key_id_of(key_expr: str) -> str | None:
    """The key id in a pairing token's key, or None when the key is not one (or not concrete)."""
    parts = str(key_expr).split("/")
    if len(parts) != 5 or robot_id_of(key_expr) is None or "/".join(parts[2:4]) != AGENT_PAIRING:
        return None
    return parts[4] if KEY_ID_PATTERN.match(parts[4]) else None


def hardware(robot_id: str) -> str:
    """``stairpilot/<id>/hw/**``: every hardware-boundary key of this robot."""
    return key(robot_id, f"{HARDWARE}/**")


def operator_of(key_expr: str) -> str | None:
    """The operator name in an operator-bound key (heartbeat, manual, command), or None.

    None also for a key that is not concrete there (a wildcard where the name goes).
    """
    parts = str(key_expr).split("/")
    if robot_id_of(key_expr) is None or len(parts) != 5:
        return None
    if parts[2] == OPERATOR and parts[4] in (OPERATOR_HEARTBEAT, OPERATOR_MANUAL):
        name = parts[3]
    elif parts[2] == COMMAND and NAME_PATTERN.match(parts[3]):
        name = parts[4]
    else:
        return None
    return name if NAME_PATTERN.match(name) else None


ALL_ALIVE = f"{ROOT}/*/{ALIVE}"
ALL_TELEMETRY = f"{ROOT}/*/{TELEMETRY}"  # every robot's (monitor)
ALL_EVENTS = f"{ROOT}/*/{EVENTS}"
ALL_STATES = f"{ROOT}/*/{STATE}"
ALL_SIM_FAILURES = f"{ROOT}/*/{SIM_FAILURES}"


def robot_id_of(key_expr: str) -> str | None:
    """The robot id in a stairpilot key, or None when the key is not ours."""
    parts = str(key_expr).split("/")
    if len(parts) >= 3 and parts[0] == ROOT and ROBOT_ID_PATTERN.match(parts[1]):
        return parts[1]
    return None
