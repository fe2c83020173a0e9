"""Helpers of the deployed live tests (not a test module): the field topology of docs/zenoh.md
("Deployed") on loopback. A key set from `stairpilot keys init` in a temporary directory; a
`stairpilot router` from its router.json5 (TLS, mTLS, default-deny access control) on a free
port of 127.0.0.1; per robot a `stairpilot sim` on the robot's own loopback port and a
`stairpilot agent` from the robot's generated config (a peer: to the router over TLS and to
its driver on loopback); consoles and monitors are sessions from the identities' configs, all
clients of the router. Every child is stopped by its id, every session closed.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from shared import keys
from shared import messages as m
from shared.cli import main as cli_main
from shared.client import StairpilotClient
from shared.messages import Phase, SupervisorState
from shared.proc import ChildProcess, free_port, realtime_prefix, stairpilot_argv
from shared.zenoh_config import load_config_file, make_config, open_session

READY_S = 90.0  # a child's imports and TLS set-up on 2 busy cores
WAIT_S = 10.0  # bound of every wait for something that should happen
OPERATORS = ("alice", "bob")
OBSERVER = "obs"


def read_json5(path: Path) -> dict[str, Any]:
    """The JSON5 files `keys init` writes are JSON after their // comment lines."""
    return json.loads("\n".join(line for line in path.read_text().splitlines() if not line.startswith("//")))


@dataclass
class Deployed:
    """One deployment: its key set, the router, and per robot its driver and agent."""

    directory: Path
    endpoint: str
    local_ports: dict[str, int]
    log_dir: Path
    children: list[ChildProcess] = field(default_factory=list)
    sims: dict[str, ChildProcess] = field(default_factory=dict)
    agents: dict[str, ChildProcess] = field(default_factory=dict)
    router: ChildProcess | None = None
    _sessions: dict[str, zenoh.Session] = field(default_factory=dict)
    _clients: list[StairpilotClient] = field(default_factory=list)
    _opened: list[zenoh.Session] = field(default_factory=list)

    # ------------------------------------------------------------ processes

    def _start(self, argv: list[str], name: str) -> ChildProcess:
        child = ChildProcess(argv, name=name, log_dir=self.log_dir)
        self.children.append(child)
        return child.start()

    def robot_config(self, robot: str) -> Path:
        """The robot's generated config, its loopback link moved to this robot's own port (one
        machine stands in for many robots here; on a robot it is the rendezvous port, 7448)."""
        config = read_json5(self.directory / f"{robot}.json5")
        config["connect"]["endpoints"] = [e if e.startswith("tls/") else f"tcp/127.0.0.1:{self.local_ports[robot]}"
                                          for e in config["connect"]["endpoints"]]
        path = self.directory / f"{robot}-here.json5"
        path.write_text(json.dumps(config, indent=2))
        return path

    def start_router(self) -> None:
        self.router = self._start(stairpilot_argv("router", "--zenoh-config", str(self.directory / "router.json5")),
                                  "router")
        self.router.wait_for_line(r"router: ready", READY_S)

    def start_robot(self, robot: str, seed: int = 0, sim_args: tuple[str, ...] = ()) -> None:
        rt = realtime_prefix()
        self.sims[robot] = self._start(rt + stairpilot_argv(
            "sim", "--robot-id", robot, "--stairs", "paper-30-200", "--seed", str(seed),
            "--zenoh-port", str(self.local_ports[robot]), *sim_args), f"sim-{robot}")
        self.agents[robot] = self._start(rt + stairpilot_argv(
            "agent", "--robot-id", robot, "--zenoh-config", str(self.robot_config(robot))), f"agent-{robot}")

    def wait_ready(self) -> None:
        for child in [*self.sims.values(), *self.agents.values()]:
            child.wait_for_line(r"ready", READY_S)
        for robot in self.agents:
            c = self.client("alice", robot)
            assert c.wait_until_served(WAIT_S), f"{robot}: no agent serves alice's commands through the router"
            assert wait_until(lambda: fresh(c), WAIT_S), f"{robot}: no fresh telemetry through the router"

    # ------------------------------------------------------------ sessions and clients

    def session(self, name: str) -> zenoh.Session:
        """A client session of the router from identity ``name``'s generated config (one each)."""
        if name not in self._sessions:
            self._sessions[name] = self._open(load_config_file(self.directory / f"{name}.json5"))
        return self._sessions[name]

    def local(self, robot: str) -> zenoh.Session:
        """A loopback peer on ``robot``'s own port: what a process on the robot computer is."""
        return self._open(make_config(connect_ports=[self.local_ports[robot]]))

    def _open(self, config: zenoh.Config) -> zenoh.Session:
        s = open_session(config)
        self._opened.append(s)
        return s

    def client(self, name: str, robot: str, **kw: Any) -> StairpilotClient:
        c = StairpilotClient(self.session(name), robot, name, **kw).open()
        self._clients.append(c)
        return c

    def stop(self) -> None:
        for c in self._clients:
            c.close()
        for s in reversed(self._opened):
            s.close()
        for child in reversed(self.children):
            child.stop()

    def diagnose(self) -> str:
        return " | ".join(f"{c.name}: " + " / ".join(c.stderr_text().strip().splitlines()[-3:])
                          for c in self.children)


def deploy(tmp: Path, robots: tuple[str, ...], *, seeds: dict[str, int] | None = None) -> Deployed:
    """Make the key set and start the router and the robots (see the module doc)."""
    ports = {r: free_port() for r in robots}
    endpoint = f"tls/127.0.0.1:{free_port()}"
    directory = tmp / "keys"
    args = ["keys", "init", str(directory), *[a for r in robots for a in ("--robot", r)],
            *[a for o in OPERATORS for a in ("--operator", o)], "--observer", OBSERVER,
            "--router-endpoint", endpoint, "--robot-local-port", str(next(iter(ports.values())))]
    assert cli_main(args) == 0
    net = Deployed(directory, endpoint, ports, tmp / "logs")
    try:
        net.start_router()
        for r in robots:
            net.start_robot(r, (seeds or {}).get(r, 0))
        net.wait_ready()
    except BaseException:
        net.stop()
        raise
    return net


# ---------------------------------------------------------------- waiting and watching


def wait_until(predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.005) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(poll_s)
    return True


def fresh(client: StairpilotClient, limit_s: float = 0.2) -> bool:
    sample = client.latest_telemetry()
    return sample is not None and time.monotonic() - sample.received_s < limit_s and sample.telemetry.link_age_s < 0.05


def telemetry(client: StairpilotClient) -> m.Telemetry:
    sample = client.latest_telemetry()
    assert sample is not None, "no telemetry"
    return sample.telemetry


class Beater(threading.Thread):
    """A client's heartbeats every ``period_s`` from a thread of the test (the caller's loop
    stand-in); :meth:`halt` stops them and returns the last beat sent (its ``stamp_s`` is
    this machine's monotonic clock, the agent's clock too)."""

    def __init__(self, client: StairpilotClient, period_s: float = 0.1) -> None:
        super().__init__(daemon=True)
        self.client, self.period_s = client, period_s
        self._halted = threading.Event()
        self.last: m.Heartbeat | None = None

    def run(self) -> None:
        while True:
            self.last = self.client.beat()
            if self._halted.wait(self.period_s):
                return

    def halt(self) -> m.Heartbeat:
        self._halted.set()
        self.join(5.0)
        assert self.last is not None
        return self.last


def at_rest(t: m.Telemetry) -> bool:
    return t.phase in (Phase.IDLE, Phase.COMPLETED) and t.supervisor is SupervisorState.OK and t.controller == ""


def settle(client: StairpilotClient, timeout_s: float = 15.0) -> None:
    """Until the robot is at rest, unheld, nobody in control: ``client`` takes control (at once,
    or once a silent holder's beat has expired), resets a hold, aborts a run, lets go."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        sample = client.latest_telemetry()
        if sample is not None and at_rest(sample.telemetry):
            return
        client.beat()
        if sample is not None and client.take_control().accepted:
            t = sample.telemetry
            if t.phase not in (Phase.IDLE, Phase.COMPLETED, Phase.SAFE_HOLD):
                client.abort()
            if t.phase is Phase.SAFE_HOLD or t.supervisor is SupervisorState.HOLD or \
                    t.phase not in (Phase.IDLE, Phase.COMPLETED):
                for _ in range(20):
                    client.beat()
                    if client.reset().accepted:
                        break
                    time.sleep(0.05)
            client.release_control()
        time.sleep(0.1)
    raise AssertionError(f"{client.robot_id} did not settle: {client.latest_telemetry()}")


def events_of(client: StairpilotClient, into: list[m.Event]) -> list[m.Event]:
    """Drain ``client``'s events into ``into`` (kept across calls) and return it."""
    into.extend(client.events())
    return into


__all__ = ["Beater", "Deployed", "OBSERVER", "OPERATORS", "WAIT_S", "at_rest", "deploy", "events_of", "fresh",
           "keys", "read_json5", "settle", "telemetry", "wait_until"]
