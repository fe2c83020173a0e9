"""The zenoh JSON5 configs ``stairpilot keys init`` writes: one per identity.

Pure builders (dicts; :func:`json5_text` makes the file text). Three shapes:

* **router** (``router.json5``): ``mode: "router"``, listens on the router
  endpoint with TLS and mTLS (every client must show a certificate of this
  CA), and carries the access control (:func:`access_control`).
* **robot** (``<id>.json5``, for the robot's agent): a **peer** that connects
  to the router over TLS with its certificate, and to the robot-local
  rendezvous port on loopback (``tcp/127.0.0.1:7448``) where its driver is;
  it listens nowhere. A peer does not forward between its links, so the
  driver's 200 Hz ``hw/**`` frames never leave the robot.
* **client** (``<name>.json5``, for a console or monitor): a **client** of the
  router over TLS with its certificate.

Multicast and gossip scouting are off everywhere: a peer that finds another
by scouting would talk to it directly, past the router's access control.
Certificate paths are absolute: zenoh resolves a relative one against the
process's working directory, not against the config file.

The access control (default deny, subjects by certificate common name) is
described rule by rule in docs/security.md; in short:

* robot ``r`` puts ``r``'s telemetry, events, sim/truth and sim/status,
  declares ``r``'s liveliness tokens, serves ``r``'s commands, and receives the
  heartbeats and manual setpoints of every operator to ``r``;
* operator ``o`` granted robots R puts ``op/o/heartbeat`` and ``op/o/manual``
  and queries ``cmd/<command>/o`` of each robot in R; receives their
  telemetry, events, ground truth, liveliness and the replies to its queries;
* observer ``b`` granted R receives R's telemetry, events and liveliness and
  queries only ``cmd/abort/b`` and ``cmd/pause/b``;
* nothing on ``stairpilot/*/hw/**`` crosses the router, in either direction
  (an explicit deny of every message type in every identity's policy: within
  a subject's policy a deny wins over any allow).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from shared import keys
from shared.messages import COMMANDS
from shared.zenoh_config import DEFAULT_PORT, LOOPBACK, SCOUTING_DELAY_MS, SESSION_LEASE_MS

ROUTER = "router"  # the router's identity: its certificate's CN and file names
CA = "ca"  # ca.pem / ca.key
RESERVED_NAMES = (ROUTER, CA)
ROLES = ("robot", "operator", "observer")
OBSERVER_COMMANDS = ("abort", "pause")  # all an observer may send: stop, never start
DEFAULT_ROUTER_PORT = 7447  # zenoh's usual router port
DEFAULT_ROUTER_ENDPOINT = f"tls/{LOOPBACK}:{DEFAULT_ROUTER_PORT}"
ROBOT_LOCAL_PORT = DEFAULT_PORT  # the robot's own rendezvous port: its driver is there
# A robot peer keeps trying the router and its driver (started in any order).
CONNECT_RETRY = {"period_init_ms": 250, "period_max_ms": 2000, "period_increase_factor": 2}

MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
            "liveliness_token", "declare_liveliness_subscriber", "liveliness_query")
HW_KEYS = f"{keys.ROOT}/*/{keys.HARDWARE}/**"  # never crosses the router, in either direction


@dataclass(frozen=True)
class Identities:
    """Who gets a certificate, and which robots each operator and observer is granted."""

    robots: tuple[str, ...]
    operators: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # name -> granted robot ids
    observers: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    def names(self) -> list[tuple[str, str]]:
        """(role, name) of every identity but the router, in a stable order."""
        return ([("robot", r) for r in self.robots]
                + [("operator", o) for o in self.operators]
                + [("observer", b) for b in self.observers])

    def to_json(self) -> dict[str, Any]:
        return {"robots": list(self.robots),
                "operators": {k: list(v) for k, v in self.operators.items()},
                "observers": {k: list(v) for k, v in self.observers.items()}}


@dataclass(frozen=True)
class Files:
    """Where one identity's files are, as the configs name them (absolute)."""

    ca_certificate: Path
    certificate: Path
    private_key: Path


def _key(robot_id: str, channel: str) -> str:
    return keys.key(robot_id, channel)


def subject_id(role: str, name: str) -> str:
    return f"{role}:{name}"


def _rule(rule_id: str, flow: str, messages: list[str], key_exprs: list[str],
          permission: str = "allow") -> dict[str, Any]:
    return {"id": rule_id, "permission": permission, "flows": [flow],
            "messages": messages, "key_exprs": key_exprs}


def robot_rules(robot: str) -> list[tuple[str, list[str], list[str]]]:
    """(flow, messages, key expressions) robot ``robot`` is allowed."""
    state = [_key(robot, keys.TELEMETRY), _key(robot, keys.EVENTS),
             _key(robot, keys.TRUTH), _key(robot, keys.SIM_STATUS), _key(robot, keys.SIM_FAILURES)]
    every_robot_state = [f"{keys.ROOT}/*/{c}" for c in (keys.TELEMETRY, keys.EVENTS, keys.TRUTH, keys.SIM_STATUS,
                                                        keys.SIM_FAILURES)]
    commands = _key(robot, f"{keys.COMMAND}/**")
    operator_keys = _key(robot, f"{keys.OPERATOR}/**")
    return [
        ("ingress", ["put"], state),
        ("ingress", ["liveliness_token"], [keys.alive(robot), keys.sim_alive(robot)]),
        ("ingress", ["declare_queryable", "reply"], [commands, keys.state(robot)]),
        ("ingress", ["declare_subscriber"], [operator_keys]),
        ("egress", ["query"], [commands, keys.state(robot)]),
        ("egress", ["put"], [keys.any_operator_heartbeat(robot), keys.any_operator_manual(robot)]),
        # who subscribes to its state (a publisher sends only when it knows of a subscriber)
        ("egress", ["declare_subscriber"], every_robot_state),
    ]


def _watcher_rules(name: str, robots: tuple[str, ...], channels: tuple[str, ...],
                   alive: tuple[str, ...], commands: tuple[str, ...]) -> list[tuple[str, list[str], list[str]]]:
    # the commands it may send, and the state snapshot of every granted robot (late joiners)
    queries = [keys.operator_command(r, c, name) for r in robots for c in commands] + [keys.state(r) for r in robots]
    rules = [
        # declaring a subscriber on every robot is allowed (a monitor watches stairpilot/*/telemetry);
        # what is delivered is only the granted robots' (egress put below)
        ("ingress", ["declare_subscriber"], [f"{keys.ROOT}/*/{c}" for c in channels]),
        ("ingress", ["declare_liveliness_subscriber", "liveliness_query"], [f"{keys.ROOT}/*/{a}" for a in alive]),
        ("ingress", ["query"], queries),
        ("egress", ["reply"], queries),
        ("egress", ["put"], [_key(r, c) for r in robots for c in channels]),
        ("egress", ["liveliness_token"], [_key(r, a) for r in robots for a in alive]),
        # that a robot serves commands (wait_for_queryable, queriers)
        ("egress", ["declare_queryable"], [k for r in robots for k in (_key(r, f"{keys.COMMAND}/**"), keys.state(r))]),
    ]
    return [r for r in rules if r[2]]  # an identity granted no robot gets no empty key list


def operator_rules(name: str, robots: tuple[str, ...]) -> list[tuple[str, list[str], list[str]]]:
    """(flow, messages, key expressions) operator ``name`` granted ``robots`` is allowed."""
    rules = _watcher_rules(name, robots, (keys.TELEMETRY, keys.EVENTS, keys.TRUTH, keys.SIM_STATUS, keys.SIM_FAILURES),
                           (keys.ALIVE, keys.SIM_ALIVE), tuple(COMMANDS))
    own = [k for r in robots for k in (keys.operator_heartbeat(r, name), keys.operator_manual(r, name))]
    if own:
        rules += [
            ("ingress", ["put"], own),
            # that the robot subscribes to operator keys (so its declared publishers send)
            ("egress", ["declare_subscriber"], [_key(r, f"{keys.OPERATOR}/**") for r in robots]),
        ]
    return rules


def observer_rules(name: str, robots: tuple[str, ...]) -> list[tuple[str, list[str], list[str]]]:
    """(flow, messages, key expressions) observer ``name`` granted ``robots`` is allowed."""
    return _watcher_rules(name, robots, (keys.TELEMETRY, keys.EVENTS), (keys.ALIVE,), OBSERVER_COMMANDS)


def access_control(identities: Identities) -> dict[str, Any]:
    """The router's ``access_control`` section: default deny, one subject (by certificate
    common name) and one policy per identity, plus the hw/** deny in every policy."""
    rules = [_rule(f"deny-hw-{flow}", flow, list(MESSAGES), [HW_KEYS], permission="deny")
             for flow in ("ingress", "egress")]
    deny_ids = [r["id"] for r in rules]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for role, name in identities.names():
        if role == "robot":
            granted = robot_rules(name)
        elif role == "operator":
            granted = operator_rules(name, identities.operators[name])
        else:
            granted = observer_rules(name, identities.observers[name])
        sid = subject_id(role, name)
        ids = []
        for n, (flow, messages, key_exprs) in enumerate(granted):
            rid = f"{sid}:{n}:{flow}:{'+'.join(messages)}"
            rules.append(_rule(rid, flow, messages, key_exprs))
            ids.append(rid)
        subjects.append({"id": sid, "cert_common_names": [name]})
        policies.append({"id": sid, "subjects": [sid], "rules": deny_ids + ids})
    return {"enabled": True, "default_permission": "deny",
            "rules": rules, "subjects": subjects, "policies": policies}


# ---------------------------------------------------------------- configs


def _common(mode: str) -> dict[str, Any]:
    return {
        "mode": mode,
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }


def _lease() -> dict[str, Any]:
    return {"tx": {"lease": SESSION_LEASE_MS}}


def router_config(files: Files, endpoint: str, identities: Identities) -> dict[str, Any]:
    c = _common("router")
    c["listen"] = {"endpoints": [endpoint]}
    c["connect"] = {"endpoints": []}
    c["transport"] = {"link": {**_lease(), "tls": {
        "root_ca_certificate": str(files.ca_certificate),
        "listen_certificate": str(files.certificate),
        "listen_private_key": str(files.private_key),
        "enable_mtls": True,
        "close_link_on_expiration": True,
    }}}
    c["access_control"] = access_control(identities)
    return c


def _connect_tls(files: Files) -> dict[str, Any]:
    return {
        "root_ca_certificate": str(files.ca_certificate),
        "connect_certificate": str(files.certificate),
        "connect_private_key": str(files.private_key),
        "enable_mtls": True,
        "verify_name_on_connect": True,
    }


def robot_config(files: Files, router_endpoint: str, local_port: int = ROBOT_LOCAL_PORT) -> dict[str, Any]:
    c = _common("peer")
    c["scouting"]["delay"] = SCOUTING_DELAY_MS
    c["listen"] = {"endpoints": []}  # a peer otherwise listens on tcp/[::]:0, every interface
    c["connect"] = {"endpoints": [router_endpoint, f"tcp/{LOOPBACK}:{int(local_port)}"],
                    "exit_on_failure": False, "retry": dict(CONNECT_RETRY)}
    c["transport"] = {"link": {**_lease(), "tls": _connect_tls(files)}}
    return c


def client_config(files: Files, router_endpoint: str) -> dict[str, Any]:
    c = _common("client")
    c["connect"] = {"endpoints": [router_endpoint]}
    c["transport"] = {"link": {**_lease(), "tls": _connect_tls(files)}}
    return c


def json5_text(config: Mapping[str, Any], what: str) -> str:
    """The file text: a comment saying what it is, then the config (JSON is JSON5)."""
    return (f"// {what}\n// Written by `stairpilot keys init`; docs/security.md says what each part does.\n"
            + json.dumps(config, indent=2) + "\n")
