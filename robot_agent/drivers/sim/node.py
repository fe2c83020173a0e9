"""The simulated robot as a zenoh driver node, in real time (``stairpilot sim``).

One loop on the monotonic clock at the IMU rate. Each tick: take the agents'
pairing tokens that came or went (robot_agent.drivers.pairing: the driver obeys
only the first agent to appear, and stops when its token goes), judge the
actuator payloads that arrived with their attachments (the zenoh callbacks only
queue bytes), pick the command (the newest valid one from the paired agent, or
stop after the profile's ``supervisor.driver_command_timeout_s`` without one), step the
simulator one IMU period, publish the sensor frame; at lower rates publish the
ground truth and a status, and log the world to rerun. Ticks are scheduled by
absolute deadlines (``start + k·dt``), so the rate never drifts; a late tick
runs at once and is counted (docs/simulator.md, "Driver node").

A stop acts when it arrives, as a motor driver's would: the callback also wakes
the loop, which judges what came at once; when the newest valid command stops
the tracks that the command in force drives, the simulator takes it from the
next physics step (``Simulator.command_now``), not at the next sensor period.

QoS: sensor frames ``DROP``, ``REAL_TIME`` — a control loop wants the newest
frame now, never a queue of old ones, and a slow subscriber must not stall the
simulator — but **not express**: express sends every frame as its own batch,
REAL_TIME's queue holds two, and zenoh drops after a 1 ms wait, so the
catch-up burst after a stall lost frames (40 in a loaded minute; a 25-frame
burst test: 14 lost express, 0 batched, for ~0.1 ms more latency). Truth
``DROP``, ``DATA_LOW`` (for tests and viewers); status ``DROP``, ``DATA``.
"""

from __future__ import annotations

import math
import threading
import time
import uuid
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

import zenoh

from shared.rerun_target import RERUN_OFF, RerunTarget
from robot_agent.drivers.sim import Simulator
from robot_agent.drivers.sim.messages import MAX_STATUS_TEXT, SimStatus, encode_status, encode_truth
from robot_agent.drivers.gate import (
    MAX_CATCH_UP_S,
    REFUSAL_LOG_INTERVAL_S,
    CommandGate,
    CommandLimits,
    command_timeout_s,
)
from robot_agent.drivers.pairing import AgentPairing
from shared import keys
from shared.errors import UserError
from shared.logs import node_logger
from shared.messages import MAX_FAILURE_DETAIL, ActuatorCommand, GroundTruthFailure, SensorFrame
from shared.profiles import RobotProfile, StairProfile
from shared.realtime import DeadlineSchedule, HandoverQueue, Histogram, NodeReport, RateLimiter
from shared.wire import WireError, encode, encode_trusted
from shared.zenoh_config import open_local_session, open_session

TRUTH_RATE_HZ = 50.0  # truth on zenoh and the rerun time series
RERUN_WORLD_RATE_HZ = 25.0  # robot outline and contacts in rerun (the costliest log calls)
STATUS_PERIOD_S = 0.5
FAILURE_CHECK_PERIOD_S = 0.1
LOG = node_logger("sim")

if TYPE_CHECKING:
    from robot_agent.drivers.sim.rerun_log import TruthLogger


def _every(period_s: float, dt: float) -> int:
    return max(1, round(period_s / dt))


def _say(line: str) -> None:
    LOG.info(line)


class WakingQueue(HandoverQueue):
    """The hardware's hand-over queue of actuator payloads: a put also wakes the loop
    (``arrived``), so a stop is judged when it comes, not at the next sensor period."""

    def __init__(self, arrived: threading.Event) -> None:
        super().__init__()
        self._arrived = arrived

    def put(self, payload: object) -> None:
        super().put(payload)
        self._arrived.set()


class Hardware(Protocol):
    """The robot side of the node's wire: how frames go out and commands come in. The
    loop stays the same whatever it is (the contract's msgpack keys, or ROS 2 topics)."""

    def publish(self, frame: SensorFrame) -> None: ...  # WireError: the frame was not sent
    def offer(self, gate: CommandGate, item: object, tick: int) -> str | None: ...  # the gate's verdict
    def token_changes(self) -> list[tuple[str, bool]]: ...  # agents' pairing tokens that came or went
    def close(self) -> None: ...


class ContractHardware:
    """The hardware contract (docs/hardware-contract.md): SensorFrame out on ``hw/sensors``,
    ActuatorCommand in on ``hw/actuators``, both msgpack (shared.wire)."""

    def __init__(self, session: zenoh.Session, robot_id: str, robot: RobotProfile, queue: HandoverQueue) -> None:
        self._pub = session.declare_publisher(keys.sensors(robot_id), congestion_control=zenoh.CongestionControl.DROP,
                                              priority=zenoh.Priority.REAL_TIME, express=False)
        # the callbacks only queue the bytes: decoding, verifying and judging happen in the loop
        self._sub = session.declare_subscriber(keys.actuators(robot_id), lambda s: queue.put(
            (s.payload.to_bytes(), s.attachment.to_bytes() if s.attachment is not None else None)))
        self._tokens = HandoverQueue()  # (key, alive) of agents' pairing tokens, in the order zenoh gave them
        self._pairing = session.liveliness().declare_subscriber(
            keys.any_agent_pairing(robot_id),
            lambda s: self._tokens.put((str(s.key_expr), s.kind == zenoh.SampleKind.PUT)), history=True)

    @staticmethod
    def where(robot: RobotProfile, robot_id: str) -> str:
        return keys.sensors(robot_id)

    def publish(self, frame: SensorFrame) -> None:
        a, g = frame.accel_mps2, frame.gyro_radps
        if not math.isfinite(frame.stamp_s + a[0] + a[1] + a[2] + g[0] + g[1] + g[2] + frame.track_left_m
                             + frame.track_right_m + frame.flipper_front_rad + frame.flipper_rear_rad):
            raise WireError("a reading is not finite", "nonfinite")
        self._pub.put(encode_trusted(frame))  # the simulator's own frame, judged finite just above

    def offer(self, gate: CommandGate, item: object, tick: int) -> str | None:
        payload, attachment = item  # type: ignore[misc]
        return gate.offer(payload, tick, attachment)

    def token_changes(self) -> list[tuple[str, bool]]:
        return self._tokens.drain()

    def close(self) -> None:
        self._sub.undeclare()
        self._pairing.undeclare()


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
    hardware: type = ContractHardware,
) -> int:
    """Run the driver node until ``stop`` is set or ``duration_s`` of simulation time (s) passed.

    ``config``: the zenoh configuration (e.g. a ``--zenoh-config`` file); None joins
    this machine's loopback peers through the rendezvous ``zenoh_port``
    (:func:`shared.zenoh_config.open_local_session`). ``heading_error_rad``: ϕ at
    t = 0 (rad). ``hardware``: the wire to the agent's side, a class like
    :class:`ContractHardware` (the default). Bad arguments raise UserError. Returns the exit status (0).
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
        from robot_agent.drivers.sim.rerun_log import TruthLogger, close_recording, open_sim_recording

        rec = open_sim_recording(rerun, recording_id, robot_id, stairs, warn=LOG.warning)
    try:
        session = open_session(config) if config is not None else open_local_session(zenoh_port)
        with session:
            logger = TruthLogger(rec.rec, robot, stairs, robot_id) if rec is not None else None
            where = f"; rerun recording {recording_id} {rec.describe()}" if rec is not None else ""
            ready = (f"ready: robot {robot.name} as {robot_id!r} on stairs {stairs.name} ({placement}), "
                     f"seed {seed}, noise {noise}; sensors on {hardware.where(robot, robot_id)} at "
                     f"{robot.imu.rate:g} Hz{where}")
            report = run_node(session, sim, robot_id, first, stop, logger=logger, duration_s=duration_s,
                              on_ready=lambda: _say(ready), hardware=hardware)
    finally:
        if rec is not None:
            close_recording(rec)
    LOG.info(report.line())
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
    hardware: type = ContractHardware,
) -> NodeReport:
    """The real-time loop on an open session, after ``sim.reset`` returned ``first``."""
    robot, dt = sim.robot, sim.dt
    arrived = threading.Event()  # a command came: the loop wakes and judges it at once
    queue = WakingQueue(arrived)
    timeout_s = command_timeout_s(robot)
    gate = CommandGate(CommandLimits.of(robot), _every(timeout_s, dt), AgentPairing(robot_id))
    refusals = RateLimiter(REFUSAL_LOG_INTERVAL_S)
    ticks, late = Histogram(), Histogram()
    truth_every, world_every = _every(1.0 / TRUTH_RATE_HZ, dt), _every(1.0 / RERUN_WORLD_RATE_HZ, dt)
    status_every, failures_every = _every(STATUS_PERIOD_S, dt), _every(FAILURE_CHECK_PERIOD_S, dt)
    # rerun's calls are spread out: series on ticks 0 mod 4, the outline on 2 mod 8, the contacts
    # on 6 mod 8 (at 200 Hz), so no tick carries more than one group (≈ 0.3 ms each)

    token = session.liveliness().declare_token(keys.sim_alive(robot_id))  # held until the session closes
    pub_truth = session.declare_publisher(keys.truth(robot_id), congestion_control=zenoh.CongestionControl.DROP,
                                          priority=zenoh.Priority.DATA_LOW)
    pub_status = session.declare_publisher(keys.sim_status(robot_id),
                                           congestion_control=zenoh.CongestionControl.DROP)
    # failures are rare and must all arrive (missions and monitors count them): reliable, blocking
    pub_failures = session.declare_publisher(keys.sim_failures(robot_id),
                                             congestion_control=zenoh.CongestionControl.BLOCK,
                                             reliability=zenoh.Reliability.RELIABLE)
    hw: Hardware = hardware(session, robot_id, robot, queue)
    if logger is not None:
        logger.log_static()

    frames = unencodable = status_seq = stops_on_arrival = 0
    in_force: ActuatorCommand | None = None  # what the last sim.step was given
    reported_failures = 0
    was_stopped = True
    last = first
    cpu0 = time.process_time()

    def publish(frame: SensorFrame) -> None:
        nonlocal frames, unencodable
        try:
            hw.publish(frame)
            frames += 1
        except WireError as exc:  # a NaN reading (a fault injection, a blown-up model): not sent
            unencodable += 1
            if unencodable == 1:
                _say(f"sensor frame not sent: {exc}")

    def take_arrivals(tick: int) -> None:
        """Pairing tokens that came first, then the commands, then tokens that went: an agent's
        last command (its stop on shutdown) arrives about when its token goes, and counts."""
        changes = hw.token_changes()
        for key_expr, alive in changes:
            if alive and (note := gate.token(key_expr, alive)):
                _say(note)
        for item in queue.drain():
            reason = hw.offer(gate, item, tick)
            if reason is not None and (held := refusals.admit(sim.t)) is not None:
                more = f" ({held} more refused since the last line)" if held else ""
                _say(f"refused actuator command: {reason}{more}")
        for key_expr, alive in changes:
            if not alive and (note := gate.token(key_expr, alive)):
                _say(note)

    def stop_on_arrival(now: float) -> None:
        """Judge what came during the period; a stop of moving tracks acts from the next physics step."""
        nonlocal stops_on_arrival
        take_arrivals(k + 1)  # for the tick that ends this period
        if gate.stopped(k + 1) or in_force is None:
            return
        newest = gate.command_for(k + 1, sim.t, (last.flipper_front_rad, last.flipper_rear_rad))
        moving = in_force.track_left_mps != 0.0 or in_force.track_right_mps != 0.0
        if moving and newest.track_left_mps == 0.0 and newest.track_right_mps == 0.0:
            period_start = sched.deadline_s - dt  # the wall time the sim's current period began
            sim.command_now(newest, min(max(0.0, now - period_start), dt * (1.0 - 1e-9)))
            stops_on_arrival += 1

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
    sched = DeadlineSchedule(dt, start, max_catch_up_s=MAX_CATCH_UP_S)  # every sample is due
    k = 0
    while not stop.is_set():
        if duration_s is not None and sim.t >= duration_s - 0.5 * dt:
            break
        while (wait := sched.wait_s(clock())) > 0.0 and not stop.is_set():
            if arrived.wait(wait):  # a command came during the period
                arrived.clear()
                stop_on_arrival(clock())
        if stop.is_set():
            break
        t0 = clock()
        late.add(max(0.0, sched.start_tick(t0).late_s))
        k += 1
        arrived.clear()
        take_arrivals(k)
        stopped = gate.stopped(k)
        if stopped != was_stopped and gate.valid:
            _say(f"tracks stopped, flippers held: no valid actuator command for {timeout_s:g} s, "
                 "or the paired agent went" if stopped else "actuator commands resumed")
        was_stopped = stopped
        cmd = in_force = gate.command_for(k, sim.t, (last.flipper_front_rad, last.flipper_rear_rad))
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
                LOG.warning("failure %s at t = %.2f s: %s", failure.mode, failure.t_s, failure.detail)
                pub_failures.put(encode(GroundTruthFailure(
                    robot_id=robot_id, seq=reported_failures, mode=str(failure.mode), t_s=failure.t_s,
                    detail=failure.detail[:MAX_FAILURE_DETAIL])))
                reported_failures += 1
                if logger is not None:
                    logger.log_failure(failure)
        if k % status_every == 0:
            pub_status.put(encode_status(status(clock() - start)))
            status_seq += 1
        ticks.add(clock() - t0)

    final = status(clock() - start)
    pub_status.put(encode_status(final))
    hw.close()
    token.undeclare()
    counts = {"frames_published": frames, "commands_valid": gate.valid, "commands_refused": gate.refused,
              "commands_not_from_the_paired_agent": gate.unpaired, "commands_unsigned": gate.pairing.unsigned,
              "commands_not_newer": gate.pairing.stale, "pairings_lost": gate.pairing.lost,
              "commands_dropped": queue.dropped, "stops_on_arrival": stops_on_arrival, "failures": reported_failures,
              "rerun_log_calls": logger.calls if logger is not None else 0}
    return NodeReport(
        node="sim", wall_time_s=final.wall_time_s, ticks=k, missed_deadlines=sched.missed,
        skipped_ticks=sched.skipped, tick_p50_s=final.tick_p50_s, tick_p99_s=final.tick_p99_s,
        tick_max_s=final.tick_max_s, late_p99_s=final.late_p99_s, cpu_s=final.cpu_s, counts=counts,
        where=f"at t = {sim.t:.2f} s")
