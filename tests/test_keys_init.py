"""``stairpilot keys init``: the files, their modes, the certificates, the configs, refusals."""

from __future__ import annotations

import ipaddress
import json
import stat
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from shared.cli import main
from shared.security import policy
from shared.security.certs import load_certificate
from shared.security.zenoh_files import HW_KEYS

ROBOTS = ("r1", "r2")
OPERATORS = ("alice", "bob")
OBSERVERS = ("obs",)
IDENTITIES = ROBOTS + OPERATORS + OBSERVERS
ENDPOINT = "tls/127.0.0.1:7447"


def keys_init(directory: Path, *extra: str) -> int:
    return main(["keys", "init", str(directory), "--robot", "r1", "--robot", "r2",
                 "--operator", "alice", "--operator", "bob=r2", "--observer", "obs",
                 "--router-endpoint", ENDPOINT, *extra])


@pytest.fixture
def keyset(tmp_path) -> Path:
    directory = tmp_path / "keys"
    assert keys_init(directory) == 0
    return directory


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def config(directory: Path, name: str) -> dict:
    text = (directory / f"{name}.json5").read_text()
    return json.loads("\n".join(line for line in text.splitlines() if not line.startswith("//")))


# ---------------------------------------------------------------- files


def test_one_certificate_key_and_config_per_identity_and_the_ca(keyset):
    expected = {"ca.pem", "ca.key", "identities.json"}
    for name in ("router", *IDENTITIES):
        expected |= {f"{name}.pem", f"{name}.key", f"{name}.json5"}
    assert {p.name for p in keyset.iterdir()} == expected


def test_private_keys_are_0600_the_rest_0644_and_a_new_directory_0700(keyset):
    assert mode(keyset) == 0o700
    for path in keyset.iterdir():
        assert mode(path) == (0o600 if path.suffix == ".key" else 0o644), path.name


def test_private_keys_are_0600_whatever_the_umask(tmp_path):
    import os
    old = os.umask(0)
    try:
        assert keys_init(tmp_path / "k") == 0
    finally:
        os.umask(old)
    assert {mode(p) for p in (tmp_path / "k").glob("*.key")} == {0o600}


def test_the_manifest_lists_identities_and_grants(keyset):
    manifest = json.loads((keyset / "identities.json").read_text())
    assert manifest["robots"] == ["r1", "r2"]
    assert manifest["operators"] == {"alice": ["r1", "r2"], "bob": ["r2"]}
    assert manifest["observers"] == {"obs": ["r1", "r2"]}
    assert manifest["router_endpoint"] == ENDPOINT


# ---------------------------------------------------------------- certificates


def test_each_certificate_names_its_identity_and_is_signed_by_the_ca(keyset):
    ca = load_certificate(keyset / "ca.pem")
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca is True
    for name in ("router", *IDENTITIES):
        cert = load_certificate(keyset / f"{name}.pem")
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == name
        cert.verify_directly_issued_by(ca)  # raises if not
        assert cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca is False


def test_the_router_certificate_names_loopback_and_localhost(keyset):
    router = load_certificate(keyset / "router.pem")
    san = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert set(san.get_values_for_type(x509.IPAddress)) >= {ipaddress.ip_address("127.0.0.1"),
                                                            ipaddress.ip_address("::1")}
    assert "localhost" in san.get_values_for_type(x509.DNSName)
    usage = router.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert ExtendedKeyUsageOID.SERVER_AUTH in usage


def test_the_router_certificate_names_the_router_endpoint_host(tmp_path):
    assert main(["keys", "init", str(tmp_path / "k"), "--robot", "r1", "--operator", "alice",
                 "--router-endpoint", "tls/router.example:7447"]) == 0
    san = load_certificate(tmp_path / "k" / "router.pem").extensions.get_extension_for_class(
        x509.SubjectAlternativeName).value
    assert "router.example" in san.get_values_for_type(x509.DNSName)


def test_other_identities_get_client_only_certificates(keyset):
    # an operator's certificate must not be able to pose as the router
    for name in IDENTITIES:
        cert = load_certificate(keyset / f"{name}.pem")
        usage = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert list(usage) == [ExtendedKeyUsageOID.CLIENT_AUTH], name
        with pytest.raises(x509.ExtensionNotFound):
            cert.extensions.get_extension_for_class(x509.SubjectAlternativeName)


# ---------------------------------------------------------------- configs


def test_every_config_loads_in_zenoh_and_passes_the_endpoint_policy(keyset):
    for name in ("router", *IDENTITIES):
        loaded = zenoh.Config.from_file(str(keyset / f"{name}.json5"))
        assert policy.check_endpoints(loaded) is None, name


def test_configs_name_existing_files_by_absolute_path_with_mtls(keyset):
    for name in ("router", *IDENTITIES):
        tls = config(keyset, name)["transport"]["link"]["tls"]
        assert tls["enable_mtls"] is True
        side = "listen" if name == "router" else "connect"
        paths = [tls["root_ca_certificate"], tls[f"{side}_certificate"], tls[f"{side}_private_key"]]
        assert paths == [str(keyset.resolve() / f) for f in ("ca.pem", f"{name}.pem", f"{name}.key")]
        assert all(Path(p).is_absolute() and Path(p).is_file() for p in paths)


def test_the_router_listens_on_the_endpoint_and_everyone_connects_to_it(keyset):
    assert config(keyset, "router")["mode"] == "router"
    assert config(keyset, "router")["listen"]["endpoints"] == [ENDPOINT]
    for name in OPERATORS + OBSERVERS:
        assert config(keyset, name)["mode"] == "client"
        assert config(keyset, name)["connect"]["endpoints"] == [ENDPOINT]
    for name in ROBOTS:  # a peer: also on its driver's loopback rendezvous port; listens nowhere
        c = config(keyset, name)
        assert c["mode"] == "peer"
        assert c["connect"]["endpoints"] == [ENDPOINT, "tcp/127.0.0.1:7448"]
        assert c["listen"]["endpoints"] == []
    for name in ("router", *IDENTITIES):
        assert config(keyset, name)["scouting"]["multicast"]["enabled"] is False
        assert config(keyset, name)["scouting"]["gossip"]["enabled"] is False


def test_install_dir_and_robot_local_port_go_into_the_configs(tmp_path):
    assert keys_init(tmp_path / "k", "--install-dir", "/etc/stairpilot/keys", "--robot-local-port", "7600") == 0
    tls = config(tmp_path / "k", "r1")["transport"]["link"]["tls"]
    assert tls["connect_private_key"] == "/etc/stairpilot/keys/r1.key"
    assert config(tmp_path / "k", "r1")["connect"]["endpoints"][1] == "tcp/127.0.0.1:7600"


def test_the_access_control_denies_by_default_and_binds_names(keyset):
    acl = config(keyset, "router")["access_control"]
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert subjects == {f"{role}:{n}": [n] for role, names in
                        (("robot", ROBOTS), ("operator", OPERATORS), ("observer", OBSERVERS)) for n in names}
    rules = {r["id"]: r for r in acl["rules"]}
    for p in acl["policies"]:  # every identity's policy carries the hw deny (a deny wins within a subject)
        assert {"deny-hw-ingress", "deny-hw-egress"} <= set(p["rules"])
    assert rules["deny-hw-ingress"]["key_exprs"] == [HW_KEYS] and rules["deny-hw-ingress"]["permission"] == "deny"
    for p in acl["policies"]:
        role, name = p["id"].split(":")
        for r in (rules[i] for i in p["rules"]):
            if r["permission"] != "allow":
                continue
            assert not any(zenoh.KeyExpr(k).intersects(zenoh.KeyExpr(HW_KEYS)) for k in r["key_exprs"]), r
            if role != "robot" and r["flows"] == ["ingress"] and set(r["messages"]) & {"put", "query"}:
                # what an operator or observer may send carries its own name, and only its own; the one
                # query without a name is a read: the state snapshot of a granted robot (late joiners)
                assert all(k.split("/")[-1] == name or k.split("/")[-2] == name or k.endswith("/state")
                           for k in r["key_exprs"]), r
    bob = [rules[i] for p in acl["policies"] if p["id"] == "operator:bob" for i in p["rules"]]
    assert all("/r1/" not in k for r in bob if r["permission"] == "allow" for k in r["key_exprs"])


def test_observers_may_send_only_abort_and_pause(keyset):
    acl = config(keyset, "router")["access_control"]
    rules = {r["id"]: r for r in acl["rules"]}
    (policy_,) = [p for p in acl["policies"] if p["id"] == "observer:obs"]
    sent = [k for i in policy_["rules"] for r in [rules[i]]
            if r["permission"] == "allow" and r["flows"] == ["ingress"] and set(r["messages"]) & {"put", "query"}
            for k in r["key_exprs"]]
    commands = [k for k in sent if not k.endswith("/state")]
    assert sorted(commands) == sorted(f"stairpilot/{r}/cmd/{c}/obs" for r in ROBOTS for c in ("abort", "pause"))
    assert sorted(set(sent) - set(commands)) == sorted(f"stairpilot/{r}/state" for r in ROBOTS)  # a read


# ---------------------------------------------------------------- refusals


def test_rerunning_refuses_to_overwrite(keyset, capsys):
    before = {p.name: p.read_bytes() for p in keyset.iterdir()}
    capsys.readouterr()
    assert keys_init(keyset) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "already exists" in err and "--force" in err
    assert {p.name: p.read_bytes() for p in keyset.iterdir()} == before


def test_force_makes_everything_anew_and_removes_dropped_identities(keyset):
    old_ca = (keyset / "ca.pem").read_bytes()
    assert main(["keys", "init", str(keyset), "--robot", "r1", "--operator", "alice",
                 "--router-endpoint", ENDPOINT, "--force"]) == 0
    assert (keyset / "ca.pem").read_bytes() != old_ca
    assert not any((keyset / f"bob{s}").exists() for s in (".pem", ".key", ".json5"))
    assert not (keyset / "r2.key").exists() and not (keyset / "obs.json5").exists()
    assert mode(keyset / "alice.key") == 0o600
    load_certificate(keyset / "alice.pem").verify_directly_issued_by(load_certificate(keyset / "ca.pem"))


@pytest.mark.parametrize("args, says", [
    (["--robot", "r1", "--operator", "a/b"], "--operator name 'a/b' is not allowed"),
    (["--robot", "r*", "--operator", "alice"], "robot id 'r*' is not allowed"),
    (["--robot", "r1", "--operator", "alice", "--observer", "r1"], "already used by --robot 'r1'"),
    (["--robot", "r1", "--operator", "alice", "--operator", "Alice"], "already used by --operator 'alice'"),
    (["--robot", "r1", "--operator", "router"], "reserved"),
    (["--robot", "ca", "--operator", "alice"], "reserved"),
    (["--robot", "r1", "--operator", "alice=r9"], "robot 'r9', which is not one of the --robot ids"),
    (["--robot", "r1", "--operator", "alice=r1,"], "robot id '' is not allowed"),
    (["--operator", "alice"], "give at least one --robot"),
    (["--robot", "r1"], "give at least one --operator NAME or --observer NAME"),
    (["--robot", "r1", "--operator", "alice", "--router-endpoint", "tcp/127.0.0.1:7447"], "use tls/HOST:PORT"),
    (["--robot", "r1", "--operator", "alice", "--router-endpoint", "tls/0.0.0.0:7447"], "not an address"),
    (["--robot", "r1", "--operator", "alice", "--router-endpoint", "tls/10.0.0.1"], "no valid port"),
    (["--robot", "r1", "--operator", "alice", "--days", "0"], "--days '0' is not allowed"),
    (["--robot", "r1", "--operator", "alice", "--robot-local-port", "x"], "--robot-local-port"),
    (["--robot", "r1", "--operator", "alice", "--install-dir", "rel/dir"], "absolute path"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, args, says):
    directory = tmp_path / "keys"
    assert main(["keys", "init", str(directory), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("stairpilot keys: error: ") and says in err, err
    assert not directory.exists()
