"""Command authority: one holder at a time; abort and pause from anyone."""

from __future__ import annotations

import pytest

from robot_agent.core.authority import (
    Authority,
    expire,
    may_command,
    on_heartbeat,
    release_control,
    take_control,
)
from shared import messages
from shared.messages import RefusalCode

DT = 1 / 200
TIMEOUT = 0.5  # kenaf.toml supervisor.heartbeat_timeout_s


def held_by(op: str, t: float = 0.0) -> Authority:
    d = take_control(Authority(), op, t, TIMEOUT)
    assert d.accepted
    return d.state


# ---------------------------------------------------------------- take / release


def test_take_control_when_nobody_holds_it():
    d = take_control(Authority(), "alice", 1.0, TIMEOUT)
    assert d.accepted and d.code is RefusalCode.NONE
    assert d.state.holder == "alice" and d.state.heartbeat_t_s == 1.0


def test_same_operator_taking_again_refreshes_the_beat():
    d = take_control(held_by("alice", 0.0), "alice", 0.4, TIMEOUT)
    assert d.accepted and d.state.holder == "alice" and d.state.heartbeat_t_s == 0.4


def test_contested_take_is_refused_and_names_the_holder():
    a = held_by("alice", 0.0)
    d = take_control(a, "bob", 0.3, TIMEOUT)
    assert not d.accepted and d.code is RefusalCode.CONTROL_HELD
    assert "alice" in d.text
    assert d.state is a  # a refused command changes nothing


@pytest.mark.parametrize("age,granted", [(0.5, False), (0.5 + DT, True), (3.0, True)])
def test_take_over_from_a_holder_whose_heartbeat_is_stale(age, granted):
    d = take_control(held_by("alice", 0.0), "bob", age, TIMEOUT)
    assert d.accepted is granted
    assert d.state.holder == ("bob" if granted else "alice")
    if granted:
        assert "alice" in d.text


@pytest.mark.parametrize("bad", ["", "has space", "x" * 65, "a/b"])
def test_malformed_operator_id_is_refused(bad):
    d = take_control(Authority(), bad, 0.0, TIMEOUT)
    assert not d.accepted and d.code is RefusalCode.MALFORMED and d.state == Authority()
    assert "letters" in d.text


def test_release_only_by_the_holder():
    a = held_by("alice")
    d = release_control(a, "bob", 0.1)
    assert not d.accepted and d.code is RefusalCode.NOT_IN_CONTROL and d.state is a
    assert "alice" in d.text
    d = release_control(a, "alice", 0.1)
    assert d.accepted and d.state.holder is None and d.state.heartbeat_t_s is None
    d2 = release_control(d.state, "alice", 0.2)
    assert not d2.accepted and d2.code is RefusalCode.NOT_IN_CONTROL


def test_after_release_another_operator_may_take_control():
    a = release_control(held_by("alice"), "alice", 0.1).state
    assert take_control(a, "bob", 0.11, TIMEOUT).accepted


# ---------------------------------------------------------------- heartbeats and expiry


def test_only_the_holders_heartbeat_counts():
    a = held_by("alice", 0.0)
    a = on_heartbeat(a, "bob", 0.3)
    a = on_heartbeat(a, "carol", 0.35)
    assert a.heartbeat_t_s == 0.0 and a.ignored_beats == 2
    a = on_heartbeat(a, "alice", 0.4)
    assert a.heartbeat_t_s == 0.4


def test_heartbeats_with_nobody_in_control_are_ignored():
    a = on_heartbeat(Authority(), "alice", 1.0)
    assert a.holder is None and a.heartbeat_t_s is None and a.ignored_beats == 1


def test_holder_beating_every_tick_never_expires():
    a = held_by("alice", 0.0)
    for k in range(1, 1000):
        a = on_heartbeat(a, "alice", k * DT)
        a, lost = expire(a, k * DT, TIMEOUT)
        assert not lost
    assert a.holder == "alice"


def test_expiry_after_the_timeout_within_one_tick():
    a = held_by("alice", 0.0)
    lost_at = None
    for k in range(1, 400):
        a, lost = expire(a, k * DT, TIMEOUT)
        if lost:
            lost_at = k
            break
    assert lost_at is not None and 0.5 < lost_at * DT <= 0.5 + DT + 1e-12
    assert a.holder is None
    a, lost = expire(a, 10.0, TIMEOUT)  # nobody to lose any more
    assert not lost


def test_another_operators_beats_do_not_keep_the_holder_alive():
    a = held_by("alice", 0.0)
    for k in range(1, 200):
        a = on_heartbeat(a, "bob", k * DT)
    a, lost = expire(a, 199 * DT, TIMEOUT)
    assert lost and a.holder is None


# ---------------------------------------------------------------- may_command


HOLDER_ONLY = ["set_stairs", "arm", "start", "resume", "reset", "manual_override", "manual_setpoint", "disarm"]
ANYONE = ["abort", "pause"]


@pytest.mark.parametrize("command", HOLDER_ONLY)
@pytest.mark.parametrize("state,op,allowed", [
    (Authority(), "alice", False),  # nobody holds control
    (Authority(holder="alice", heartbeat_t_s=0.0), "alice", True),
    (Authority(holder="alice", heartbeat_t_s=0.0), "bob", False),
])
def test_moving_commands_only_from_the_holder(command, state, op, allowed):
    ok, code, text = may_command(state, op, command)
    assert ok is allowed
    if allowed:
        assert code is RefusalCode.NONE
    else:
        assert code is RefusalCode.NOT_IN_CONTROL and command in text


@pytest.mark.parametrize("command", ANYONE)
@pytest.mark.parametrize("state,op", [
    (Authority(), "alice"),
    (Authority(holder="alice", heartbeat_t_s=0.0), "alice"),
    (Authority(holder="alice", heartbeat_t_s=0.0), "bob"),
])
def test_abort_and_pause_from_anyone(command, state, op):
    assert may_command(state, op, command) == (True, RefusalCode.NONE, "")


def test_unknown_command_is_refused_and_lists_the_known_ones():
    ok, code, text = may_command(Authority(holder="alice", heartbeat_t_s=0.0), "alice", "fly")
    assert not ok and code is RefusalCode.UNKNOWN_COMMAND and "'fly'" in text and "abort" in text


def test_every_wire_command_is_classified():
    tags = {c.__struct_config__.tag for c in messages.Command.__args__}
    for tag in tags:
        ok, code, _ = may_command(Authority(), "alice", tag)
        assert code is not RefusalCode.UNKNOWN_COMMAND, tag
