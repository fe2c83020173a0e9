"""The router's access control, live: a router from the router.json5 `keys init` writes, on a
free TLS port on 127.0.0.1, and sessions from the identities' own configs (multicast scouting
off in every one). Every session is closed at teardown.

"Never arrives" is only meaningful next to something that does: each such check sends the
forbidden message first and a permitted one after it **over the same links** (one sender
session, one receiving session, default priority, reliable: zenoh keeps them in order), and
asserts the forbidden one is absent once the permitted one has arrived. The receiving
callbacks run on zenoh's own thread (``Callback(indirect=False)``): zenoh-python's default
runs each subscriber's callback on a thread of its own, and then two subscribers' samples
are no longer recorded in the order they arrived.

Topology as in the field (docs/zenoh.md): robot r1's agent session is a peer from r1.json5,
connected to the router over TLS and to its driver, a loopback peer on the robot-local port;
operators and observers are clients of the router.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from shared import keys
from shared.cli import main
from shared.discovery import wait_for_queryable, wait_for_subscriber, wait_for_token
from shared.errors import UserError
from shared.proc import ChildProcess, free_port, stairpilot_argv
from shared.zenoh_config import load_config_file, make_config, open_session

pytestmark = pytest.mark.live

WAIT_S = 5.0  # bound of every wait for something that should arrive
QUERY_TIMEOUT_S = 1.0
ROUTER_READY_S = 20.0  # a child's imports and TLS setup on 2 busy cores
R1, R2 = "r1", "r2"


class Inbox:
    """What arrived, in order, with a bounded wait for a predicate over it."""

    def __init__(self) -> None:
        self.items: list[tuple[str, str, bytes]] = []  # (tag, key, payload)
        self._cond = threading.Condition()

    def record(self, tag: str, key_expr: str, payload: bytes) -> None:
        with self._cond:
            self.items.append((tag, key_expr, payload))
            self._cond.notify_all()

    def sink(self, tag: str) -> zenoh.handlers.Callback:
        """A subscriber callback on zenoh's receiving thread (arrival order); it only records."""
        return zenoh.handlers.Callback(
            lambda sample: self.record(tag, str(sample.key_expr), sample.payload.to_bytes()), indirect=False)

    def payloads(self, tag: str | None = None) -> list[bytes]:
        with self._cond:
            return [p for t, _k, p in self.items if tag is None or t == tag]

    def wait_for(self, payload: bytes, tag: str | None = None, timeout_s: float = WAIT_S) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: payload in [p for t, _k, p in self.items
                                                           if tag is None or t == tag], timeout_s)


@dataclass
class KeySet:
    directory: Path
    endpoint: str
    local_port: int

    def config(self, name: str) -> zenoh.Config:
        return load_config_file(self.directory / f"{name}.json5")


@pytest.fixture
def keyset(tmp_path) -> KeySet:
    """A key set made by `keys init` on free loopback ports: robots r1, r2; operators alice
    (every robot) and bob (r2 only); observer obs (every robot)."""
    endpoint, local = f"tls/127.0.0.1:{free_port()}", free_port()
    assert main(["keys", "init", str(tmp_path / "keys"), "--robot", R1, "--robot", R2,
                 "--operator", "alice", "--operator", f"bob={R2}", "--observer", "obs",
                 "--router-endpoint", endpoint, "--robot-local-port", str(local)]) == 0
    return KeySet(tmp_path / "keys", endpoint, local)


@pytest.fixture
def sessions() -> Iterator[Callable[[zenoh.Config], zenoh.Session]]:
    opened: list[zenoh.Session] = []

    def open_(config: zenoh.Config) -> zenoh.Session:
        s = open_session(config)
        opened.append(s)
        return s

    yield open_
    for s in reversed(opened):
        s.close()


def reply_ack(query: zenoh.Query) -> None:
    with query:
        query.reply(query.key_expr, b"ack")


class Net:
    """The router, robot r1 (agent peer + its loopback driver peer), alice, bob and obs, with
    r1's agent-side subscribers and command queryable declared and propagated."""

    def __init__(self, keyset: KeySet, open_: Callable[[zenoh.Config], zenoh.Session]) -> None:
        self.keyset = keyset
        self.open = open_
        self.router = open_(keyset.config("router"))
        self.driver = open_(make_config(listen_port=keyset.local_port))  # robot-local, loopback
        self.robot = open_(keyset.config(R1))
        self.alice = open_(keyset.config("alice"))
        self.bob = open_(keyset.config("bob"))
        self.obs = open_(keyset.config("obs"))
        # what the robot side received (samples and, tagged "query", the queries its command
        # queryable saw), in arrival order
        self.at_robot = Inbox()
        self.at_driver = Inbox()
        r = self.robot
        self._keep = [
            r.declare_subscriber(keys.any_operator_heartbeat(R1), self.at_robot.sink("heartbeat")),
            r.declare_subscriber(keys.any_operator_manual(R1), self.at_robot.sink("manual")),
            r.declare_subscriber(keys.sensors(R1), self.at_robot.sink("sensors")),
            r.declare_queryable(keys.any_operator_command(R1),
                                zenoh.handlers.Callback(self._on_query, indirect=False), complete=True),
            r.liveliness().declare_token(keys.alive(R1)),
            self.driver.declare_subscriber(keys.actuators(R1), self.at_driver.sink("actuators")),
            self.driver.declare_subscriber(keys.sensors(R1), self.at_driver.sink("sensors")),
        ]
        # bounded waits until the declarations have crossed the router (and the loopback link)
        assert wait_for_queryable(self.alice, keys.operator_command(R1, "abort", "alice"), WAIT_S)
        assert wait_for_queryable(self.obs, keys.operator_command(R1, "abort", "obs"), WAIT_S)
        assert wait_for_subscriber(self.alice, keys.operator_heartbeat(R1, "alice"), WAIT_S)
        assert wait_for_subscriber(self.driver, keys.sensors(R1), WAIT_S)

    def _on_query(self, query: zenoh.Query) -> None:
        self.at_robot.record("query", str(query.key_expr), b"")
        reply_ack(query)

    def queries(self) -> list[str]:
        return [k for t, k, _p in self.at_robot.items if t == "query"]

    def samples(self) -> list[bytes]:
        return [p for t, _k, p in self.at_robot.items if t != "query"]

    def subscribe(self, session: zenoh.Session, key_expr: str, inbox: Inbox, tag: str) -> None:
        self._keep.append(session.declare_subscriber(key_expr, inbox.sink(tag)))

    def wait_for_subscriber_at_robot(self, key_expr: str) -> None:
        assert wait_for_subscriber(self.robot, key_expr, WAIT_S)


@pytest.fixture
def net(keyset, sessions) -> Net:
    return Net(keyset, sessions)


def replies(session: zenoh.Session, key_expr: str) -> list[bytes]:
    """The ok payloads of one query; [] when nothing answered (what an access denial looks like)."""
    return [r.ok.payload.to_bytes() for r in session.get(key_expr, timeout=QUERY_TIMEOUT_S) if r.ok is not None]


# ---------------------------------------------------------------- who may connect


def test_clients_without_a_certificate_of_this_ca_cannot_connect_and_the_router_keeps_serving(
        net, keyset, tmp_path, sessions):
    other = tmp_path / "other"  # another CA, same identity names
    assert main(["keys", "init", str(other), "--robot", R1, "--operator", "alice",
                 "--router-endpoint", keyset.endpoint]) == 0

    no_certificate = keyset.config("alice")  # trusts our CA, shows no certificate
    for k in ("connect_certificate", "connect_private_key"):
        no_certificate.insert_json5(f"transport/link/tls/{k}", "null")
    no_certificate.insert_json5("transport/link/tls/enable_mtls", "false")
    other_ca = load_config_file(other / "alice.json5")  # CN alice, but signed by the other CA
    other_ca.insert_json5("transport/link/tls/root_ca_certificate",
                          json.dumps(str(keyset.directory.resolve() / "ca.pem")))
    plain_tcp = zenoh.Config.from_json5(json.dumps({
        "mode": "client", "connect": {"endpoints": [keyset.endpoint.replace("tls/", "tcp/")]},
        "scouting": {"multicast": {"enabled": False}}}))
    for config in (no_certificate, other_ca, plain_tcp):
        with pytest.raises(UserError, match="could not open the zenoh session"):
            sessions(config)

    # a rogue peer opens (peers do not wait for their links) but never gets a link, nor data
    rogue_config = load_config_file(other / "r1.json5")
    rogue_config.insert_json5("connect/endpoints", json.dumps([keyset.endpoint]))
    rogue = sessions(rogue_config)
    at_rogue, at_obs = Inbox(), Inbox()
    net.subscribe(rogue, keys.telemetry(R1), at_rogue, "telemetry")
    net.subscribe(net.obs, keys.telemetry(R1), at_obs, "telemetry")
    net.wait_for_subscriber_at_robot(keys.telemetry(R1))
    net.robot.put(keys.telemetry(R1), b"t1")
    assert at_obs.wait_for(b"t1")  # the router still serves its own
    assert list(rogue.info.routers_zid()) == [] and at_rogue.payloads() == []
    # and still takes new, good connections
    alice2 = sessions(keyset.config("alice"))
    alice2.put(keys.operator_heartbeat(R1, "alice"), b"alice-again")
    assert net.at_robot.wait_for(b"alice-again", "heartbeat")


# ---------------------------------------------------------------- observers


def test_an_observer_subscribes_telemetry_and_events(net):
    at_obs = Inbox()
    net.subscribe(net.obs, keys.ALL_TELEMETRY, at_obs, "telemetry")  # what a monitor declares
    net.subscribe(net.obs, keys.events(R1), at_obs, "events")
    net.wait_for_subscriber_at_robot(keys.telemetry(R1))
    net.wait_for_subscriber_at_robot(keys.events(R1))
    net.robot.put(keys.telemetry(R1), b"t1")
    net.robot.put(keys.events(R1), b"e1")
    assert at_obs.wait_for(b"t1", "telemetry") and at_obs.wait_for(b"e1", "events")
    assert wait_for_token(net.obs, keys.alive(R1), WAIT_S)  # it can see which robots are up


def test_an_observer_cannot_put_on_hw_or_an_operator_key_and_may_only_abort_and_pause(net):
    obs = net.obs
    obs.put(keys.sensors(R1), b"obs-sensors")
    obs.put(keys.actuators(R1), b"obs-actuators")
    obs.put(keys.operator_heartbeat(R1, "alice"), b"obs-as-alice")
    obs.put(keys.operator_manual(R1, "alice"), b"obs-manual")
    obs.put(keys.operator_heartbeat(R1, "obs"), b"obs-own-heartbeat")  # an observer beats for no one
    assert replies(obs, keys.operator_command(R1, "start", "obs")) == []  # no reply at all
    assert replies(obs, keys.operator_command(R1, "arm", "obs")) == []
    assert replies(obs, keys.operator_command(R1, "abort", "alice")) == []  # nor in another's name
    # the positive control, after the forbidden ones on the same links: abort reaches the robot
    assert replies(obs, keys.operator_command(R1, "abort", "obs")) == [b"ack"]
    assert replies(obs, keys.operator_command(R1, "pause", "obs")) == [b"ack"]
    assert net.queries() == [keys.operator_command(R1, "abort", "obs"), keys.operator_command(R1, "pause", "obs")]
    assert net.samples() == []
    assert net.at_driver.payloads() == []


# ---------------------------------------------------------------- operators


def test_an_operator_puts_and_commands_only_in_its_own_name(net):
    alice = net.alice
    alice.put(keys.operator_heartbeat(R1, "bob"), b"alice-as-bob")
    alice.put(keys.operator_manual(R1, "bob"), b"alice-as-bob-manual")
    alice.put(keys.heartbeat(R1), b"old-unbound-key")  # the key without a name is not allowed either
    alice.put(keys.operator_heartbeat(R1, "alice"), b"alice-own")  # the positive control
    alice.put(keys.operator_manual(R1, "alice"), b"alice-manual")
    assert net.at_robot.wait_for(b"alice-own", "heartbeat")
    assert net.at_robot.wait_for(b"alice-manual", "manual")
    assert net.samples() == [b"alice-own", b"alice-manual"]

    assert replies(alice, keys.operator_command(R1, "start", "bob")) == []
    assert replies(alice, f"{keys.ROOT}/{R1}/{keys.COMMAND}/*/alice") == []  # no wildcard commands
    assert replies(alice, keys.command(R1, "start")) == []  # nor the old, unbound key
    assert replies(alice, keys.operator_command(R1, "start", "alice")) == [b"ack"]
    assert net.queries() == [keys.operator_command(R1, "start", "alice")]
    assert wait_for_token(alice, keys.alive(R1), WAIT_S)


def test_an_operator_reaches_only_the_robots_it_is_granted(net, keyset, sessions):
    r2_config = keyset.config(R2)  # robot r2, on the router only (r1's driver is not its)
    r2_config.insert_json5("connect/endpoints", json.dumps([keyset.endpoint]))
    r2 = sessions(r2_config)
    at_r2, at_bob, at_alice = Inbox(), Inbox(), Inbox()
    net.subscribe(r2, keys.any_operator_heartbeat(R2), at_r2, "heartbeat")
    net.subscribe(net.bob, keys.ALL_TELEMETRY, at_bob, "telemetry")
    net.subscribe(net.alice, keys.telemetry(R1), at_alice, "telemetry")
    assert wait_for_subscriber(r2, keys.telemetry(R2), WAIT_S)
    net.wait_for_subscriber_at_robot(keys.telemetry(R1))
    assert wait_for_subscriber(net.bob, keys.operator_heartbeat(R2, "bob"), WAIT_S)

    # commands: r1 answers alice, and bob (granted r2 only) gets no reply at all
    assert replies(net.bob, keys.operator_command(R1, "abort", "bob")) == []
    assert replies(net.alice, keys.operator_command(R1, "abort", "alice")) == [b"ack"]

    # heartbeats: a chain of permitted messages along the links the forbidden one would take
    net.bob.put(keys.operator_heartbeat(R1, "bob"), b"bob-to-r1")  # bob -> router (-> r1: forbidden)
    net.bob.put(keys.operator_heartbeat(R2, "bob"), b"bob-to-r2")  # bob -> router -> r2, after it
    assert at_r2.wait_for(b"bob-to-r2")
    net.alice.put(keys.operator_heartbeat(R1, "alice"), b"alice-to-r1")  # router -> r1, after bob's
    assert net.at_robot.wait_for(b"alice-to-r1")
    assert net.at_robot.payloads("heartbeat") == [b"alice-to-r1"]

    # telemetry: once alice has r1's it has passed the router, which sends to all its subscribers
    # at once; r2's, put after, takes the same router -> bob link
    net.robot.put(keys.telemetry(R1), b"r1-telemetry")
    assert at_alice.wait_for(b"r1-telemetry")
    r2.put(keys.telemetry(R2), b"r2-telemetry")
    assert at_bob.wait_for(b"r2-telemetry")
    assert at_bob.payloads() == [b"r2-telemetry"]


# ---------------------------------------------------------------- the hardware boundary


def test_nothing_from_the_network_reaches_hw_and_hw_frames_stay_on_the_robot(net):
    # robot-local: the driver's frames reach the agent over loopback
    net.driver.put(keys.sensors(R1), b"driver-frame")
    assert net.at_robot.wait_for(b"driver-frame", "sensors")

    # ... and never leave it: alice asks for them, gets telemetry put after them but no frame
    at_alice = Inbox()
    net.subscribe(net.alice, keys.sensors(R1), at_alice, "sensors")
    net.subscribe(net.alice, keys.telemetry(R1), at_alice, "telemetry")
    net.wait_for_subscriber_at_robot(keys.telemetry(R1))
    net.driver.put(keys.sensors(R1), b"driver-frame-2")
    assert net.at_robot.wait_for(b"driver-frame-2", "sensors")
    net.robot.put(keys.telemetry(R1), b"after-frames")
    assert at_alice.wait_for(b"after-frames", "telemetry")
    assert at_alice.payloads("sensors") == []

    # a network client's put on the robot's hw keys never arrives; the permitted heartbeat after it does
    net.alice.put(keys.sensors(R1), b"alice-sensors")
    net.alice.put(keys.actuators(R1), b"alice-actuators")
    net.alice.put(keys.operator_heartbeat(R1, "alice"), b"control")
    assert net.at_robot.wait_for(b"control", "heartbeat")
    assert net.at_robot.payloads("sensors") == [b"driver-frame", b"driver-frame-2"]
    assert net.at_driver.payloads("actuators") == []
    assert net.at_driver.payloads("sensors") == [b"driver-frame", b"driver-frame-2"]  # its own, locally


# ---------------------------------------------------------------- the CLI


def test_stairpilot_router_serves_the_generated_config_and_stops_cleanly(keyset, sessions, tmp_path):
    with ChildProcess(stairpilot_argv("router", "--zenoh-config", str(keyset.directory / "router.json5")),
                      name="router", log_dir=tmp_path / "logs") as router:
        line = router.wait_for_line(r"router: ready", ROUTER_READY_S)
        assert keyset.endpoint in line.string and "access control on (5 identities)" in line.string
        robot_config = keyset.config(R1)
        robot_config.insert_json5("connect/endpoints", json.dumps([keyset.endpoint]))
        robot = sessions(robot_config)
        alice = sessions(keyset.config("alice"))
        at_robot = Inbox()
        sub = robot.declare_subscriber(keys.any_operator_heartbeat(R1), at_robot.sink("heartbeat"))
        assert wait_for_subscriber(alice, keys.operator_heartbeat(R1, "alice"), WAIT_S)
        alice.put(keys.operator_heartbeat(R1, "bob"), b"not-hers")
        alice.put(keys.operator_heartbeat(R1, "alice"), b"hers")
        assert at_robot.wait_for(b"hers")
        assert at_robot.payloads() == [b"hers"]
        sub.undeclare()
        assert router.stop() == 0
    assert "router: stopped" in router.stderr_text()


# ---------------------------------------------------------------- revocation (docs/security.md)


def test_an_operator_removed_from_the_router_acl_connects_but_can_do_nothing(keyset, sessions):
    # the documented revocation: delete the operator's subject and policy from router.json5, restart
    path = keyset.directory / "router.json5"
    config = json.loads("\n".join(line for line in path.read_text().splitlines() if not line.startswith("//")))
    acl = config["access_control"]
    acl["subjects"] = [s for s in acl["subjects"] if s["id"] != "operator:alice"]
    acl["policies"] = [p for p in acl["policies"] if p["id"] != "operator:alice"]
    path.write_text(json.dumps(config, indent=2))
    sessions(keyset.config("router"))
    robot_config = keyset.config(R1)
    robot_config.insert_json5("connect/endpoints", json.dumps([keyset.endpoint]))
    robot = sessions(robot_config)
    at_robot = Inbox()

    def on_query(query: zenoh.Query) -> None:
        at_robot.record("query", str(query.key_expr), b"")
        reply_ack(query)

    keep = [robot.declare_subscriber(keys.any_operator_heartbeat(R1), at_robot.sink("heartbeat")),
            robot.declare_queryable(keys.any_operator_command(R1),
                                    zenoh.handlers.Callback(on_query, indirect=False), complete=True)]
    obs = sessions(keyset.config("obs"))
    assert wait_for_queryable(obs, keys.operator_command(R1, "abort", "obs"), WAIT_S)

    alice = sessions(keyset.config("alice"))  # her certificate is still from this CA: she connects
    assert list(alice.info.routers_zid()) != []
    alice.put(keys.operator_heartbeat(R1, "alice"), b"revoked")
    # her query comes back empty once the router has handled it, and so her put before it
    assert replies(alice, keys.operator_command(R1, "abort", "alice")) == []
    # the control: obs's abort, after that, along the same router -> robot link, arrives
    assert replies(obs, keys.operator_command(R1, "abort", "obs")) == [b"ack"]
    assert at_robot.items == [("query", keys.operator_command(R1, "abort", "obs"), b"")]
    for entity in keep:
        entity.undeclare()


# ---------------------------------------------------------------- the robot's config


def test_the_robot_config_finds_its_driver_and_the_router_whatever_the_start_order(keyset, sessions):
    robot = sessions(keyset.config(R1))  # first: neither its driver nor the router is there yet
    at_robot, at_alice = Inbox(), Inbox()
    keep = [robot.declare_subscriber(keys.sensors(R1), at_robot.sink("sensors"))]
    driver = sessions(make_config(listen_port=keyset.local_port))
    sessions(keyset.config("router"))
    alice = sessions(keyset.config("alice"))
    keep.append(alice.declare_subscriber(keys.telemetry(R1), at_alice.sink("telemetry")))
    # both links come up by the robot's own retries (at most CONNECT_RETRY's 2 s apart)
    assert wait_for_subscriber(driver, keys.sensors(R1), WAIT_S)
    assert wait_for_subscriber(robot, keys.telemetry(R1), WAIT_S)
    driver.put(keys.sensors(R1), b"frame")
    robot.put(keys.telemetry(R1), b"telemetry")
    assert at_robot.wait_for(b"frame") and at_alice.wait_for(b"telemetry")
    for entity in keep:
        entity.undeclare()
