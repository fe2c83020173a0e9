"""The simulated robot as a zenoh driver node, in real time (``stairpilot sim``).

One loop on the monotonic clock at the IMU rate. Each tick: judge the actuator
payloads that arrived (the zenoh callback only queues bytes), pick the command
(the newest valid one, or stop after COMMAND_TIMEOUT_S without one), step the
simulator one IMU period, publish the sensor frame; at lower rates publish the
ground truth and a status, and log the world to rerun. Ticks are scheduled by
absolute deadlines (``start + k·dt``), so the rate never drifts; a late tick
runs at once and is counted (docs/simulator.md, "Driver node").

QoS: sensor frames ``DROP``, ``REAL_TIME`` — a control loop wants the newest
frame now, never a queue of old ones, and a slow subscriber must not stall the
simulator — but **not express**: express sends every frame as its own batch,
REAL_TIME's queue holds two, and zenoh drops after a 1 ms wait, so the
catch-up burst after a stall lost frames (40 in a loaded minute; a 25-frame
burst test: 14 lost express, 0 batched, for ~0.1 ms more latency). Truth
``DROP``, ``DATA_LOW`` (for tests and viewers); status ``DROP``, ``DATA``.
"""

from __future__ import annotations

import sys
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import zenoh

from shared.rerun_target import RERUN_OFF, RerunTarget
from robot_agent.drivers.sim import Simulator
from robot_agent.drivers.sim.messages import MAX_STATUS_TEXT, SimStatus, encode_status, encode_truth
from robot_agent.drivers.sim.node_core import (
    COMMAND_TIMEOUT_S,
    REFUSAL_LOG_INTERVAL_S,
    CommandGate,
    CommandLimits,
    CommandQueue,
    Histogram,
    RateLimiter,
    TickSchedule,
)
from shared import keys
from shared.errors import UserError
from shared.messages import SensorFrame
from shared.profiles import RobotProfile, StairProfile
from shared.wire import WireError, encode
from shared.zenoh_config import open_local_session, open_session

TRUTH_RATE_HZ = 50.0  # truth on zenoh and the rerun time series
RERUN_WORLD_RATE_HZ = 25.0  # robot outline and contacts in rerun (the costliest log calls)
STATUS_PERIOD_S = 0.5
FAILURE_CHECK_PERIOD_S = 0.1
PREFIX = "stairpilot sim:"

if TYPE_CHECKING:
    from robot_agent.drivers.sim.rerun_log import TruthLogger


def _every(period_s: float, dt: float) -> int:
    return max(1, round(period_s / dt))


@dataclass
class NodeReport:
    """What a run did (returned by :func:`run_node`, printed on exit)."""

    sim_time_s: float
    wall_time_s: float
    frames_published: int
    commands_valid: int
    commands_refused: int
    commands_dropped: int
    missed_deadlines: int
    skipped_ticks: int
    tick_p50_s: float
    tick_p99_s: float
    tick_max_s: float
    late_p99_s: float
    cpu_s: float
    rerun_calls: int

    def line(self) -> str:
        cpu_pct = 100.0 * self.cpu_s / self.wall_time_s if self.wall_time_s > 0 else 0.0
        return (f"{PREFIX} stopped at t = {self.sim_time_s:.2f} s after {self.wall_time_s:.2f} s wall: "
                f"{self.frames_published} frames, {self.missed_deadlines} missed deadlines, "
                f"{self.skipped_ticks} skipped ticks; commands {self.commands_valid} valid, "
                f"{self.commands_refused} refused, {self.commands_dropped} dropped; tick "
                f"p50 {self.tick_p50_s * 1e3:.2f} ms, p99 {self.tick_p99_s * 1e3:.2f} ms, "
                f"max {self.tick_max_s * 1e3:.2f} ms; start late p99 {self.late_p99_s * 1e3:.2f} ms; "
                f"cpu {self.cpu_s:.2f} s ({cpu_pct:.1f} %); {self.rerun_calls} rerun log calls")


def _say(line: str) -> None:
    print(f"{PREFIX} {line}", file=sys.stderr, flush=True)


def main(
    config: zenoh.Config | None,
    robot: RobotProfile,
    stairs: StairProfile,
    robot_id: str,
    seed: int,
    *,
    noise: str = "default",
    placement: str = "ascend",
    heading_error_rad: float = 0.0,
    zenoh_port: int | None = None,
    rerun: RerunTarget = RERUN_OFF,
    recording_id: str | None = None,
    duration_s: float | None = None,
    stop: threading.Event | None = None,
) -> int:
    """Run the driver node until ``stop`` is set or ``duration_s`` of simulation time (s) passed.

    ``config``: the zenoh configuration (e.g. a ``--zenoh-config`` file); None joins
    this machine's loopback peers through the rendezvous ``zenoh_port``
    (:func:`shared.zenoh_config.open_local_session`). ``heading_error_rad``: ϕ at
    t = 0 (rad). Bad arguments raise UserError. Returns the exit status (0).
    """
    try:
        robot_id = keys.check_robot_id(robot_id)
        sim = Simulator(robot, stairs, seed=seed, noise=noise)
        first = sim.reset(placement=placement, heading_error_rad=heading_error_rad)  # type: ignore[arg-type]
    except ValueError as exc:
        raise UserError(str(exc)) from None
    stop = stop or threading.Event()
    recording_id = recording_id or f"sim-{robot_id}-{uuid.uuid4().hex[:12]}"
    rec = None
    if rerun.kind != "off":  # rerun takes a second to import: only when asked for
        from robot_agent.drivers.sim.rerun_log import TruthLogger, close_recording, open_recording

        rec = open_recording(rerun, recording_id, warn=lambda line: print(line, file=sys.stderr, flush=True))
    try:
        session = open_session(config) if config is not None else open_local_session(zenoh_port)
        with session:
            logger = TruthLogger(rec, robot, stairs) if rec is not None else None
            sink = f"{rerun.kind} {rerun.where}".strip()
            where = f"; rerun recording {recording_id} ({sink})" if rec is not None else ""
            ready = (f"ready: robot {robot.name} as {robot_id!r} on stairs {stairs.name} ({placement}), "
                     f"seed {seed}, noise {noise}; sensors on {keys.sensors(robot_id)} at "
                     f"{robot.imu.rate:g} Hz{where}")
            report = run_node(session, sim, robot_id, first, stop, logger=logger, duration_s=duration_s,
                              on_ready=lambda: _say(ready))
    finally:
        if rec is not None:
            close_recording(rec, rerun)
    print(report.line(), file=sys.stderr, flush=True)
    return 0


def run_node(
    session: zenoh.Session,
    sim: Simulator,
    robot_id: str,
    first: SensorFrame,
    stop: threading.Event,
    *,
    logger: TruthLogger | None = None,
    duration_s: float | None = None,
    on_ready: Callable[[], None] = lambda: None,
    clock: Callable[[], float] = time.monotonic,
) -> NodeReport:
    """The real-time loop on an open session, after ``sim.reset`` returned ``first``."""
    robot, dt = sim.robot, sim.dt
    queue = CommandQueue()
    gate = CommandGate(CommandLimits.of(robot), _every(COMMAND_TIMEOUT_S, dt))
    refusals = RateLimiter(REFUSAL_LOG_INTERVAL_S)
    ticks, late = Histogram(), Histogram()
    truth_every, world_every = _every(1.0 / TRUTH_RATE_HZ, dt), _every(1.0 / RERUN_WORLD_RATE_HZ, dt)
    status_every, failures_every = _every(STATUS_PERIOD_S, dt), _every(FAILURE_CHECK_PERIOD_S, dt)
    # rerun's calls are spread out: series on ticks 0 mod 4, the outline on 2 mod 8, the contacts
    # on 6 mod 8 (at 200 Hz), so no tick carries more than one group (≈ 0.3 ms each)

    token = session.liveliness().declare_token(keys.sim_alive(robot_id))  # held until the session closes
    pub_sensors = session.declare_publisher(keys.sensors(robot_id), congestion_control=zenoh.CongestionControl.DROP,
                                            priority=zenoh.Priority.REAL_TIME, express=False)
    pub_truth = session.declare_publisher(keys.truth(robot_id), congestion_control=zenoh.CongestionControl.DROP,
                                          priority=zenoh.Priority.DATA_LOW)
    pub_status = session.declare_publisher(keys.sim_status(robot_id),
                                           congestion_control=zenoh.CongestionControl.DROP)
    # the callback only queues the bytes: decoding and judging happen in the loop
    commands = session.declare_subscriber(keys.actuators(robot_id), lambda s: queue.put(s.payload.to_bytes()))
    if logger is not None:
        logger.log_static()

    frames = unencodable = status_seq = 0
    reported_failures = 0
    was_stopped = True
    last = first
    cpu0 = time.process_time()

    def publish(frame: SensorFrame) -> None:
        nonlocal frames, unencodable
        try:
            pub_sensors.put(encode(frame))
            frames += 1
        except WireError as exc:  # a NaN reading (a fault injection, a blown-up model): not sent
            unencodable += 1
            if unencodable == 1:
                _say(f"sensor frame not sent: {exc}")

    def status(wall_s: float) -> SimStatus:
        return SimStatus(
            robot_id=robot_id, seq=status_seq, sim_time_s=sim.t, wall_time_s=wall_s,
            frames_published=frames, commands_valid=gate.valid, commands_refused=gate.refused,
            commands_dropped=queue.dropped, motors_stopped=gate.stopped(k), missed_deadlines=sched.missed,
            skipped_ticks=sched.skipped, tick_p50_s=ticks.quantile(0.5), tick_p99_s=ticks.quantile(0.99),
            tick_max_s=ticks.max_s, late_p99_s=late.quantile(0.99), cpu_s=time.process_time() - cpu0,
            last_refusal=gate.last_refusal[:MAX_STATUS_TEXT],
        )

    publish(first)
    on_ready()
    start = clock()
    sched = TickSchedule(dt, start)
    k = 0
    while not stop.is_set():
        if duration_s is not None and sim.t >= duration_s - 0.5 * dt:
            break
        while (wait := sched.wait_s(clock())) > 0.0 and not stop.wait(wait):
            pass  # a wait that returned a little early waits again
        if stop.is_set():
            break
        t0 = clock()
        late.add(max(0.0, sched.start_tick(t0).late_s))
        k += 1
        for payload in queue.drain():
            reason = gate.offer(payload, k)
            if reason is not None and (held := refusals.admit(sim.t)) is not None:
                more = f" ({held} more refused since the last line)" if held else ""
                _say(f"refused actuator command: {reason}{more}")
        stopped = gate.stopped(k)
        if stopped != was_stopped and gate.valid:
            _say(f"no valid actuator command for {COMMAND_TIMEOUT_S:g} s: tracks stopped, flippers held"
                 if stopped else "actuator commands resumed")
        was_stopped = stopped
        cmd = gate.command_for(k, sim.t, (last.flipper_front_rad, last.flipper_rear_rad))
        frame = sim.step(cmd)
        if frame is not None:
            publish(frame)
            last = frame
        if k % truth_every == 0:
            truth = sim.truth()
            pub_truth.put(encode_truth(truth))
            if logger is not None:
                logger.log_series(truth)
        if logger is not None and k % world_every == world_every // 4:
            logger.log_robot(sim.truth())
        if logger is not None and k % world_every == 3 * world_every // 4:
            logger.log_contacts(sim.truth())
        if k % failures_every == 0:
            found = sim.failures()
            for failure in found[reported_failures:]:
                _say(f"failure {failure.mode} at t = {failure.t_s:.2f} s: {failure.detail}")
                if logger is not None:
                    logger.log_failure(failure)
            reported_failures = len(found)
        if k % status_every == 0:
            pub_status.put(encode_status(status(clock() - start)))
            status_seq += 1
        ticks.add(clock() - t0)

    final = status(clock() - start)
    pub_status.put(encode_status(final))
    commands.undeclare()
    token.undeclare()
    return NodeReport(
        sim_time_s=sim.t, wall_time_s=final.wall_time_s, frames_published=frames, commands_valid=gate.valid,
        commands_refused=gate.refused, commands_dropped=queue.dropped, missed_deadlines=sched.missed,
        skipped_ticks=sched.skipped, tick_p50_s=final.tick_p50_s, tick_p99_s=final.tick_p99_s,
        tick_max_s=final.tick_max_s, late_p99_s=final.late_p99_s, cpu_s=final.cpu_s,
        rerun_calls=logger.calls if logger is not None else 0,
    )
