"""Command authority: one operator holds control at a time (pure, no I/O).

The holder is the only operator whose commands may move or change the robot
and whose heartbeat keeps it moving; ``abort`` and ``pause`` are taken from
anyone, because they only ever take motion away (docs/safety.md). Times are the
agent's clock in seconds (arrival times, never the sender's stamps).

The supervisor's heartbeat input is ``Authority.heartbeat_t_s`` (None when
nobody holds control), so losing or releasing control while armed or moving
holds the robot (``heartbeat_lost``) with the same timeout as :func:`expire`.
"""

from __future__ import annotations

from typing import NamedTuple

import msgspec
from msgspec.structs import replace

from robot_agent.core.supervisor import TIME_EPS_S
from shared.messages import ID_PATTERN, ID_RULE, RefusalCode

# Commands that move or change the robot: only from the holder.
HOLDER_ONLY_COMMANDS = frozenset({
    "set_stairs", "arm", "start", "resume", "reset", "manual_override", "manual_setpoint", "disarm",
})
# Commands that only stop motion: from anyone. An observer who sees danger must
# not have to win control first; the holder alone may resume.
ANYONE_COMMANDS = frozenset({"abort", "pause"})
# Gated by take_control / release_control themselves.
CONTROL_COMMANDS = frozenset({"take_control", "release_control"})
KNOWN_COMMANDS = HOLDER_ONLY_COMMANDS | ANYONE_COMMANDS | CONTROL_COMMANDS


class Authority(msgspec.Struct, frozen=True):
    """Who holds control. ``Authority()`` is the start: nobody."""

    holder: str | None = None  # operator id, None for nobody
    heartbeat_t_s: float | None = None  # arrival of the holder's newest heartbeat
    ignored_beats: int = 0  # heartbeats from operators who do not hold control


class Decision(NamedTuple):
    """The outcome of a control request; a refusal returns the state unchanged."""

    state: Authority
    accepted: bool
    code: RefusalCode
    text: str


def _age(state: Authority, t_s: float) -> float:
    return t_s - state.heartbeat_t_s if state.heartbeat_t_s is not None else float("inf")


def _holder_lost(state: Authority, t_s: float, timeout_s: float) -> bool:
    return state.holder is not None and _age(state, t_s) > timeout_s + TIME_EPS_S


def _bad_id(operator_id: str) -> str:
    if isinstance(operator_id, str) and ID_PATTERN.fullmatch(operator_id):
        return ""
    return f"operator id {operator_id!r} is not allowed; expected {ID_RULE}"


def take_control(state: Authority, operator_id: str, t_s: float, timeout_s: float) -> Decision:
    """Take control: granted if nobody holds it, the caller already does, or the
    holder's heartbeat is older than ``timeout_s``; the request counts as a beat."""
    bad = _bad_id(operator_id)
    if bad:
        return Decision(state, False, RefusalCode.MALFORMED, bad)
    granted = replace(state, holder=operator_id, heartbeat_t_s=t_s)
    if state.holder is None:
        return Decision(granted, True, RefusalCode.NONE, f"'{operator_id}' holds control")
    if state.holder == operator_id:
        return Decision(granted, True, RefusalCode.NONE, f"'{operator_id}' already holds control")
    if _holder_lost(state, t_s, timeout_s):
        return Decision(granted, True, RefusalCode.NONE,
                        f"'{operator_id}' took control from '{state.holder}', whose heartbeat was "
                        f"{_age(state, t_s):.3f} s old (limit {timeout_s:.3f} s)")
    return Decision(state, False, RefusalCode.CONTROL_HELD,
                    f"control is held by '{state.holder}' (heartbeat {_age(state, t_s):.3f} s old); "
                    f"ask them to release it, or wait until their heartbeat is {timeout_s:.3f} s old")


def release_control(state: Authority, operator_id: str, t_s: float) -> Decision:
    """Give control back; only the holder may. Released while moving, the robot holds."""
    if state.holder is None:
        return Decision(state, False, RefusalCode.NOT_IN_CONTROL, "nobody holds control")
    if state.holder != operator_id:
        return Decision(state, False, RefusalCode.NOT_IN_CONTROL,
                        f"only the holder '{state.holder}' may release control")
    return Decision(replace(state, holder=None, heartbeat_t_s=None), True, RefusalCode.NONE,
                    f"'{operator_id}' released control at t = {t_s:.3f} s")


def on_heartbeat(state: Authority, operator_id: str, t_s: float) -> Authority:
    """A heartbeat arrived: it refreshes the holder only; others' are counted, not used."""
    if state.holder is not None and operator_id == state.holder:
        prev = state.heartbeat_t_s
        return replace(state, heartbeat_t_s=t_s if prev is None else max(prev, t_s))
    return replace(state, ignored_beats=state.ignored_beats + 1)


def expire(state: Authority, t_s: float, timeout_s: float) -> tuple[Authority, bool]:
    """Drop a holder whose heartbeat is older than ``timeout_s``: (state, lost).

    The caller holds the robot if it was armed or moving (the supervisor does so
    by itself, seeing no holder heartbeat)."""
    if _holder_lost(state, t_s, timeout_s):
        return replace(state, holder=None, heartbeat_t_s=None), True
    return state, False


def may_command(state: Authority, operator_id: str, command_name: str) -> tuple[bool, RefusalCode, str]:
    """Whether ``operator_id`` may send ``command_name`` now: (allowed, code, text).

    ``command_name`` is a command's wire tag (``"arm"``, ...) or ``"manual_setpoint"``.
    """
    if command_name in ANYONE_COMMANDS or command_name in CONTROL_COMMANDS:
        return True, RefusalCode.NONE, ""
    if command_name not in HOLDER_ONLY_COMMANDS:
        return False, RefusalCode.UNKNOWN_COMMAND, (
            f"unknown command {command_name!r}; known: {', '.join(sorted(KNOWN_COMMANDS))}")
    if state.holder is None:
        return False, RefusalCode.NOT_IN_CONTROL, (
            f"'{command_name}' needs control and nobody holds it; take control first")
    if state.holder != operator_id:
        return False, RefusalCode.NOT_IN_CONTROL, (
            f"'{command_name}' refused: control is held by '{state.holder}'")
    return True, RefusalCode.NONE, ""
