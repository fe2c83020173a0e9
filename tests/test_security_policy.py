"""The endpoint policy (shared.security.policy) and the router CLI's use of it. No sockets: the
addresses off loopback here are only strings (192.0.2.0/24 is the documentation range)."""

from __future__ import annotations

import json

import pytest
import zenoh

from shared import router_cli
from shared.cli import main
from shared.errors import UserError
from shared.security import policy
from shared.security.keyset import identities_from, parse_grant, write_key_set
from shared.security.policy import InsecureConfig, check_endpoints, is_loopback

OFF = "192.0.2.10"  # TEST-NET-1: never routed
TLS = {"root_ca_certificate": "/k/ca.pem", "enable_mtls": True,
       "listen_certificate": "/k/router.pem", "listen_private_key": "/k/router.key",
       "connect_certificate": "/k/a.pem", "connect_private_key": "/k/a.key"}
ACL = {"enabled": True, "default_permission": "deny", "rules": [], "subjects": [], "policies": []}


def cfg(mode="router", listen=None, connect=None, tls=None, acl=None, multicast=False) -> dict:
    c: dict = {"mode": mode, "scouting": {"multicast": {"enabled": multicast}}}
    if listen is not None:
        c["listen"] = {"endpoints": listen}
    if connect is not None:
        c["connect"] = {"endpoints": connect}
    if tls is not None:
        c["transport"] = {"link": {"tls": tls}}
    if acl is not None:
        c["access_control"] = acl
    return c


@pytest.mark.parametrize("endpoint, loopback", [
    ("tcp/127.0.0.1:7447", True), ("tcp/127.3.2.1:1", True), ("tls/[::1]:7447", True),
    ("tcp/localhost:7447", True), ("tcp/LOCALHOST:7447", True), ("tcp/127.0.0.1:7447#iface=lo", True),
    ("tcp/127.0.0.1:7447?prio=6-7", True), ("unixsock-stream//tmp/z.sock", True),
    ("tcp/0.0.0.0:7447", False), ("tcp/[::]:0", False), (f"tls/{OFF}:7447", False),
    ("tcp/robot.local:7447", False), ("udp/224.0.0.224:7446", False), ("vsock/2:7447", False),
])
def test_is_loopback(endpoint, loopback):
    assert is_loopback(endpoint) is loopback


def test_loopback_only_needs_nothing():
    assert check_endpoints(cfg(listen=["tcp/127.0.0.1:7447"])) is None
    assert check_endpoints(cfg("client", connect=["tcp/127.0.0.1:7447"])) is None
    assert check_endpoints(cfg("peer", listen=["tcp/127.0.0.1:0"], connect=["tcp/localhost:7448"])) is None


def test_a_secure_router_and_clients_off_loopback_pass():
    assert check_endpoints(cfg(listen=[f"tls/{OFF}:7447"], tls=TLS, acl=ACL)) is None
    client_tls = {k: v for k, v in TLS.items() if not k.startswith("listen")}
    assert check_endpoints(cfg("client", connect=[f"tls/{OFF}:7447"], tls=client_tls)) is None
    assert check_endpoints(cfg("peer", listen=[], connect=[f"tls/{OFF}:7447", "tcp/127.0.0.1:7448"],
                               tls=client_tls)) is None


@pytest.mark.parametrize("config, says", [
    (cfg(listen=[f"tcp/{OFF}:7447"], tls=TLS, acl=ACL), f"tcp/{OFF}:7447 is off loopback and not tls/"),
    (cfg(listen=[f"tls/{OFF}:7447"], acl=ACL), "lacks root_ca_certificate, enable_mtls: true, listen_certificate"),
    (cfg(listen=[f"tls/{OFF}:7447"], tls={**TLS, "enable_mtls": False}, acl=ACL), "lacks enable_mtls: true"),
    (cfg(listen=[f"tls/{OFF}:7447"], tls={**TLS, "listen_private_key": None}, acl=ACL),
     "lacks listen_private_key"),
    (cfg(listen=[f"tls/{OFF}:7447"], tls=TLS), 'access_control is not enabled with default_permission "deny"'),
    (cfg(listen=[f"tls/{OFF}:7447"], tls=TLS, acl={**ACL, "enabled": False}), "access_control is not enabled"),
    (cfg(listen=[f"tls/{OFF}:7447"], tls=TLS, acl={**ACL, "default_permission": "allow"}),
     'default_permission "deny"'),
    (cfg("client", connect=[f"tls/{OFF}:7447"], tls={**TLS, "connect_certificate": None}),
     "lacks connect_certificate"),
    (cfg("client", connect=[f"tcp/{OFF}:7447"]), "is off loopback and not tls/"),
    (cfg(listen=["tcp/127.0.0.1:7447"], multicast=True), "multicast scouting is on"),
    (cfg(listen=["tcp/0.0.0.0:7447", f"tcp/{OFF}:1"]), f"tcp/0.0.0.0:7447, tcp/{OFF}:1 are off loopback"),
])
def test_what_is_missing_is_one_line(config, says):
    with pytest.raises(InsecureConfig) as caught:
        check_endpoints(config)
    text = str(caught.value)
    assert says in text and "\n" not in text and "--insecure" in text
    assert isinstance(caught.value, UserError)


def test_a_peer_listening_off_loopback_needs_access_control_too():
    # with mTLS alone, any certificate of the CA could connect to it past the router's rules
    with pytest.raises(InsecureConfig, match='access_control is not enabled with default_permission "deny"'):
        check_endpoints(cfg("peer", listen=[f"tls/{OFF}:7447"], tls=TLS))
    assert check_endpoints(cfg("peer", listen=[f"tls/{OFF}:7447"], tls=TLS, acl=ACL)) is None


def test_a_peer_that_only_connects_does_not_need_access_control():
    client_tls = {k: v for k, v in TLS.items() if not k.startswith("listen")}
    assert check_endpoints(cfg("peer", listen=[], connect=[f"tls/{OFF}:7447"], tls=client_tls)) is None


def test_insecure_allows_and_returns_the_warning():
    warning = check_endpoints(cfg(listen=[f"tcp/{OFF}:7447"]), insecure=True)
    assert warning is not None and "\n" not in warning
    assert "not tls/" in warning and "access_control" in warning
    assert check_endpoints(cfg(listen=["tcp/127.0.0.1:7447"]), insecure=True) is None


def test_zenoh_defaults_count():
    # no listen endpoints: zenoh listens on tcp/[::]:0 (peer) or tcp/[::]:7447 (router);
    # multicast scouting is on unless switched off
    text = "; ".join(policy.problems(zenoh.Config()))
    assert "multicast scouting is on" in text and "tcp/[::]:0 is off loopback" in text
    router = zenoh.Config.from_json5('{mode: "router", scouting: {multicast: {enabled: false}}}')
    assert "tcp/[::]:7447 is off loopback" in "; ".join(policy.problems(router))
    client = zenoh.Config.from_json5('{mode: "client", scouting: {multicast: {enabled: false}}, '
                                     'connect: {endpoints: ["tcp/127.0.0.1:7447"]}}')
    assert policy.problems(client) == []


def test_per_mode_endpoint_lists_and_strategy_entries_are_read():
    per_mode = {"router": [f"tcp/{OFF}:7447"], "peer": ["tcp/127.0.0.1:0"]}
    assert check_endpoints(cfg("peer", listen=per_mode)) is None
    with pytest.raises(InsecureConfig, match="not tls/"):
        check_endpoints(cfg("router", listen=per_mode, acl=ACL))
    strategy = [{"strategy": "allOf", "locators": [f"tcp/{OFF}:7447?rel=0", f"tcp/{OFF}:7447?rel=1"]}]
    with pytest.raises(InsecureConfig, match="not tls/"):
        check_endpoints(cfg("client", connect=strategy))


def test_the_same_answer_for_a_zenoh_config_and_its_dict():
    d = cfg(listen=[f"tls/{OFF}:7447"], tls={**TLS, "enable_mtls": False}, acl=ACL)
    assert policy.problems(zenoh.Config.from_json5(json.dumps(d))) == policy.problems(d)


def test_the_files_keys_init_writes_pass_with_a_router_off_loopback(tmp_path):
    ids = identities_from(["r1"], [parse_grant("alice", "--operator")], [parse_grant("obs", "--observer")])
    write_key_set(tmp_path, ids, router_endpoint=f"tls/{OFF}:7447")
    for name in ("router", "r1", "alice", "obs"):
        assert check_endpoints(zenoh.Config.from_file(str(tmp_path / f"{name}.json5"))) is None, name


# ---------------------------------------------------------------- the router CLI


@pytest.fixture
def no_session(monkeypatch):
    """The router CLI's open_session, replaced: these tests must never open a socket."""
    opened = []

    def refuse(config):
        opened.append(config)
        raise UserError("test stub: no session")

    monkeypatch.setattr(router_cli, "open_session", refuse)
    return opened


def test_the_router_refuses_an_insecure_endpoint_in_one_line(no_session, capsys):
    assert main(["router", "--listen", f"tcp/{OFF}:7447"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("stairpilot router: error: insecure zenoh config")
    assert "not tls/" in err and "access_control" in err
    assert no_session == []  # refused before any socket


def test_the_router_with_insecure_warns_and_goes_on(no_session, capsys):
    assert main(["router", "--listen", f"tcp/{OFF}:7447", "--insecure"]) == 2  # the stub's "error"
    err = capsys.readouterr().err
    assert "router: warning: insecure zenoh config allowed by --insecure" in err
    assert len(no_session) == 1


def test_the_router_needs_an_endpoint_or_a_file(no_session, capsys):
    assert main(["router"]) == 2
    assert "give --listen ENDPOINT or a --zenoh-config file" in capsys.readouterr().err
    assert no_session == []


def test_the_router_refuses_a_file_for_another_mode(tmp_path, no_session, capsys):
    f = tmp_path / "client.json5"
    f.write_text('{mode: "client", connect: {endpoints: ["tcp/127.0.0.1:7447"]}}')
    assert main(["router", "--zenoh-config", str(f)]) == 2
    assert "is for mode 'client'" in capsys.readouterr().err
    assert no_session == []


def test_listen_replaces_the_files_endpoints_and_the_mode_is_router(tmp_path):
    f = tmp_path / "r.json5"
    f.write_text('{listen: {endpoints: ["tcp/127.0.0.1:1"]}, scouting: {multicast: {enabled: false}}}')
    c = router_cli.router_config(str(f), ["tcp/127.0.0.1:2"])
    assert json.loads(c.get_json("listen/endpoints")) == ["tcp/127.0.0.1:2"]
    assert json.loads(c.get_json("mode")) == "router"
    c = router_cli.router_config(None, ["tcp/127.0.0.1:3"])
    assert json.loads(c.get_json("scouting/multicast/enabled")) is False
    assert policy.problems(c) == []
