"""``stairpilot bench latency``: how long an abort takes to stop the tracks, through the real agent.

Set-up, all on loopback with a port of its own, three processes as on a robot:
``stairpilot agent``, a stand-in driver (:class:`StandInDriver`: frames of a
level robot at the IMU rate, an ideal flipper servo, subscribed to the actuator
key; ``python -m robot_agent.bench.latency standin``) and this one, the operator
client. The driver stamps each command's arrival in its subscriber callback and
tells this process, on ``bench/<id>/driver``, when its tracks start and stop
being driven (perf_counter is the system-wide monotonic clock, so its stamps
compare with this process's). In a process of its own its callback never waits
for this one's GIL (the client thread wakes up with the Ack at the same moment).

One trial: reset (after the first), arm, start; wait until the driver has been
sent a moving command (tracks ≠ 0); then ``client.abort()`` and time it until
the driver receives the first command with both tracks at 0 — the agent's hold
output. So every figure includes the query's trip, the agent's wake-up and its
core step, the publish and the actuator command's trip. The abort's Ack round
trip is reported beside it.

The floor, in the same run: zenoh's bare two-hop round trip — this process puts
a payload the size of a sensor frame, an echo child process (``python -m
robot_agent.bench.latency echo``) puts it back from its subscriber callback —
the same two hops as client → agent → driver, with nothing done at the middle
one; and the same with the first hop a query (a get to the echo's queryable,
which puts from its callback), as an abort's first hop is. PINGS_PER_TRIAL of
each follow every abort trial, so a noisy spell of the host hits all alike.
``zenoh_one_way`` is half the first, as before.

Priority: the robot's processes — the agent, the driver (or ``driver ros2``) —
and the echo, the floor's middle hop, run under ``chrt -f 10`` where this machine
allows it, as deployed (docs/agent.md, "Deployment: real-time priority");
``--normal-priority`` starts them as ordinary processes. The bench process, the
operator's client, stays at normal priority. ``children_priority`` says which.

Aborts during set_stairs (``--set-stairs-aborts``): at rest, a set_stairs is sent
(a thread), then an abort DURING_SET_STAIRS_DELAY_S later, while the agent is
planning the stairs (10-50 ms); timed to the abort's Ack and to the arrival of
its hold event. ``overlapped`` counts the trials where the set_stairs was then
refused because the abort won (the abort was acted on before the planning ended).

With ``--ros2`` the robot is a ROS 2 one: a ``stairpilot driver ros2`` child
between the agent and a stand-in ROS 2 robot in this process
(:mod:`robot_agent.bench.ros2_standin`). Each abort is then timed at both ends
in the same trial: the agent's stop command arriving on ``hw/actuators`` (the
direct path, as without ``--ros2``; there is no stand-in driver child then) and
the zero Twist arriving on the robot's ``cmd_vel`` (through the driver).

``--via-router``: as deployed (docs/zenoh.md, "Deployed"). A key set is made in a
temporary directory (``stairpilot keys init``: the robot, operator ``bench``, the
router on a free TLS port of 127.0.0.1), a ``stairpilot router`` child serves it
(TLS, mTLS, default-deny access control), the agent runs from the robot's
generated config (a peer: to the router over TLS, to the stand-in driver on
loopback) and the operator's client is a client of the router from ``bench.json5``.
The driver and the echo stay on the robot's loopback; the stand-in driver runs in
this process then (the generated config connects the agent to one loopback
peer and listens nowhere, so a driver child beside this process would not reach it).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import math
import os
import signal
import statistics
import struct
import sys
import threading
import time
from contextlib import ExitStack
from typing import Any

LATENCY_TARGET_P99_S = 0.005  # the target: abort to actuator, p99 ≤ 5 ms
PING_COUNT = 1000  # ping-pongs timed after the trials (besides those between them)
PINGS_PER_TRIAL = 5  # bare two-hop round trips after every abort trial
PING_WARMUP = 50
DURING_SET_STAIRS_DELAY_S = (0.006, 0.020)  # abort this long after the set_stairs (uniform): mid-planning
TWO_HOP_TARGET_RATIO = 1.5  # issue 15: abort p99 ≤ 1.5 x the bare two-hop p99 of the same run
DURING_SET_STAIRS_TARGET_S = 0.002  # issue 15: an abort during set_stairs acts within 2 ms
PING_PAYLOAD_BYTES = 160  # about a msgpack SensorFrame
QUERY_PAYLOAD_BYTES = 80  # about a msgpack Abort
TRIAL_TIMEOUT_S = 1.0  # bound on every wait inside a trial
READY_TIMEOUT_S = 90.0
STAND_IN_FLIPPER_RAD = 0.5  # the stand-in robot's flippers start here (rad)


def _quantiles(values: list[float]) -> dict[str, float]:
    s = sorted(values)

    def q(p: float) -> float:  # nearest rank
        return s[min(len(s) - 1, max(0, math.ceil(p * len(s)) - 1))]

    return {"p50_ms": round(q(0.5) * 1e3, 3), "p99_ms": round(q(0.99) * 1e3, 3),
            "max_ms": round(s[-1] * 1e3, 3), "mean_ms": round(statistics.fmean(s) * 1e3, 3), "n": len(s)}


ARM_RETRY_S = 3.0  # how long a trial retries an arm refused for the level calibration (its window is 2 s)


def _passing_refusal(text: str) -> bool:
    """An arm refused for what passes by itself: the level calibration's window still filling, or an
    automatic pause (a short sensor gap on a busy machine: docs/safety.md) not yet gone on."""
    return "level calibration" in text or "(paused: " in text
IMU_LSB_MPS2 = 0.0006  # one count of a ±2 g, 16-bit accelerometer (MPU-9250 class)


class StandInDriver:
    """A level robot at rest for the agent: frames at ``rate_hz``, flippers follow their
    targets at once, belts integrate the commanded speeds. Records actuator arrivals."""

    def __init__(self, session: Any, robot: Any, robot_id: str, *, report: bool = False) -> None:
        import zenoh

        from shared import keys

        self.rate_hz = robot.imu.rate
        # moving <-> still transitions, stamped on arrival, for a bench in another process
        self._report = session.declare_publisher(driver_key(robot_id), congestion_control=zenoh.CongestionControl.BLOCK,
                                                 reliability=zenoh.Reliability.RELIABLE) if report else None
        self._pub = session.declare_publisher(keys.sensors(robot_id), congestion_control=zenoh.CongestionControl.DROP,
                                              priority=zenoh.Priority.REAL_TIME, express=True)
        self._sub = session.declare_subscriber(keys.actuators(robot_id), self._on_command)
        self._lock = threading.Lock()
        self._flippers = (STAND_IN_FLIPPER_RAD, STAND_IN_FLIPPER_RAD)
        self._speeds = (0.0, 0.0)
        self._tracks = [0.0, 0.0]
        self._watch_from: float | None = None
        self.stopped_at: float | None = None  # first all-stop command after watch_stop()
        self.moving = False  # the newest command drives the tracks
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="stand-in-driver", daemon=True)

    def _on_command(self, sample: Any) -> None:  # zenoh thread
        from shared.messages import ActuatorCommand
        from shared.wire import decode

        now = time.perf_counter()
        cmd = decode(sample.payload, ActuatorCommand)
        still = cmd.track_left_mps == 0.0 and cmd.track_right_mps == 0.0
        with self._lock:
            self._flippers = (cmd.flipper_front_rad, cmd.flipper_rear_rad)
            self._speeds = (cmd.track_left_mps, cmd.track_right_mps)
            changed = self.moving == still
            self.moving = not still
            if still and self._watch_from is not None and self.stopped_at is None and now >= self._watch_from:
                self.stopped_at = now
        if changed and self._report is not None:
            self._report.put(DRIVER_REPORT.pack(not still, now))

    def watch_stop(self, from_s: float) -> None:
        with self._lock:
            self._watch_from, self.stopped_at = from_s, None

    def _run(self) -> None:
        from shared.messages import SensorFrame
        from shared.wire import encode

        period = 1.0 / self.rate_hz
        start = time.monotonic()
        k = 0
        while not self._stop.is_set():
            k += 1
            with self._lock:
                front, rear = self._flippers
                self._tracks[0] += self._speeds[0] * period
                self._tracks[1] += self._speeds[1] * period
                left, right = self._tracks
            # a level robot's IMU, with a real sensor's least-significant-bit flicker: a frozen,
            # bit-identical reading while the tracks move is what the agent holds for (imu_stuck)
            lsb = IMU_LSB_MPS2 * ((k * 7) % 3 - 1)
            self._pub.put(encode(SensorFrame(seq=k, stamp_s=time.monotonic(), accel_mps2=(lsb, 0.0, 9.80665 - lsb),
                                             gyro_radps=(0.0, 0.0, lsb * 1e-3), track_left_m=left, track_right_m=right,
                                             flipper_front_rad=front, flipper_rear_rad=rear)))
            self._stop.wait(max(0.0, start + k * period - time.monotonic()))

    def start(self) -> StandInDriver:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._sub.undeclare()
        self._pub.undeclare()
        if self._report is not None:
            self._report.undeclare()


DRIVER_REPORT = struct.Struct("<?d")  # (tracks driven, perf_counter at the command's arrival)


def driver_key(robot_id: str) -> str:
    return f"bench/{robot_id}/driver"


class DriverWatch:
    """What the stand-in driver child reports: whether its tracks are driven, and the first
    stop it saw after :meth:`watch_stop` (its arrival stamp, perf_counter)."""

    def __init__(self, session: Any, robot_id: str) -> None:
        self._lock = threading.Lock()
        self.moving = False
        self._watch_from: float | None = None
        self.stopped_at: float | None = None
        self._sub = session.declare_subscriber(driver_key(robot_id), self._on_report)

    def _on_report(self, sample: Any) -> None:  # zenoh thread
        moving, at = DRIVER_REPORT.unpack(sample.payload.to_bytes())
        with self._lock:
            self.moving = moving
            if not moving and self._watch_from is not None and self.stopped_at is None and at >= self._watch_from:
                self.stopped_at = at

    def watch_stop(self, from_s: float) -> None:
        with self._lock:
            self._watch_from, self.stopped_at = from_s, None

    def close(self) -> None:
        self._sub.undeclare()


def _wait(predicate: Any, timeout_s: float, beat: Any) -> bool:
    deadline = time.perf_counter() + timeout_s
    while not predicate():
        if time.perf_counter() > deadline:
            return False
        beat()
        time.sleep(0.0002)
    return True


class PingPong:
    """Bare two-hop round trips (s) through the echo child: ``key``/ping → ``key``/pong."""

    def __init__(self, session: Any, key: str) -> None:
        import zenoh

        self._got = threading.Event()
        self._arrived = 0.0
        self._sub = session.declare_subscriber(f"{key}/pong", self._on_pong)
        self._pub = session.declare_publisher(f"{key}/ping", congestion_control=zenoh.CongestionControl.BLOCK,
                                              priority=zenoh.Priority.REAL_TIME, express=True)
        self._payload = bytes(PING_PAYLOAD_BYTES)
        self.round_trips: list[float] = []
        self.query_round_trips: list[float] = []  # a query to the echo, which puts the pong from its callback
        self._session, self._query_key = session, f"{key}/query"
        self._query_qos = {"congestion_control": zenoh.CongestionControl.BLOCK, "priority": zenoh.Priority.REAL_TIME,
                           "express": True, "consolidation": zenoh.ConsolidationMode.NONE}  # as the client's abort

    def _on_pong(self, _sample: Any) -> None:  # zenoh thread: the time first, as the driver's callback does
        self._arrived = time.perf_counter()
        self._got.set()

    def run(self, count: int, *, keep: bool = True) -> None:
        for _ in range(count):
            self._got.clear()
            t0 = time.perf_counter()
            self._pub.put(self._payload)
            if self._got.wait(TRIAL_TIMEOUT_S) and keep:
                self.round_trips.append(self._arrived - t0)
            if self._session is not None:  # and the same two hops with a query first, as an abort goes
                self._got.clear()
                t0 = time.perf_counter()
                replies = self._session.get(self._query_key, payload=self._payload[:QUERY_PAYLOAD_BYTES],
                                            timeout=TRIAL_TIMEOUT_S, **self._query_qos)
                if self._got.wait(TRIAL_TIMEOUT_S) and keep:
                    self.query_round_trips.append(self._arrived - t0)
                for _reply in replies:  # until the echo finalises the query
                    pass

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()


def ping_pong(session: Any, key: str, count: int = PING_COUNT) -> list[float]:
    """One-way latencies (s) = round trip / 2 to the echo child on ``key``/ping → ``key``/pong."""
    pings = PingPong(session, key)
    try:
        pings.run(PING_WARMUP, keep=False)
        pings.run(count)
    finally:
        pings.close()
    return [rt / 2.0 for rt in pings.round_trips]


class EventWatch:
    """Arrival time (perf_counter) of the agent's first hold event after :meth:`arm`."""

    def __init__(self, session: Any, robot_id: str) -> None:
        from shared import keys

        self._lock = threading.Lock()
        self._from: float | None = None
        self.hold_at: float | None = None
        self._sub = session.declare_subscriber(keys.events(robot_id), self._on_event)

    def _on_event(self, sample: Any) -> None:  # zenoh thread
        from shared.messages import Event, EventKind
        from shared.wire import decode

        now = time.perf_counter()
        ev = decode(sample.payload, Event)
        with self._lock:
            if ev.kind is EventKind.HOLD and self._from is not None and self.hold_at is None:
                self.hold_at = now

    def arm(self, from_s: float) -> None:
        with self._lock:
            self._from, self.hold_at = from_s, None

    def close(self) -> None:
        self._sub.undeclare()


def bench_latency(args: argparse.Namespace) -> dict[str, Any]:

    from robot_agent.mission.live import wait_for_link
    from shared.client import HeartbeatPacer, StairpilotClient
    from shared.discovery import wait_for_subscriber
    from shared.errors import UserError
    from shared.messages import Direction
    from shared.proc import ChildProcess, free_port, realtime_prefix, stairpilot_argv
    from shared.profiles import load_robot, load_stairs
    from shared.zenoh_config import make_config, open_session

    aborts = args.aborts
    if aborts < 1:
        raise UserError(f"--aborts {aborts} is not allowed; expected a whole number ≥ 1")
    robot, stairs = load_robot(args.robot), load_stairs(args.stairs)
    port, robot_id = free_port(), f"bench-{os.getpid()}"
    qos = getattr(args, "actuator_qos", "drop")
    ros2 = getattr(args, "ros2", False)
    via_router = bool(getattr(args, "via_router", False))
    zenoh_flags = ["--zenoh-port", str(port)]
    # the robot's processes (agent, driver) at real-time priority as deployed (docs/agent.md), and
    # the echo, the floor's middle hop, alike: where this machine allows it, else all at normal priority
    rt = [] if getattr(args, "normal_priority", False) else realtime_prefix()
    with ExitStack() as stack:
        session = stack.enter_context(open_session(make_config(listen_port=port)))
        operator_session = session
        if via_router:
            zenoh_flags, operator_session = _deploy_router(stack, robot_id, port)
        echo = stack.enter_context(ChildProcess(
            rt + [sys.executable, "-m", "robot_agent.bench.latency", "echo", str(port), f"bench/{robot_id}"],
            name="echo"))
        agent = stack.enter_context(ChildProcess(rt + stairpilot_argv(
            "agent", "--robot", args.robot, "--robot-id", robot_id, "--actuator-qos", qos, *zenoh_flags), name="agent"))
        echo.wait_for_line("echo ready", READY_TIMEOUT_S)
        agent.wait_for_line("ready", READY_TIMEOUT_S)
        if ros2:  # the agent -> driver ros2 -> a ROS 2 robot; both ends watched here
            from robot_agent.bench.ros2_standin import ActuatorWatch, StandInRosRobot
            from robot_agent.drivers.ros2.mapping import require_mapping

            require_mapping(robot)
            bridge = stack.enter_context(ChildProcess(rt + stairpilot_argv(
                "driver", "ros2", "--robot", args.robot, "--robot-id", robot_id, *zenoh_flags), name="driver"))
            bridge.wait_for_line("ready", READY_TIMEOUT_S)
            ros_robot = StandInRosRobot(session, robot).start()
            stack.callback(ros_robot.close)
            driver: Any = ActuatorWatch(session, robot_id)
            ends = [driver, ros_robot]
        elif via_router:  # the robot's generated config links the agent to one loopback peer: this one
            driver = StandInDriver(session, robot, robot_id).start()
            ends = [driver]
        else:  # the stand-in driver in a process of its own, as on a robot
            driver = DriverWatch(session, robot_id)
            standin = stack.enter_context(ChildProcess(
                rt + [sys.executable, "-m", "robot_agent.bench.latency", "standin", str(port), robot_id, args.robot],
                name="standin"))
            standin.wait_for_line("stand-in ready", READY_TIMEOUT_S)
            ends = [driver]
        stack.callback(driver.close)
        client = stack.enter_context(StairpilotClient(operator_session, robot_id, "bench"))
        wait_for_link(operator_session, client, robot_id)
        wait_for_subscriber(session, f"bench/{robot_id}/ping", 5.0)
        pacer = HeartbeatPacer()

        def beat() -> None:
            if pacer.due(time.monotonic()):
                client.beat()

        beat()
        taken = client.take_control()
        if not taken.accepted:
            raise UserError(f"bench latency: {taken.describe()}")
        client.reset()  # a hold from the start-up (the driver's first frames came late): cleared, else refused
        set_up = client.set_stairs(stairs.incline, stairs.pitch, stairs.steps)
        if not set_up.accepted:
            raise UserError(f"bench latency: {set_up.describe()}")
        pings = PingPong(session, f"bench/{robot_id}")
        stack.callback(pings.close)
        pings.run(PING_WARMUP, keep=False)
        stops: list[float] = []
        ros_stops: list[float] = []
        acks: list[float] = []
        failed: list[str] = []
        for i in range(aborts):
            pings.run(PINGS_PER_TRIAL)
            beat()
            results = [client.reset()] if i else []
            # the level calibration needs LEVEL_WINDOW_S of still frames after the last trial's drive, and an
            # automatic pause goes on by itself: arm again until then (bounded), as an operator would
            armed = client.arm(Direction.ASCEND)
            deadline = time.monotonic() + ARM_RETRY_S
            while not armed.accepted and _passing_refusal(armed.describe()) and time.monotonic() < deadline:
                _wait(lambda: False, 0.1, beat)
                armed = client.arm(Direction.ASCEND)
            results += [armed, client.start()]
            bad = [r.describe() for r in results if not r.accepted]
            if bad or not _wait(lambda: all(e.moving for e in ends), TRIAL_TIMEOUT_S, beat):
                failed.append("; ".join(bad) or "the tracks were never commanded to move")
                client.abort()
                continue
            t0 = time.perf_counter()
            for end in ends:
                end.watch_stop(t0)
            result = client.abort()
            if not result.accepted or not _wait(lambda: all(e.stopped_at is not None for e in ends),
                                                TRIAL_TIMEOUT_S, beat):
                failed.append(result.describe() if not result.accepted else "no stop command arrived")
                continue
            stops.append(driver.stopped_at - t0)  # type: ignore[operator]
            if ros2:
                ros_stops.append(ends[1].stopped_at - t0)
            acks.append(result.elapsed_s)
        during = _aborts_during_set_stairs(session, client, robot_id, stairs, getattr(args, "set_stairs_aborts", 0),
                                           beat, pings)
        pings.run(PING_COUNT)
    if not stops:
        raise UserError(f"bench latency: no abort was timed ({failed[:3]})")
    stop_q = _quantiles(stops)
    two_hop = _quantiles(pings.round_trips)
    query_hop = _quantiles(pings.query_round_trips)
    ratio = stop_q["p99_ms"] / two_hop["p99_ms"]
    ros2_figures: dict[str, Any] = {}
    if ros2:
        twist_q = _quantiles(ros_stops)
        ros2_figures = {
            "abort_to_twist": twist_q,  # the zero Twist at the ROS 2 robot, through `driver ros2`
            "ros2_p99_over_direct": round(twist_q["p99_ms"] / stop_q["p99_ms"], 2),
            "ros2_p50_extra_ms": round(twist_q["p50_ms"] - stop_q["p50_ms"], 3),
        }
    return {
        "target": "latency",
        "robot": robot.name,
        "aborts": aborts,
        "timed": len(stops),
        "failed": len(failed),
        "failures": failed[:5],
        "actuator_qos": qos,
        "ros2": ros2,
        "via_router": via_router,  # the operator through a TLS router with access control
        "children_priority": "SCHED_FIFO 10 (chrt -f 10)" if rt else "normal",
        "control_rate_hz": robot.supervisor.control_rate,
        "abort_to_actuator": stop_q,
        **ros2_figures,
        "abort_ack_round_trip": _quantiles(acks),
        "zenoh_two_hop_round_trip": two_hop,  # the floor: two hops (put, put) with nothing in between
        "abort_p99_over_two_hop_p99": round(ratio, 2),
        # the same with the first hop a query, as an abort's is (a get to a queryable that puts)
        "zenoh_query_two_hop_round_trip": query_hop,
        "abort_p99_over_query_two_hop_p99": round(stop_q["p99_ms"] / query_hop["p99_ms"], 2),
        "zenoh_one_way": _quantiles([rt / 2.0 for rt in pings.round_trips]),
        "during_set_stairs": during,
        "target_p99_ms": LATENCY_TARGET_P99_S * 1e3,
        "meets_target": stop_q["p99_ms"] <= LATENCY_TARGET_P99_S * 1e3,
        "target_two_hop_ratio": TWO_HOP_TARGET_RATIO,
        "meets_two_hop_target": ratio <= TWO_HOP_TARGET_RATIO,
        "zenoh_version": importlib.metadata.version("eclipse-zenoh"),
    }


def _aborts_during_set_stairs(session: Any, client: Any, robot_id: str, stairs: Any, trials: int, beat: Any,
                              pings: PingPong) -> dict[str, Any] | None:
    """Aborts sent while the agent plans a set_stairs, at rest (module docstring)."""
    import random

    if trials <= 0:
        return None
    watch = EventWatch(session, robot_id)
    rng = random.Random(0x5E7)
    acks: list[float] = []
    holds: list[float] = []
    overlapped = 0
    try:
        for _ in range(trials):
            beat()
            pings.run(PINGS_PER_TRIAL)
            client.reset()  # out of the last trial's hold (the first: after the moving trials)
            beat()
            later: dict[str, Any] = {}
            sender = threading.Thread(target=lambda: later.setdefault(
                "r", client.set_stairs(stairs.incline, stairs.pitch, stairs.steps)), daemon=True)
            sender.start()
            time.sleep(rng.uniform(*DURING_SET_STAIRS_DELAY_S))
            t0 = time.perf_counter()
            watch.arm(t0)
            result = client.abort()
            sender.join(TRIAL_TIMEOUT_S * 2)
            _wait(lambda: watch.hold_at is not None, TRIAL_TIMEOUT_S, beat)
            if not result.accepted:
                continue
            acks.append(result.elapsed_s)
            if watch.hold_at is not None:
                holds.append(watch.hold_at - t0)
            stairs_result = later.get("r")
            overlapped += stairs_result is not None and not stairs_result.accepted
    finally:
        watch.close()
    if not acks:
        return {"trials": trials, "timed": 0}
    ack_q = _quantiles(acks)
    return {"trials": trials, "timed": len(acks), "overlapped": overlapped,
            "delay_ms": [d * 1e3 for d in DURING_SET_STAIRS_DELAY_S],
            "abort_ack_round_trip": ack_q, "abort_to_hold_event": _quantiles(holds) if holds else None,
            "target_ms": DURING_SET_STAIRS_TARGET_S * 1e3,
            "meets_target": ack_q["p99_ms"] <= DURING_SET_STAIRS_TARGET_S * 1e3}


def _deploy_router(stack: ExitStack, robot_id: str, local_port: int) -> tuple[list[str], Any]:
    """--via-router: a key set in a temporary directory, a router child serving it, and the
    operator's session from it. Returns (the agent's zenoh flags, the operator's session)."""
    import tempfile
    from pathlib import Path

    from shared.cli import main as cli_main
    from shared.errors import UserError
    from shared.proc import ChildProcess, free_port, stairpilot_argv
    from shared.zenoh_config import load_config_file, open_session

    directory = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="stairpilot-bench-"))) / "keys"
    endpoint = f"tls/127.0.0.1:{free_port()}"
    with open(os.devnull, "w") as quiet, _redirect_stdout(quiet), _redirect_stderr(quiet):
        status = cli_main(["keys", "init", str(directory), "--robot", robot_id, "--operator", "bench",
                           "--router-endpoint", endpoint, "--robot-local-port", str(local_port)])
    if status != 0:
        raise UserError("bench latency --via-router: keys init failed")
    router = stack.enter_context(ChildProcess(
        stairpilot_argv("router", "--zenoh-config", str(directory / "router.json5")), name="router"))
    router.wait_for_line("router: ready", READY_TIMEOUT_S)
    operator = stack.enter_context(open_session(load_config_file(directory / "bench.json5")))
    return ["--zenoh-config", str(directory / f"{robot_id}.json5")], operator


def _redirect_stdout(stream: Any) -> Any:
    import contextlib

    return contextlib.redirect_stdout(stream)


def _redirect_stderr(stream: Any) -> Any:
    import contextlib

    return contextlib.redirect_stderr(stream)


def echo_main(port: int, key: str) -> int:
    """The ping-pong partner: every payload on ``key``/ping is put back on ``key``/pong, from
    the subscriber callback itself (as zenoh's own z_pong does: the least work per trip)."""
    import zenoh

    from shared.zenoh_config import make_config, open_session

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with open_session(make_config(connect_ports=[port])) as session:
        pub = session.declare_publisher(f"{key}/pong", congestion_control=zenoh.CongestionControl.BLOCK,
                                        priority=zenoh.Priority.REAL_TIME, express=True)
        session.declare_subscriber(f"{key}/ping", lambda s: pub.put(s.payload))
        pong = bytes(PING_PAYLOAD_BYTES)

        def on_query(query: Any) -> None:
            pub.put(pong)
            query.drop()  # finalised: the asker's get() ends now

        session.declare_queryable(f"{key}/query", on_query, complete=True)
        print("echo ready", file=sys.stderr, flush=True)
        stop.wait()
    return 0


def stand_in_main(port: int, robot_id: str, robot: str = "kenaf") -> int:
    """The stand-in driver as a process of its own (live tests run it at real-time priority)."""
    from shared.profiles import load_robot
    from shared.zenoh_config import make_config, open_session

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with open_session(make_config(connect_ports=[port])) as session:
        driver = StandInDriver(session, load_robot(robot), robot_id, report=True).start()
        print("stand-in ready", file=sys.stderr, flush=True)
        stop.wait()
        driver.close()
    return 0


USAGE = "usage: python -m robot_agent.bench.latency echo PORT KEY | standin PORT ROBOT_ID [ROBOT]"

if __name__ == "__main__":  # the bench's helper children
    if len(sys.argv) == 4 and sys.argv[1] == "echo":
        sys.exit(echo_main(int(sys.argv[2]), sys.argv[3]))
    if len(sys.argv) in (4, 5) and sys.argv[1] == "standin":
        sys.exit(stand_in_main(int(sys.argv[2]), *sys.argv[3:]))
    print(USAGE, file=sys.stderr)
    sys.exit(2)
