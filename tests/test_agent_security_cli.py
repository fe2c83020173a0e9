"""``stairpilot agent`` is secure unless told otherwise (robot_agent/node/cli.py).

Nothing here binds or sends to an address off loopback: the agent's ``main`` (which opens the
session) is replaced by a recorder, so the refusal is shown to happen before anything opens,
and ``--insecure`` is shown to reach the node as a note. The node's own saying so is shown on
loopback sessions. The off-loopback addresses are TEST-NET-1 (192.0.2.0/24, RFC 5737):
assigned to no machine.
"""

from __future__ import annotations

import json

import pytest

import robot_agent.node.agent_node as agent_node
from robot_agent.node.agent_node import INSECURE_NOTE_PERIOD_S, AgentNode
from shared import messages as m
from shared.cli import main
from shared.profiles import load_robot

OFF = "192.0.2.7"  # TEST-NET-1: never reached


@pytest.fixture
def opened(monkeypatch):
    """Replaces the node's main: records its keyword arguments instead of opening a session."""
    calls: list[dict] = []

    def fake_main(config, robot, robot_id, rerun=None, **kw):
        calls.append({"config": config, "robot_id": robot_id, **kw})
        return 0

    monkeypatch.setattr(agent_node, "main", fake_main)
    return calls


def write(tmp_path, config: dict) -> str:
    path = tmp_path / "agent.json5"
    path.write_text(json.dumps(config))
    return str(path)


PLAIN_OFF_LOOPBACK = {"mode": "peer", "listen": {"endpoints": [f"tcp/{OFF}:7447"]},
                      "scouting": {"multicast": {"enabled": False}}}


def test_an_endpoint_off_loopback_without_tls_is_refused_before_anything_opens(tmp_path, capsys, opened):
    assert main(["agent", "--robot-id", "r1", "--zenoh-config", write(tmp_path, PLAIN_OFF_LOOPBACK)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    assert line.startswith("stairpilot agent: error: insecure zenoh config:")
    assert f"tcp/{OFF}:7447 is off loopback and not tls/" in line
    assert "root_ca_certificate" in line and "enable_mtls: true" in line
    assert 'access_control is not enabled with default_permission "deny"' in line and "--insecure" in line
    assert opened == []  # refused before the session would have been opened


def test_a_connect_endpoint_off_loopback_without_mtls_is_refused(tmp_path, capsys, opened):
    config = {"mode": "client", "connect": {"endpoints": [f"tls/{OFF}:7447"]},
              "scouting": {"multicast": {"enabled": False}},
              "transport": {"link": {"tls": {"root_ca_certificate": "/k/ca.pem"}}}}
    assert main(["agent", "--robot-id", "r1", "--zenoh-config", write(tmp_path, config)]) == 2
    line = capsys.readouterr().err.strip()
    assert "lacks enable_mtls: true, connect_certificate, connect_private_key" in line and opened == []


def test_with_insecure_it_starts_warns_and_the_node_is_told(tmp_path, capsys, opened):
    path = write(tmp_path, PLAIN_OFF_LOOPBACK)
    for _start in range(2):  # on every start
        assert main(["agent", "--robot-id", "r1", "--insecure", "--zenoh-config", path]) == 0
        err = capsys.readouterr().err
        assert "warning: insecure zenoh config allowed by --insecure:" in err and f"tcp/{OFF}:7447" in err
    assert len(opened) == 2
    assert opened[0]["security_note"].startswith("insecure zenoh config allowed by --insecure:")


def test_the_loopback_defaults_and_the_generated_robot_config_need_no_flag(tmp_path, capsys, opened):
    assert main(["agent", "--robot-id", "r1", "--zenoh-port", "7600"]) == 0  # this machine's loopback peers
    assert main(["keys", "init", str(tmp_path / "k"), "--robot", "r1", "--operator", "alice",
                 "--router-endpoint", f"tls/{OFF}:7447"]) == 0
    # the robot's config connects off loopback, with TLS and mTLS, and listens nowhere: allowed
    assert main(["agent", "--robot-id", "r1", "--zenoh-config", str(tmp_path / "k" / "r1.json5")]) == 0
    assert [c["security_note"] for c in opened] == [None, None]
    assert "warning" not in capsys.readouterr().err


# ---------------------------------------------------------------- the node says so


def test_an_insecure_agent_says_so_in_an_info_event_at_start_and_every_period(zenoh_pair):
    robot_session, _operator = zenoh_pair
    note = "insecure zenoh config allowed by --insecure: tcp/192.0.2.7:7447 is off loopback and not tls/"
    node = AgentNode(robot_session, load_robot("kenaf"), "insecure", say=lambda line: None,
                     security_note=note).open()
    try:
        said: list[m.Event] = []
        for i, t in enumerate((100.0, 100.005, 100.0 + INSECURE_NOTE_PERIOD_S)):
            node.step(t)
            said += [e for e in node.core.events if e.kind is m.EventKind.INFO and e.text.startswith("INSECURE")]
            assert len(said) == (1, 1, 2)[i]
        assert note in said[0].text
    finally:
        node.close()


def test_a_secure_agent_says_nothing_of_the_kind(zenoh_pair):
    node = AgentNode(zenoh_pair[0], load_robot("kenaf"), "secure", say=lambda line: None).open()
    try:
        node.step(100.0)
        assert not [e for e in node.core.events if "INSECURE" in e.text]
    finally:
        node.close()


def test_the_flag_is_in_the_help(capsys):
    with pytest.raises(SystemExit):
        main(["agent", "--help"])
    assert "--insecure" in capsys.readouterr().out


