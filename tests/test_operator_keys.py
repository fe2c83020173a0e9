"""The operator-bound keys of shared/keys.py: the name is a key chunk the router's ACL can match."""

from __future__ import annotations

import pytest

from shared import keys


def test_operator_bound_keys_carry_the_name():
    assert keys.operator_heartbeat("r1", "alice") == "stairpilot/r1/op/alice/heartbeat"
    assert keys.operator_manual("r1", "alice") == "stairpilot/r1/op/alice/manual"
    assert keys.operator_command("r1", "start", "alice") == "stairpilot/r1/cmd/start/alice"


def test_the_agent_side_wildcards_cover_every_operator():
    assert keys.any_operator_heartbeat("r1") == "stairpilot/r1/op/*/heartbeat"
    assert keys.any_operator_manual("r1") == "stairpilot/r1/op/*/manual"
    assert keys.any_operator_command("r1") == "stairpilot/r1/cmd/*/*"
    assert keys.hardware("r1") == "stairpilot/r1/hw/**"


def test_the_old_keys_are_still_there():
    assert keys.heartbeat("r1") == "stairpilot/r1/operator/heartbeat"
    assert keys.command("r1", "start") == "stairpilot/r1/cmd/start"


@pytest.mark.parametrize("name", ["", "a/b", "*", "**", "a*", "$x", "@x", "a b", "x" * 65, "a?b", "a#b"])
def test_a_name_that_is_not_one_plain_key_chunk_is_refused(name):
    with pytest.raises(keys.BadName):
        keys.operator_heartbeat("r1", name)
    with pytest.raises(keys.BadName):
        keys.operator_command("r1", "start", name)


def test_a_bad_command_name_or_robot_id_is_refused():
    with pytest.raises(keys.BadName):
        keys.operator_command("r1", "st/art", "alice")
    with pytest.raises(keys.BadRobotId):
        keys.operator_manual("r/1", "alice")


@pytest.mark.parametrize("key_expr, name", [
    ("stairpilot/r1/op/alice/heartbeat", "alice"),
    ("stairpilot/r1/op/alice/manual", "alice"),
    ("stairpilot/r1/cmd/abort/bob", "bob"),
    ("stairpilot/r1/op/*/heartbeat", None),  # a wildcard is nobody
    ("stairpilot/r1/cmd/*/alice", None),
    ("stairpilot/r1/cmd/start/*", None),
    ("stairpilot/r1/op/alice/other", None),
    ("stairpilot/r1/cmd/start", None),  # the old, unbound key
    ("stairpilot/r1/operator/heartbeat", None),
    ("other/r1/op/alice/heartbeat", None),
])
def test_operator_of(key_expr, name):
    assert keys.operator_of(key_expr) == name
