"""Zenoh configuration: loopback defaults, the rendezvous topology, config files, bad input."""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import threading

import pytest

from shared.discovery import discover, wait_for_subscriber
from shared.errors import UserError
from shared.zenoh_config import (
    DEFAULT_PORT,
    PORT_ENV,
    add_zenoh_arguments,
    load_config_file,
    make_config,
    open_local_session,
    open_session,
    resolve_port,
    session_from_args,
)

WAIT_S = 5.0  # bound on every wait for zenoh; they normally take milliseconds


def get(config, key: str):
    """A config value as a Python object (zenoh hands it out as JSON text)."""
    return json.loads(config.get_json(key))


def port_is_taken(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
    return False


# ---------------------------------------------------------------- make_config


def test_default_config_is_a_loopback_peer_without_multicast():
    c = make_config(listen_port=7001, connect_ports=[7002, 7003])
    assert get(c, "mode") == "peer"
    assert get(c, "scouting/multicast/enabled") is False
    assert get(c, "scouting/gossip/enabled") is True  # peers learn each other from the hub
    assert get(c, "listen/endpoints") == ["tcp/127.0.0.1:7001"]
    assert get(c, "connect/endpoints") == ["tcp/127.0.0.1:7002", "tcp/127.0.0.1:7003"]
    assert get(c, "transport/link/tx/lease") < 10_000  # shorter than zenoh's default


def test_no_listen_port_means_an_ephemeral_loopback_port():
    assert get(make_config(), "listen/endpoints") == ["tcp/127.0.0.1:0"]


def test_client_mode_only_connects():
    c = make_config(connect_ports=[7002], mode="client")
    assert get(c, "mode") == "client"
    assert get(c, "connect/endpoints") == ["tcp/127.0.0.1:7002"]
    assert get(c, "scouting/multicast/enabled") is False


def test_unknown_mode_names_the_allowed_ones():
    with pytest.raises(UserError, match=r"'flyer' is not allowed; use one of peer, client, router"):
        make_config(mode="flyer")


def test_config_file_replaces_the_defaults_entirely(tmp_path):
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "client", connect: { endpoints: ["tcp/10.1.2.3:7447"] } }  // a router elsewhere\n')
    c = make_config(config_file=f)
    assert get(c, "mode") == "client"
    assert get(c, "connect/endpoints") == ["tcp/10.1.2.3:7447"]
    # none of our loopback defaults leaked in: zenoh's own defaults stand
    assert get(c, "scouting/multicast/enabled") is None
    assert get(c, "transport/link/tx/lease") == 10_000


def test_config_file_with_ports_is_a_programming_error(tmp_path):
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "peer" }')
    with pytest.raises(ValueError, match="replaces the defaults"):
        make_config(config_file=f, listen_port=7001)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('{ mode: "peer", listen: ', "JSON5 syntax error at line 1"),
        ('{ mode: "flyer" }', "unknown variant `flyer`, expected one of `router`, `peer`, `client`"),
        ('{ mode: "peer", nonsense: 3 }', "unknown field `nonsense`"),
    ],
)
def test_bad_config_file_is_one_clear_line(tmp_path, text, expected):
    f = tmp_path / "bad.json5"
    f.write_text(text)
    with pytest.raises(UserError) as err:
        load_config_file(f)
    msg = str(err.value)
    assert str(f) in msg and expected in msg
    assert "\n" not in msg and ".rs:" not in msg  # no Rust source locations, no line art


def test_missing_config_file_says_so(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        load_config_file(tmp_path / "nope.json5")


def test_unusable_endpoint_fails_at_open_with_one_line(tmp_path):
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "peer", listen: { endpoints: ["carrier-pigeon/loft:1"] } }')
    with pytest.raises(UserError, match=r"could not open the zenoh session: .*carrier-pigeon") as err:
        open_session(load_config_file(f))
    assert "\n" not in str(err.value)


# ---------------------------------------------------------------- port resolution


def test_port_comes_from_flag_then_env_then_default():
    assert resolve_port(None, env={}) == DEFAULT_PORT
    assert resolve_port(None, env={PORT_ENV: " 7500 "}) == 7500
    assert resolve_port(7600, env={PORT_ENV: "7500"}) == 7600


@pytest.mark.parametrize("bad", ["abc", "0", "70000", "-1", "7.5"])
def test_bad_env_port_names_the_variable_and_the_range(bad):
    with pytest.raises(UserError, match=rf"{PORT_ENV}: zenoh port '{bad}' is not allowed; use an integer 1-65535"):
        resolve_port(None, env={PORT_ENV: bad})


def test_cli_flags_are_exclusive_and_a_bad_file_is_a_user_error(tmp_path):
    p = argparse.ArgumentParser()
    add_zenoh_arguments(p)
    assert p.parse_args([]).zenoh_port is None
    f = tmp_path / "bad.json5"
    f.write_text("{ nonsense: 1 }")
    with pytest.raises(UserError, match="unknown field `nonsense`"):
        session_from_args(p.parse_args(["--zenoh-config", str(f)]))
    with pytest.raises(SystemExit):
        p.parse_args(["--zenoh-port", "7001", "--zenoh-config", str(f)])


@pytest.mark.parametrize(("command", "bad"), [(["discover"], "99999"), (["agent"], "abc"),
                                              (["sim", "--stairs", "paper-30-200"], "7.5")])
def test_a_bad_port_flag_is_reported_in_one_line(command, bad):
    out = subprocess.run(
        [sys.executable, "-m", "shared.cli", *command, "--zenoh-port", bad],
        capture_output=True, text=True, timeout=60,
    )
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr  # no argparse usage block
    assert f"--zenoh-port: zenoh port '{bad}' is not allowed; use an integer 1-65535" in lines[0]


# ---------------------------------------------------------------- rendezvous topology


def test_peers_on_one_machine_find_each_other_through_the_rendezvous_port(zenoh_port):
    """First session is the hub; later ones mesh via gossip, survive the hub, adopt a new hub."""
    hub = open_local_session(zenoh_port)
    sessions = [hub]
    try:
        assert port_is_taken(zenoh_port)  # the first one to come holds the port
        b = open_local_session(zenoh_port)
        c = open_local_session(zenoh_port)
        sessions += [b, c]
        got: list[bytes] = []
        arrived = threading.Event()
        c.declare_subscriber("t/x", lambda s: (got.append(s.payload.to_bytes()), arrived.set()))
        pub = b.declare_publisher("t/x")
        assert wait_for_subscriber(b, "t/x", WAIT_S)
        pub.put(b"1")
        assert arrived.wait(WAIT_S) and got == [b"1"]

        hub.close()  # the hub goes: b and c stay connected directly
        arrived.clear()
        pub.put(b"2")
        assert arrived.wait(WAIT_S) and got == [b"1", b"2"]

        d = open_local_session(zenoh_port)  # a newcomer takes the free port and is found
        sessions.append(d)
        assert port_is_taken(zenoh_port)
        assert wait_for_subscriber(d, "t/x", WAIT_S)
        arrived.clear()
        d.put("t/x", b"3")
        assert arrived.wait(WAIT_S) and got == [b"1", b"2", b"3"]
    finally:
        for s in sessions:
            s.close()


def test_a_joining_session_is_connected_when_open_returns(zenoh_port):
    """discover() right after open must see what is there (open waits for its connections)."""
    hub = open_local_session(zenoh_port)
    try:
        token = hub.liveliness().declare_token("stairpilot/kenaf-1/alive")
        for _ in range(3):
            with open_local_session(zenoh_port) as joiner:
                assert discover(joiner, 1.0) == ["kenaf-1"]
        token.undeclare()
    finally:
        hub.close()


def test_stairpilot_discover_finds_robots_through_the_env_port(zenoh_port):
    hub = open_local_session(zenoh_port)
    try:
        tokens = [hub.liveliness().declare_token(f"stairpilot/{rid}/alive") for rid in ("b-2", "a-1")]
        out = subprocess.run(
            [sys.executable, "-m", "shared.cli", "discover", "--ids"],
            capture_output=True, text=True, timeout=60, env={**os.environ, PORT_ENV: str(zenoh_port)},
        )
        assert out.returncode == 0, out.stderr
        assert out.stdout.split() == ["a-1", "b-2"]
        del tokens
    finally:
        hub.close()


def test_stairpilot_discover_says_when_it_finds_no_robot(zenoh_port):
    out = subprocess.run([sys.executable, "-m", "shared.cli", "discover", "--zenoh-port", str(zenoh_port),
                          "--timeout", "0.3"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("stairpilot discover: no robot found: no agent answered within 0.3 s")
    assert f"on zenoh rendezvous port {zenoh_port} (127.0.0.1 peers)" in lines[0]
