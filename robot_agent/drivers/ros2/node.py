"""The ROS 2 driver node (``stairpilot driver ros2``): a robot that speaks rmw_zenoh, with no ROS installed.

One zenoh session sees both sides. ROS side (rmw_zenoh's wire format,
:mod:`robot_agent.drivers.ros2.rmw`): a node with subscriptions to the robot's
``sensor_msgs/Imu`` and ``sensor_msgs/JointState`` and publishers of its
``cmd_vel`` (Twist or TwistStamped) and flipper command (Float64MultiArray or
JointTrajectory), every one announced by its liveliness token, every sample
put with rmw_zenoh's attachment. Stairpilot side (docs/hardware-contract.md):
a ``SensorFrame`` per IMU sample on ``hw/sensors``, ``ActuatorCommand`` in on
``hw/actuators``.

The loop is event driven, not periodic: zenoh's callbacks only queue the raw
bytes and wake one worker thread, which handles commands first (an abort's
stop goes out within a wake-up, no tick to wait for), then the sensor
messages in arrival order. The pure part is :class:`Bridge` (decode, merge,
gate; no zenoh, no clock): tests feed it bytes.

* **Sensors**: each Imu and JointState is decoded (CDR, rosbags) and merged by
  :class:`mapping.SensorMerger`: one frame per IMU sample with the newest
  joint state at or before its stamp; missing readings are NaN (sent with a
  plain msgpack encoder, as the contract says, so the agent holds
  ``sensor_nonfinite`` rather than trusting a made-up value) — except at the
  start: frames are held back until the first one with every joint reading
  (the first IMU samples often come before the first joint state, and a NaN
  then would latch a hold before anybody asked for anything; nothing sent
  is what the agent expects of a driver that is not ready). The frames'
  ``seq`` counts what was sent, from 0. A driver that still sends nothing
  after a second of IMU samples says which joint is missing. Undecodable
  messages are counted and logged (one line a second at most); gaps in the
  attachment's sequence numbers are counted as samples lost before the driver.
* **Commands**: every payload goes through the command gate
  (:mod:`robot_agent.drivers.gate`: range checks, the motor watchdog). Of the
  commands drained at one wake-up the newest valid one is sent as a Twist and
  a flipper command, at once.
* **When commands stop** (no valid command for the profile's ``supervisor.driver_command_timeout_s``, and
  before the first one): a zero Twist and the flippers held at the angles
  measured when the stop began, sent at the moment of the stop and then every
  ``STOP_REPEAT_S`` for ``STOP_BURST_S`` (a lost sample is made good; after
  that the robot's controllers hold the last targets and the driver stays
  quiet, so it does not fight another node driving the robot). A flipper
  target it has no measurement for (no joint state yet) is not sent. When
  the driver itself exits (SIGTERM), it sends one last stop the same way.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
import msgspec
import zenoh

from robot_agent.drivers.gate import REFUSAL_LOG_INTERVAL_S, CommandGate, CommandLimits, command_timeout_s
from robot_agent.drivers.pairing import AgentPairing
from robot_agent.drivers.ros2 import mapping as M
from robot_agent.drivers.ros2.rmw import RmwNode
from shared import keys
from shared.errors import UserError
from shared.logs import node_logger
from shared.messages import ActuatorCommand, SensorFrame
from shared.profiles import RobotProfile, Ros2Mapping
from shared.realtime import HandoverQueue, Histogram, NodeReport, RateLimiter
from shared.ros2 import types as T
from shared.ros2.cdr import CdrError, deserialize, serialize
from shared.ros2.rmw_zenoh import SENSOR_QOS, Attachment, AttachmentError
from shared.wire import WireError, encode
from shared.zenoh_config import open_local_session, open_session

LOG = node_logger("driver")

TICK_S = 0.001  # the gate's clock: whole milliseconds since start
POLL_S = 0.005  # the worker wakes at least this often (the watchdog's resolution)
STOP_REPEAT_S = 0.1  # while stopped, the stop is re-sent this often ...
STOP_BURST_S = 1.0  # ... for this long after the stop began, then the driver is quiet
# An IMU sample whose joint state has not arrived waits this long for it before it goes out with
# NaN readings: zenoh hands two keys' samples to more than one thread, so after a burst (a stalled
# robot catching up) the joint states may trail the IMU samples by a few of them.
MERGE_WAIT_S = 0.004
SENSOR_QUEUE_LENGTH = 256  # IMU + joint states waiting for the worker: 0.64 s at 2 × 200 Hz
IMU, JOINT_STATE = "imu", "joint_state"
_LENIENT = msgspec.msgpack.Encoder()  # a frame with a NaN reading: shared.wire refuses to encode it


# ---------------------------------------------------------------- the pure part


@dataclass
class BridgeCounts:
    """What the bridge saw (each a count)."""

    imu_received: int = 0
    imu_decode_errors: int = 0
    imu_lost: int = 0  # gaps in the publisher's attachment sequence numbers: lost before the driver
    joint_states_received: int = 0
    joint_state_decode_errors: int = 0
    attachment_errors: int = 0  # samples without rmw_zenoh's attachment (used all the same)
    frames: int = 0  # sensor frames made (to be sent)
    frames_nonfinite: int = 0  # of those, with a NaN reading (a joint state missing or too old)
    frames_held_back: int = 0  # IMU samples before the first frame with every joint reading: not sent


class SequenceWatch:
    """Gaps in the attachment sequence numbers of one topic, per publisher GID."""

    def __init__(self) -> None:
        self._last: dict[bytes, int] = {}
        self.lost = 0

    def see(self, attachment: Attachment) -> None:
        gid, seq = attachment.gid.value, attachment.sequence_number
        last = self._last.get(gid)
        if last is not None and seq > last + 1:
            self.lost += seq - last - 1
        self._last[gid] = seq  # a lower number: the publisher restarted; count from there


class Bridge:
    """The driver without zenoh and without a clock: ROS bytes in, frames out; commands in, ROS messages out."""

    def __init__(self, robot: RobotProfile, mapping: Ros2Mapping, timeout_ticks: int, robot_id: str) -> None:
        self.robot, self.mapping = robot, mapping
        self.merger = M.SensorMerger(mapping)
        # it obeys only the agent it is paired with (robot_agent/drivers/pairing.py, docs/security.md)
        self.gate = CommandGate(CommandLimits.of(robot), timeout_ticks, AgentPairing(robot_id))
        self.counts = BridgeCounts()
        self.last_error = ""
        self.last_frame: SensorFrame | None = None
        self.started = False  # a frame with every joint reading was made: from now on every sample is sent
        self._last_joint_names: list[str] | None = None
        self.newest_joint_state_ns: int | None = None
        self._max_age_ns = round(mapping.joint_state_max_age * 1e9)
        self._imu_seq = SequenceWatch()
        self._cmd_vel_type = M.cmd_vel_typename(mapping)

    # ------------------------------------------------------------ sensors

    def _attachment(self, raw: bytes | None, watch: SequenceWatch | None) -> None:
        if raw is None:
            self.counts.attachment_errors += 1
            return
        try:
            att = Attachment.decode(raw)
        except AttachmentError:
            self.counts.attachment_errors += 1
            return
        if watch is not None:
            watch.see(att)

    def on_imu(self, payload: bytes, attachment: bytes | None) -> SensorFrame | None:
        """The frame for one Imu sample; None if it does not decode or its stamp does not advance."""
        imu = self.decode_imu(payload, attachment)
        return None if imu is None else self.merge_imu(imu)

    def decode_imu(self, payload: bytes, attachment: bytes | None) -> Any | None:
        """The Imu message, or None (counted) if it does not decode."""
        c = self.counts
        c.imu_received += 1
        self._attachment(attachment, self._imu_seq)
        c.imu_lost = self._imu_seq.lost
        try:
            return deserialize(payload, T.IMU)
        except CdrError as exc:
            c.imu_decode_errors += 1
            self.last_error = str(exc)
            return None

    def joints_late(self, imu: Any) -> bool:
        """True if no joint state young enough for this IMU sample has arrived yet: the frame
        would carry NaN now, though the joint state may only be running late (zenoh delivers
        two keys' samples on more than one thread, so the order between them is not kept)."""
        newest = self.newest_joint_state_ns
        return newest is None or newest < T.stamp_to_ns(imu.header.stamp) - self._max_age_ns

    def merge_imu(self, imu: Any) -> SensorFrame | None:
        """The frame for a decoded Imu sample, with the newest joint state at or before its stamp."""
        c = self.counts
        frame = self.merger.on_imu(imu)
        if frame is None:
            return None
        if not self.started:
            if not _joints_finite(frame):
                c.frames_held_back += 1
                return None
            self.started = True
        frame = msgspec.structs.replace(frame, seq=c.frames)  # the frames sent, counted from 0
        c.frames += 1
        if not _finite(frame):
            c.frames_nonfinite += 1
        self.last_frame = frame
        return frame

    def on_joint_state(self, payload: bytes, attachment: bytes | None) -> None:
        c = self.counts
        c.joint_states_received += 1
        self._attachment(attachment, None)
        try:
            js = deserialize(payload, T.JOINT_STATE)
        except CdrError as exc:
            c.joint_state_decode_errors += 1
            self.last_error = str(exc)
            return
        self._last_joint_names = list(js.name)
        ns = T.stamp_to_ns(js.header.stamp)
        if self.newest_joint_state_ns is None or ns > self.newest_joint_state_ns:
            self.newest_joint_state_ns = ns
        self.merger.on_joint_state(js)

    def why_no_frame(self) -> str:
        """Why no frame was sent yet (for a line in the log)."""
        m = self.mapping
        if self._last_joint_names is None:
            return f"no JointState has arrived on {m.joint_states_topic}"
        missing = [j for j in M.joint_names(m) if j not in self._last_joint_names]
        if missing:
            return (f"the JointState on {m.joint_states_topic} has no joint {', '.join(missing)} "
                    f"(it has {', '.join(self._last_joint_names) or 'none'}); see the profile's [ros2] joint names")
        return (f"no JointState on {m.joint_states_topic} is at most {m.joint_state_max_age * 1e3:g} ms older "
                f"than the IMU samples (are both stamped on the same clock?)")

    # ------------------------------------------------------------ commands

    def on_command(self, payload: bytes, tick: int, attachment: bytes | None = None) -> str | None:
        """Judge one ActuatorCommand payload and its attachment (the agent's signature) with the
        gate; None if accepted, else the reason."""
        return self.gate.offer(payload, tick, attachment)

    def measured_flippers(self) -> tuple[float, float]:
        f = self.last_frame
        return (math.nan, math.nan) if f is None else (f.flipper_front_rad, f.flipper_rear_rad)

    def command_for(self, tick: int) -> ActuatorCommand:
        """What the motors get now: the newest valid command, or the stop (tracks 0, flippers held
        at the angles measured when it began; NaN targets, i.e. none sent, while no angle is measured)."""
        measured = self.measured_flippers()
        if self.gate.stopped(tick) and not all(math.isfinite(a) for a in measured):
            # nothing to hold them at yet: the gate fixes the held angles at its first stop command
            return ActuatorCommand(seq=0, stamp_s=0.0, track_left_mps=0.0, track_right_mps=0.0,
                                   flipper_front_rad=math.nan, flipper_rear_rad=math.nan)
        return self.gate.command_for(tick, 0.0, measured)

    def stop_command(self) -> ActuatorCommand:
        """Tracks 0, flippers at the angles measured last (NaN, i.e. not sent, if none): the driver's
        last word when it exits."""
        front, rear = self.measured_flippers()
        return ActuatorCommand(seq=0, stamp_s=0.0, track_left_mps=0.0, track_right_mps=0.0,
                               flipper_front_rad=front, flipper_rear_rad=rear)

    def messages_for(self, cmd: ActuatorCommand, stamp_ns: int) -> list[tuple[str, bytes]]:
        """``[("cmd_vel", cdr), ("flipper", cdr)]`` for one command; no flipper message when a
        target is not finite (a stop before any joint state was measured)."""
        out = M.command_messages(cmd, self.mapping, stamp_ns=stamp_ns)
        msgs = [("cmd_vel", serialize(out.cmd_vel, out.cmd_vel_type))]
        if math.isfinite(cmd.flipper_front_rad) and math.isfinite(cmd.flipper_rear_rad):
            msgs.append(("flipper", serialize(out.flipper, out.flipper_type)))
        return msgs


def _joints_finite(f: SensorFrame) -> bool:
    return all(math.isfinite(v) for v in (f.track_left_m, f.track_right_m, f.flipper_front_rad, f.flipper_rear_rad))


def _finite(f: SensorFrame) -> bool:
    return all(math.isfinite(v) for v in (*f.accel_mps2, *f.gyro_radps, f.track_left_m, f.track_right_m,
                                           f.flipper_front_rad, f.flipper_rear_rad))


def frame_payload(frame: SensorFrame) -> bytes:
    """The frame's msgpack: shared.wire's, or a plain msgpack encoding when a reading is NaN."""
    try:
        return encode(frame)
    except WireError:
        return _LENIENT.encode(frame)


class StopBurst:
    """When the stop is (re-)sent: at the first stopped tick, then every ``repeat_ticks`` while
    the stop lasts, for ``burst_ticks``."""

    def __init__(self, repeat_ticks: int, burst_ticks: int) -> None:
        self.repeat_ticks, self.burst_ticks = repeat_ticks, burst_ticks
        self._since: int | None = None
        self._last_sent: int | None = None

    def due(self, tick: int, stopped: bool) -> bool:
        if not stopped:
            self._since = self._last_sent = None
            return False
        if self._since is None:
            self._since = tick
        if tick - self._since > self.burst_ticks:
            return False
        if self._last_sent is None or tick - self._last_sent >= self.repeat_ticks:
            self._last_sent = tick
            return True
        return False


# ---------------------------------------------------------------- the node


def _ticks(seconds: float) -> int:
    return max(1, round(seconds / TICK_S))


def main(config: zenoh.Config | None, robot: RobotProfile, robot_id: str, *, domain_id: int | None = None,
         namespace: str | None = None, zenoh_port: int | None = None, stop: threading.Event | None = None) -> int:
    """Run the driver until ``stop`` is set. ``config``: a zenoh configuration (``--zenoh-config``),
    or None for this machine's loopback peers on ``zenoh_port``. ``domain_id`` and
    ``namespace`` override the profile's ``[ros2]`` values. Bad arguments raise UserError."""
    mapping = M.require_mapping(robot)
    try:
        robot_id = keys.check_robot_id(robot_id)
    except keys.BadRobotId as exc:
        raise UserError(str(exc)) from None
    stop = stop or threading.Event()
    session = open_session(config) if config is not None else open_local_session(zenoh_port)
    with session:
        report = run_driver(session, robot, mapping, robot_id, stop, domain_id=domain_id, namespace=namespace,
                            on_ready=LOG.info)
    LOG.info(report.line())
    return 0


def run_driver(session: zenoh.Session, robot: RobotProfile, mapping: Ros2Mapping, robot_id: str,
               stop: threading.Event, *, domain_id: int | None = None, namespace: str | None = None,
               on_ready: Callable[[str], None] = lambda _line: None, clock: Callable[[], float] = time.monotonic,
               clock_ns: Callable[[], int] = time.time_ns) -> NodeReport:
    """The driver on an open session until ``stop`` is set; returns its report."""
    m = mapping
    domain = m.domain_id if domain_id is None else domain_id
    ns = m.namespace if namespace is None else namespace
    bridge = Bridge(robot, m, _ticks(command_timeout_s(robot)), robot_id)
    M.warm_up(m)  # rosbags' codecs now, not at the first samples
    sensors: HandoverQueue = HandoverQueue(SENSOR_QUEUE_LENGTH)
    commands: HandoverQueue = HandoverQueue()
    wake = threading.Event()

    def sensor_callback(kind: str) -> Callable[[zenoh.Sample], None]:
        def on_sample(sample: zenoh.Sample) -> None:  # zenoh thread: copy, queue, wake
            att = sample.attachment
            sensors.put((kind, sample.payload.to_bytes(), None if att is None else att.to_bytes(), clock()))
            wake.set()
        return on_sample

    def on_command(sample: zenoh.Sample) -> None:  # zenoh thread
        att = sample.attachment
        commands.put((sample.payload.to_bytes(), None if att is None else att.to_bytes(), clock()))
        wake.set()

    tokens: HandoverQueue = HandoverQueue()  # agents' pairing tokens (key, alive), in zenoh's order

    def on_token(sample: zenoh.Sample) -> None:  # zenoh thread
        tokens.put((str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))
        wake.set()

    node = RmwNode(session, domain, m.node_name, ns, clock_ns=clock_ns)
    node.subscription(m.imu_topic, T.IMU, sensor_callback(IMU), SENSOR_QOS)
    node.subscription(m.joint_states_topic, T.JOINT_STATE, sensor_callback(JOINT_STATE), SENSOR_QOS)
    pubs = {
        "cmd_vel": node.publisher(m.cmd_vel_topic, M.cmd_vel_typename(m), priority=zenoh.Priority.REAL_TIME,
                                  express=True),
        "flipper": node.publisher(m.flipper_command_topic, M.flipper_command_typename(m),
                                  priority=zenoh.Priority.REAL_TIME, express=True),
    }
    # as the simulator's: DROP (the newest frame matters), REAL_TIME, batched (a burst after a stall fits)
    pub_frames = session.declare_publisher(keys.sensors(robot_id), congestion_control=zenoh.CongestionControl.DROP,
                                           priority=zenoh.Priority.REAL_TIME, express=False)
    sub_commands = session.declare_subscriber(keys.actuators(robot_id), on_command)
    sub_pairing = session.liveliness().declare_subscriber(keys.any_agent_pairing(robot_id), on_token, history=True)

    refusals, errors = RateLimiter(REFUSAL_LOG_INTERVAL_S), RateLimiter(REFUSAL_LOG_INTERVAL_S)
    burst = StopBurst(_ticks(STOP_REPEAT_S), _ticks(STOP_BURST_S))
    handling, waited = Histogram(), Histogram()
    sent = {"cmd_vel": 0, "flipper": 0, "stops": 0, "frames_published": 0}
    wakeups = late = 0
    period = 1.0 / robot.imu.rate
    was_stopped = True
    said_no_frame = False
    pending: deque[list] = deque()  # [Imu, arrival time, deferred]: decoded samples not merged yet
    deferred_until: float | None = None  # when the oldest of them stops waiting for its joint state
    waited_for_joints = 0

    def publish(cmd: ActuatorCommand) -> None:
        for which, cdr in bridge.messages_for(cmd, clock_ns()):
            pubs[which].put(cdr)
            sent[which] += 1

    def say_error(text: str, now: float) -> None:
        if (held := errors.admit(now)) is not None:
            LOG.warning("%s%s", text, f" ({held} more since the last line)" if held else "")

    on_ready(f"ready: ROS 2 driver for robot {robot.name} as {robot_id!r}: node {_fqn(ns, m.node_name)} in domain "
             f"{domain} (zenoh session {node.zid}); {m.imu_topic} and {m.joint_states_topic} -> "
             f"{keys.sensors(robot_id)}; {keys.actuators(robot_id)} -> {m.cmd_vel_topic} "
             f"({M.cmd_vel_typename(m)}) and {m.flipper_command_topic} ({M.flipper_command_typename(m)})")
    cpu0 = time.process_time()
    start = clock()
    try:
        while not stop.is_set():
            wake.wait(POLL_S if deferred_until is None else max(0.0, min(POLL_S, deferred_until - clock())))
            wake.clear()
            deferred_until = None
            now = clock()
            tick = int((now - start) / TICK_S)
            cmd_items, sensor_items = commands.drain(), sensors.drain()
            if cmd_items or sensor_items:
                wakeups += 1
                oldest = min(t for *_rest, t in (*cmd_items, *sensor_items))
                waited.add(max(0.0, now - oldest))
                late += now - oldest >= period
            accepted = False
            changes = tokens.drain()  # tokens that came, then the commands, then tokens that went
            for key_expr, alive in changes:
                if alive and (note := bridge.gate.token(key_expr, alive)):
                    LOG.info(note)
            for payload, attachment, _t in cmd_items:
                reason = bridge.on_command(payload, tick, attachment)
                accepted = accepted or reason is None
                if reason is not None and (held := refusals.admit(now)) is not None:
                    more = f" ({held} more refused since the last line)" if held else ""
                    LOG.warning("refused actuator command: %s%s", reason, more)
            for key_expr, alive in changes:
                if not alive and (note := bridge.gate.token(key_expr, alive)):
                    LOG.info(note)
            stopped = bridge.gate.stopped(tick)
            if stopped != was_stopped and bridge.gate.valid:
                LOG.info(f"no valid actuator command for {command_timeout_s(robot):g} s: zero Twist sent, flippers held"
                         if stopped else "actuator commands resumed")
            was_stopped = stopped
            if accepted and not stopped:  # the newest valid command, once
                publish(bridge.command_for(tick))
            # joint states first: within one wake-up their order against the IMU samples means nothing
            for kind, payload, att, _t in sensor_items:
                if kind == JOINT_STATE:
                    errs = bridge.counts.joint_state_decode_errors
                    bridge.on_joint_state(payload, att)
                    if bridge.counts.joint_state_decode_errors > errs:
                        say_error(f"undecodable JointState on {m.joint_states_topic}: {bridge.last_error}", now)
            for kind, payload, att, t_arrived in sensor_items:
                if kind == IMU:
                    if (imu := bridge.decode_imu(payload, att)) is not None:
                        pending.append([imu, t_arrived, False])
                    else:
                        say_error(f"undecodable Imu on {m.imu_topic}: {bridge.last_error}", now)
            # in arrival order; one whose joint state has not come yet waits for it, at most MERGE_WAIT_S
            while pending:
                imu, t_arrived, deferred = pending[0]
                if bridge.joints_late(imu) and now - t_arrived < MERGE_WAIT_S:
                    pending[0][2] = True
                    deferred_until = t_arrived + MERGE_WAIT_S
                    break
                pending.popleft()
                waited_for_joints += deferred
                if (frame := bridge.merge_imu(imu)) is not None:
                    pub_frames.put(frame_payload(frame))
                    sent["frames_published"] += 1
            if not (bridge.started or said_no_frame) and bridge.counts.imu_received >= robot.imu.rate:
                said_no_frame = True  # a second of IMU samples and no frame: say why, once
                LOG.warning("no sensor frame sent yet after %d IMU samples: %s", bridge.counts.imu_received,
                            bridge.why_no_frame())
            if burst.due(tick, stopped):
                publish(bridge.command_for(tick))
                sent["stops"] += 1
            if cmd_items or sensor_items:
                handling.add(clock() - now)
    finally:
        sub_commands.undeclare()
        sub_pairing.undeclare()
        try:  # leaving: the robot stops, whatever came last (its own command timeout would, later)
            publish(bridge.stop_command())
            sent["stops"] += 1
        except zenoh.ZError:
            pass  # the session is gone already
        node.close()
        pub_frames.undeclare()
    wall = clock() - start
    c = bridge.counts
    counts: dict[str, int | float] = {
        "imu_received": c.imu_received, "imu_lost": c.imu_lost, "imu_decode_errors": c.imu_decode_errors,
        "imu_stamps_not_advancing": bridge.merger.dropped_imu, "joint_states_received": c.joint_states_received,
        "joint_state_decode_errors": c.joint_state_decode_errors,
        "joint_states_out_of_order": bridge.merger.dropped_joint_states, "attachment_errors": c.attachment_errors,
        "sensor_messages_overflowed": sensors.dropped, "frames_published": sent["frames_published"],
        "frames_nonfinite": c.frames_nonfinite, "frames_held_back": c.frames_held_back,
        "frames_waited_for_joints": waited_for_joints, "commands_valid": bridge.gate.valid,
        "commands_refused": bridge.gate.refused, "commands_overflowed": commands.dropped,
        "cmd_vel_published": sent["cmd_vel"], "flipper_commands_published": sent["flipper"],
        "stops_published": sent["stops"], "hand_over_p50_s": waited.quantile(0.5),
    }
    return NodeReport(node="driver ros2", wall_time_s=wall, ticks=wakeups, missed_deadlines=late, skipped_ticks=0,
                      tick_p50_s=handling.quantile(0.5), tick_p99_s=handling.quantile(0.99),
                      tick_max_s=handling.max_s, late_p99_s=waited.quantile(0.99),
                      cpu_s=time.process_time() - cpu0, counts=counts)


def _fqn(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


__all__ = ["Bridge", "BridgeCounts", "SequenceWatch", "StopBurst", "frame_payload", "main", "run_driver"]
