"""``stairpilot bench latency``: how long an abort takes to stop the tracks, through the real agent.

Set-up, all on loopback with a port of its own: ``stairpilot agent`` as a child
process; in this process a stand-in driver (:class:`StandInDriver`: frames of a
level robot at the IMU rate, an ideal flipper servo, subscribed to the
actuator key) and an operator client.

One trial: reset (after the first), arm, start; wait until the driver has been
sent a moving command (tracks ≠ 0); then ``client.abort()`` and time it until
the driver receives the first command with both tracks at 0 — the agent's hold
output. So every figure includes the query's trip, the agent's wake-up and its
core step, the publish and the actuator command's trip. The abort's Ack round
trip is reported beside it.

Next to it, zenoh's own one-way latency in the same run: ping-pong with an
echo child process (``python -m robot_agent.bench.latency echo``), one way =
round trip / 2, same payload size as a sensor frame.

With ``--ros2`` the robot is a ROS 2 one: a ``stairpilot driver ros2`` child
between the agent and a stand-in ROS 2 robot in this process
(:mod:`robot_agent.bench.ros2_standin`). Each abort is then timed at both ends
in the same trial: the agent's stop command arriving on ``hw/actuators`` (the
direct path, as without ``--ros2``) and the zero Twist arriving on the robot's
``cmd_vel`` (through the driver).

``--via-router``: as deployed (docs/zenoh.md, "Deployed"). A key set is made in a
temporary directory (``stairpilot keys init``: the robot, operator ``bench``, the
router on a free TLS port of 127.0.0.1), a ``stairpilot router`` child serves it
(TLS, mTLS, default-deny access control), the agent runs from the robot's
generated config (a peer: to the router over TLS, to the stand-in driver on
loopback) and the operator's client is a client of the router from ``bench.json5``.
The driver and the echo stay on the robot's loopback.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import math
import os
import signal
import statistics
import sys
import threading
import time
from contextlib import ExitStack
from typing import Any

LATENCY_TARGET_P99_S = 0.005  # the target: abort to actuator, p99 ≤ 5 ms
PING_COUNT = 1000
PING_WARMUP = 50
PING_PAYLOAD_BYTES = 160  # about a msgpack SensorFrame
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
IMU_LSB_MPS2 = 0.0006  # one count of a ±2 g, 16-bit accelerometer (MPU-9250 class)


class StandInDriver:
    """A level robot at rest for the agent: frames at ``rate_hz``, flippers follow their
    targets at once, belts integrate the commanded speeds. Records actuator arrivals."""

    def __init__(self, session: Any, robot: Any, robot_id: str) -> None:
        import zenoh

        from shared import keys

        self.rate_hz = robot.imu.rate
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
            self.moving = not still
            if still and self._watch_from is not None and self.stopped_at is None and now >= self._watch_from:
                self.stopped_at = now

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


def _wait(predicate: Any, timeout_s: float, beat: Any) -> bool:
    deadline = time.perf_counter() + timeout_s
    while not predicate():
        if time.perf_counter() > deadline:
            return False
        beat()
        time.sleep(0.0002)
    return True


def ping_pong(session: Any, key: str, count: int = PING_COUNT) -> list[float]:
    """One-way latencies (s) = round trip / 2 to the echo child on ``key``/ping → ``key``/pong."""
    import zenoh

    got = threading.Event()
    sub = session.declare_subscriber(f"{key}/pong", lambda _s: got.set())
    pub = session.declare_publisher(f"{key}/ping", congestion_control=zenoh.CongestionControl.BLOCK,
                                    priority=zenoh.Priority.REAL_TIME, express=True)
    payload = bytes(PING_PAYLOAD_BYTES)
    out: list[float] = []
    try:
        for i in range(count + PING_WARMUP):
            got.clear()
            t0 = time.perf_counter()
            pub.put(payload)
            if not got.wait(TRIAL_TIMEOUT_S):
                continue
            if i >= PING_WARMUP:
                out.append((time.perf_counter() - t0) / 2.0)
    finally:
        sub.undeclare()
        pub.undeclare()
    return out


def bench_latency(args: argparse.Namespace) -> dict[str, Any]:

    from robot_agent.mission.live import wait_for_link
    from shared.client import HeartbeatPacer, StairpilotClient
    from shared.discovery import wait_for_subscriber
    from shared.errors import UserError
    from shared.messages import Direction
    from shared.proc import ChildProcess, free_port, stairpilot_argv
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
    with ExitStack() as stack:
        session = stack.enter_context(open_session(make_config(listen_port=port)))
        operator_session = session
        if via_router:
            zenoh_flags, operator_session = _deploy_router(stack, robot_id, port)
        echo = stack.enter_context(ChildProcess(
            [sys.executable, "-m", "robot_agent.bench.latency", "echo", str(port), f"bench/{robot_id}"], name="echo"))
        agent = stack.enter_context(ChildProcess(stairpilot_argv(
            "agent", "--robot", args.robot, "--robot-id", robot_id, "--actuator-qos", qos, *zenoh_flags), name="agent"))
        echo.wait_for_line("echo ready", READY_TIMEOUT_S)
        agent.wait_for_line("ready", READY_TIMEOUT_S)
        if ros2:  # the agent -> driver ros2 -> a ROS 2 robot; both ends watched here
            from robot_agent.bench.ros2_standin import ActuatorWatch, StandInRosRobot
            from robot_agent.drivers.ros2.mapping import require_mapping

            require_mapping(robot)
            bridge = stack.enter_context(ChildProcess(stairpilot_argv(
                "driver", "ros2", "--robot", args.robot, "--robot-id", robot_id, *zenoh_flags), name="driver"))
            bridge.wait_for_line("ready", READY_TIMEOUT_S)
            ros_robot = StandInRosRobot(session, robot).start()
            stack.callback(ros_robot.close)
            driver: Any = ActuatorWatch(session, robot_id)
            ends = [driver, ros_robot]
        else:
            driver = StandInDriver(session, robot, robot_id).start()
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
        for setup in (client.take_control(), client.set_stairs(stairs.incline, stairs.pitch, stairs.steps)):
            if not setup.accepted:
                raise UserError(f"bench latency: {setup.describe()}")
        stops: list[float] = []
        ros_stops: list[float] = []
        acks: list[float] = []
        failed: list[str] = []
        for i in range(aborts):
            beat()
            results = [client.reset()] if i else []
            # the level calibration needs LEVEL_WINDOW_S of still frames after the last trial's drive:
            # arm again until it does (bounded), as an operator at the console would
            armed = client.arm(Direction.ASCEND)
            deadline = time.monotonic() + ARM_RETRY_S
            while not armed.accepted and "level calibration" in armed.describe() and time.monotonic() < deadline:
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
        one_way = ping_pong(session, f"bench/{robot_id}")
    if not stops:
        raise UserError(f"bench latency: no abort was timed ({failed[:3]})")
    stop_q = _quantiles(stops)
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
        "control_rate_hz": robot.supervisor.control_rate,
        "abort_to_actuator": stop_q,
        **ros2_figures,
        "abort_ack_round_trip": _quantiles(acks),
        "zenoh_one_way": _quantiles(one_way) if one_way else None,
        "target_p99_ms": LATENCY_TARGET_P99_S * 1e3,
        "meets_target": stop_q["p99_ms"] <= LATENCY_TARGET_P99_S * 1e3,
        "zenoh_version": importlib.metadata.version("eclipse-zenoh"),
    }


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
        print("echo ready", file=sys.stderr, flush=True)
        stop.wait()
    return 0


def stand_in_main(port: int, robot_id: str) -> int:
    """The stand-in driver as a process of its own (live tests run it at real-time priority)."""
    from shared.profiles import load_robot
    from shared.zenoh_config import make_config, open_session

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with open_session(make_config(connect_ports=[port])) as session:
        driver = StandInDriver(session, load_robot("kenaf"), robot_id).start()
        print("stand-in ready", file=sys.stderr, flush=True)
        stop.wait()
        driver.close()
    return 0


USAGE = "usage: python -m robot_agent.bench.latency echo PORT KEY | standin PORT ROBOT_ID"

if __name__ == "__main__":  # the bench's helper children
    if len(sys.argv) == 4 and sys.argv[1] in ("echo", "standin"):
        main = echo_main if sys.argv[1] == "echo" else stand_in_main
        sys.exit(main(int(sys.argv[2]), sys.argv[3]))
    print(USAGE, file=sys.stderr)
    sys.exit(2)
