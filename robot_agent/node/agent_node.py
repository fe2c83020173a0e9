"""The robot agent as a zenoh node (``stairpilot agent``): the pure core behind a thin edge.

One control loop on the monotonic clock at ``supervisor.control_rate`` with
absolute deadlines (``start + k·period``, :class:`shared.realtime.DeadlineSchedule`). Each tick
drains what the zenoh callbacks queued (they only enqueue raw payloads and
query objects), decodes it (:mod:`robot_agent.node.inbox`), folds every sensor
frame that arrived into the estimator and runs :meth:`AgentCore.step` once,
then publishes the actuator command, the tick's events (every one) and, every
``telemetry_every`` ticks, the telemetry; it replies each command query with
the core's Ack for it, so a reply comes within one tick.

An abort does not wait for the next tick: its query wakes the loop, which steps
the core at once with the commands queued so far (the abort wins over the rest
of its tick, so the extra step never adds motion) and nothing else — frames,
heartbeats and setpoints wait for the next tick —, puts the hold command first,
then the replies and events.

Nor does anything wait for a set_stairs: its plans are computed in a worker
process (robot_agent.node.planner) and the command reaches the core, with them,
once they are ready; commands that came after it wait with it (their order is
kept), an abort does not.

Time: the core's ``t`` is ``time.monotonic()`` of this process (on Linux the
system-wide monotonic clock, the same one the client library stamps heartbeats
with), so telemetry ``stamp_s`` compares with a local client's clock. The rerun
timeline ``robot_time`` is this clock too (shared.rerun_log: the simulator and
the monitor log on the same base). See docs/agent.md for the QoS choices and the figures.
"""

from __future__ import annotations

import math
import threading
import time
import uuid
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import zenoh

from robot_agent.node.inbox import (
    IdentityRefused,
    InputCounts,
    command_name_of,
    newest_manual,
    read_command,
    read_heartbeat,
    read_manual,
    read_sensor_frame,
    refusal,
    split_frames,
)
from robot_agent.node.replay import ReplayGuard, Stream
from robot_agent.node.sensor_guard import SensorStreamGuard
from robot_agent.node.watchdog import LoopWatchdog, WatchdogThread
from robot_agent.core.agent_core import AgentCore, OperatorInputs
from robot_agent.node.planner import StairsPlanner
from robot_agent.node.state import StateServer
from robot_agent.estimation.estimator import frame_is_finite
from shared.rerun_target import RerunTarget
from robot_agent.core.supervisor import LOOP_OVERRUN_TICKS
from shared import keys
from shared import messages as m
from shared.errors import UserError
from shared.logs import node_logger
from shared.messages import AT_REST_PHASES, RefusalCode
from shared.profiles import RobotProfile
from shared.realtime import DeadlineSchedule, HandoverQueue, Histogram, NodeReport, RateLimiter
from shared.security.hwlink import ActuatorSigner
from shared.wire import WireError, encode, encode_trusted
from msgspec.structs import replace as _with
from shared.zenoh_config import open_local_session, open_session

if TYPE_CHECKING:
    from robot_agent.node.rerun_log import AgentLogger

TELEMETRY_RATE_HZ = 50.0
SENSOR_QUEUE_LENGTH = 64  # 0.32 s of frames at 200 Hz: beyond that the oldest go (counted)
OPERATOR_QUEUE_LENGTH = 256  # heartbeats / setpoints between two ticks; a flood drops the oldest
QUERY_QUEUE_LENGTH = 256  # command queries waiting for a tick; beyond it the oldest goes unanswered
SILENCE_PERIODS = 3  # frames resuming after this many periods of silence re-align the ticks
ALIGN_OFFSET = 0.5  # ticks this many periods after the frames' arrival
INFO_PERIOD_S = 5.0  # at most one "inputs dropped" info event per this long, only when counts changed
INSECURE_NOTE_PERIOD_S = 10.0  # an --insecure agent says so this often (a console that joins later sees it)
LOG_INTERVAL_S = 1.0  # at most one line of each kind on stderr per second
CONGESTION = {"drop": zenoh.CongestionControl.DROP, "block": zenoh.CongestionControl.BLOCK}
SHUTDOWN_TEXT = "agent stopping: tracks stopped, flippers held; the robot is unattended"


LOG = node_logger("agent")


def _say(line: str) -> None:
    LOG.info(line)


class AgentNode:
    """One robot's agent on an open session. ``open()`` declares, ``run(stop)`` loops, ``close()``."""

    def __init__(self, session: zenoh.Session, robot: RobotProfile, robot_id: str, *,
                 shock_mitigation: bool = True, clock: Callable[[], float] = time.monotonic,
                 telemetry_rate_hz: float = TELEMETRY_RATE_HZ, actuator_congestion: str = "drop",
                 logger: AgentLogger | None = None, say: Callable[[str], None] = _say,
                 security_note: str | None = None) -> None:
        if actuator_congestion not in CONGESTION:
            raise UserError(f"actuator congestion {actuator_congestion!r} is not allowed; use drop or block")
        self.session, self.robot, self.robot_id = session, robot, keys.check_robot_id(robot_id)
        self.core = AgentCore(robot, robot_id=robot_id, shock_mitigation=shock_mitigation)
        self.clock, self.logger, self.say = clock, logger, say
        self.period_s = 1.0 / robot.supervisor.control_rate
        self.stall_hold_s = robot.supervisor.heartbeat_timeout
        self.telemetry_every = max(1, round(robot.supervisor.control_rate / telemetry_rate_hz))
        self._actuator_congestion = CONGESTION[actuator_congestion]
        self.counts = InputCounts()
        # the drivers obey only commands signed with this run's key (shared.security.hwlink)
        self.signer = ActuatorSigner(self.robot_id)
        self.replays = ReplayGuard()  # operator inputs a client session already sent are refused
        self.sensor_guard = SensorStreamGuard(robot.imu.rate)  # frames that go back or run ahead are refused
        self._log_untrusted = RateLimiter(LOG_INTERVAL_S)
        self._sensors, self._beats, self._manual = (HandoverQueue(SENSOR_QUEUE_LENGTH),
                                                    HandoverQueue(OPERATOR_QUEUE_LENGTH),
                                                    HandoverQueue(OPERATOR_QUEUE_LENGTH))
        self._queries = HandoverQueue(QUERY_QUEUE_LENGTH)  # the oldest dropped query is finalised: NO_REPLY
        self._pending: list[tuple[Any, m.Command]] = []  # decoded, waiting for the core
        self._held: list[tuple[Any, m.Command]] = []  # behind a set_stairs being planned, in order
        self.planner = StairsPlanner(robot, clock=clock, say=say)
        self._urgent = threading.Event()  # an abort query arrived
        self._frame_came = threading.Event()  # a sensor frame arrived since the last tick
        self._declared: list[Any] = []
        self.ticks, self.late = Histogram(), Histogram()
        self.tick_count = self.urgent_steps = self.actuator_unsent = 0
        self.schedule: DeadlineSchedule | None = None
        self._cpu0 = time.process_time()
        self._wall0 = clock()
        self._last_arrival_s: float | None = None
        self._align_to_s: float | None = None
        self.frame_age = Histogram()  # newest frame's age when its tick took it
        self._info_next_s = 0.0
        self._last_seq = 0
        self._info_reported = 0
        self._log_late = RateLimiter(LOG_INTERVAL_S)
        self.state_server: StateServer | None = None  # stairpilot/<id>/state, for late joiners (node/state.py)
        self.security_note = security_note  # e.g. "insecure zenoh config allowed by --insecure: ..."
        self._security_next_s = -float("inf")
        # the watchdog (robot_agent.node.watchdog): its own thread sends the safe command when the
        # loop stops ticking; what it saw latches a hold at the loop's next tick
        self.watchdog = LoopWatchdog(latch_after_s=robot.supervisor.sensor_grace)
        self._watchdog_why = ""  # set by the watchdog's thread, taken by the next step
        self.watchdog_sent = 0  # safe commands the watchdog sent
        self._steps = 0  # every step, urgent ones included: what the watchdog counts
        self._put_lock = threading.Lock()  # the loop and the watchdog both publish commands
        self._stall_request_s = 0.0  # a fault injection: the loop stalls this long at its next turn

    # ------------------------------------------------------------ zenoh edge

    def open(self) -> AgentNode:
        s, rid = self.session, self.robot_id
        self._pub_actuators = s.declare_publisher(
            keys.actuators(rid), congestion_control=self._actuator_congestion,
            priority=zenoh.Priority.REAL_TIME, express=True)
        self._pub_telemetry = s.declare_publisher(
            keys.telemetry(rid), congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.DATA_HIGH)
        self._pub_events = s.declare_publisher(
            keys.events(rid), congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.INTERACTIVE_LOW, reliability=zenoh.Reliability.RELIABLE)
        self._declared = [
            self._pub_actuators, self._pub_telemetry, self._pub_events,
            s.declare_subscriber(keys.sensors(rid), self._on_frame),
            # operator-bound keys: the operator is the name in the key (robot_agent.node.inbox)
            s.declare_subscriber(keys.any_operator_heartbeat(rid),
                                 lambda smp: self._beats.put((str(smp.key_expr), smp.payload.to_bytes()))),
            s.declare_subscriber(keys.any_operator_manual(rid),
                                 lambda smp: self._manual.put((str(smp.key_expr), smp.payload.to_bytes()))),
            s.declare_queryable(keys.any_operator_command(rid), self._on_query, complete=True),
        ]
        self.state_server = self._open_state_server()
        # the driver pairs with this token's key and obeys only what it signs (robot-local: under hw/)
        self._pairing_token = s.liveliness().declare_token(self.signer.token_key)
        self.planner.start()
        # declared last: a client that sees the token finds every key served
        self._token = s.liveliness().declare_token(keys.alive(rid))
        return self

    def _open_state_server(self) -> StateServer:
        """The ``state`` queryable: the newest tick's state for whoever joins late (its own thread)."""
        server = StateServer(self.session, self.robot_id)
        server.offer(self.core.t_s, self.core.state)  # answers before the first tick too
        return server.open()

    def _on_frame(self, sample: zenoh.Sample) -> None:  # zenoh thread: stamp the arrival, enqueue
        self._sensors.put((self.clock(), sample.payload.to_bytes()))
        self._frame_came.set()

    def _on_query(self, query: zenoh.Query) -> None:  # zenoh thread: enqueue only (kept until replied)
        self._queries.put(query)
        if command_name_of(str(query.key_expr)) == "abort":
            self._urgent.set()

    def close(self) -> None:
        """Tell the driver to stop, answer what is still queued, undeclare (idempotent)."""
        if not self._declared:
            return
        self._send_stop()
        for query in self._queries.drain():
            self._reply_err(query, b"the agent is stopping")
        for query, _cmd in self._pending + self._held:
            self._reply_err(query, b"the agent is stopping")
        self._pending, self._held = [], []
        self.planner.close()
        declared, self._declared = self._declared, []
        for entity in [self._token, *declared, self._pairing_token]:
            try:
                entity.undeclare()
            except zenoh.ZError:
                pass
        if self.state_server is not None:
            self.state_server.close()

    def _send_stop(self) -> None:
        """One last command: tracks 0, flippers at the last targets (the driver would stop
        on its own after its command timeout; this stops it now)."""
        refs = self.core.refs
        if refs is None:
            return
        stop = m.ActuatorCommand(seq=self._last_seq + 1, stamp_s=self.clock(), track_left_mps=0.0,
                                 track_right_mps=0.0, flipper_front_rad=refs.front, flipper_rear_rad=refs.rear)
        self._put_actuator(stop)
        self.core.info(SHUTDOWN_TEXT)  # the core's event seq: clients see no gap
        for ev in self.core.events[-1:]:
            self._put_event(ev)

    # ------------------------------------------------------------ one step

    def _take_inputs(self) -> tuple[list[m.SensorFrame], tuple[m.Heartbeat, ...], list[m.ManualSetpoint]]:
        c = self.counts
        frames: list[m.SensorFrame] = []
        for arrived_s, payload in self._sensors.drain():
            try:
                frame = read_sensor_frame(payload)
            except WireError:
                c.sensor_dropped += 1
                continue
            verdict = self.sensor_guard.admit(frame, arrived_s)
            if not verdict.trusted:  # never reaches the estimator; the supervisor holds
                c.sensor_untrusted += 1
                if (held := self._log_untrusted.admit(arrived_s)) is not None:
                    more = f" ({held} more since the last line)" if held else ""
                    self.say(f"sensor frame refused as not the driver's stream: {verdict.why}{more}")
                continue
            if verdict.new_stream:  # a restarted driver: its stamps start again below the old ones
                self.core.estimator.reset()
                self.say("sensor frames resumed as a new stream (no trusted frame for "
                         f"{self.sensor_guard.reanchor_s:g} s): the estimator starts afresh")
            frames.append(frame)
            if self._last_arrival_s is None or arrived_s - self._last_arrival_s > SILENCE_PERIODS * self.period_s:
                self._align_to_s = arrived_s  # the first frame after a silence sets the tick phase
            self._last_arrival_s = arrived_s
        beats: list[m.Heartbeat] = []
        for key_expr, payload in self._beats.drain():
            try:
                hb = read_heartbeat(key_expr, payload)
            except WireError:
                c.heartbeats_dropped += 1
                continue
            except IdentityRefused:
                c.heartbeats_refused += 1
                continue
            if self.replays.admit_beat(hb) is None:  # one that does not advance refreshes nothing
                beats.append(hb)
        setpoints: list[m.ManualSetpoint] = []
        for key_expr, payload in self._manual.drain():
            try:
                sp = read_manual(key_expr, payload)
            except WireError:
                c.manual_dropped += 1
                continue
            except IdentityRefused:
                c.manual_refused += 1
                continue
            if self.replays.admit_manual(sp) is None:
                setpoints.append(sp)
        c.sensor_frames += len(frames)
        c.heartbeats += len(beats)
        c.manual += len(setpoints)
        return frames, tuple(beats), setpoints

    def _take_commands(self) -> None:
        """Decode the queued queries: refusals are replied now, commands wait for the core; a
        set_stairs at rest (and whatever comes after it) waits for its plan, an abort never."""
        for query in self._queries.drain():
            payload = query.payload
            read = read_command(str(query.key_expr), payload.to_bytes() if payload is not None else None)
            if isinstance(read, m.Ack):
                self.counts.commands_refused += 1
                self._reply(query, read)
            elif (replayed := self.replays.admit_command(read)) is not None:  # counted by the guard
                self._reply(query, refusal(read.request_id, type(read).__struct_config__.tag, *replayed))
            elif isinstance(read, m.Abort):
                self._pending.append((query, read))
            elif self._held or (isinstance(read, m.SetStairs) and self.core.phase in AT_REST_PHASES):
                if isinstance(read, m.SetStairs):
                    self.planner.submit(read)
                self._held.append((query, read))
            else:
                self._pending.append((query, read))

    def _release_planned(self) -> tuple[Any, ...]:
        """Move the held commands whose turn has come to the core's queue; the plans ready for them."""
        plans = []
        while self._held:
            query, cmd = self._held[0]
            if isinstance(cmd, m.SetStairs):
                done, planned = self.planner.result(cmd)
                if not done:
                    break
                if planned is not None:
                    plans.append(planned)
            self._pending.append(self._held.pop(0))
        return tuple(plans)

    def step(self, now: float, *, overrun: bool = False, telemetry: bool = False, urgent: bool = False,
             late_s: float = 0.0) -> bool:
        """Run the core once at ``now`` (s, agent clock) and publish; False if an urgent
        wake-up found no abort to act on (then nothing ran and everything waits)."""
        self._urgent.clear()  # before draining: an abort queued after this wakes us again
        self._take_commands()
        if urgent:
            if not any(isinstance(cmd, m.Abort) for _q, cmd in self._pending):
                return False
            self.urgent_steps += 1  # counted before the Ack goes out
            # only what the abort needs: frames, heartbeats and setpoints wait for the next tick
            frames, beats, setpoints, plans = [], (), [], ()
        else:
            plans = self._release_planned()
            self._frame_came.clear()  # before draining, as above
            frames, beats, setpoints = self._take_inputs()
        fold, frame = split_frames(frames)
        core = self.core
        for f in fold:  # every IMU sample reaches the filters; the step itself runs once
            core.estimator.update(f)
        self.counts.sensor_nonfinite += sum(1 for f in frames if not frame_is_finite(f))
        pending, self._pending = self._pending, []
        self.counts.commands += len(pending)
        holder = core.state.authority.holder
        inputs = OperatorInputs(commands=tuple(cmd for _q, cmd in pending), heartbeats=beats,
                                manual=newest_manual(setpoints, holder), robot_id=self.robot_id, plans=plans)
        watchdog, self._watchdog_why = self._watchdog_why, ""
        command = core.step(frame, inputs, now, loop_overrun=overrun, loop_late_s=late_s,
                            untrusted_sensor=self.sensor_guard.untrusted(now), watchdog=watchdog)
        self._steps += 1
        self._put_actuator(command)
        for (query, cmd), ack in zip(pending, core.acks):
            self._reply(query, ack if ack.request_id == cmd.request_id else _mismatch(cmd, ack))
        self._maybe_info(now)
        self._maybe_security_note(now)
        for ev in core.events:
            self._put_event(ev)
        if self.state_server is not None:  # references only: the server thread builds and answers
            self.state_server.offer(core.t_s, core.state, core.events)
        robot_time = core.t_s  # rerun's robot_time: the agent's clock, as telemetry's stamp_s
        if telemetry:
            tel = core.telemetry()
            self._pub_telemetry.put(encode_trusted(tel))  # the core's own numbers, each made finite
            if self.logger is not None:
                self.logger.offer_telemetry(robot_time, tel, core.state.stairs)
        if self.logger is not None and core.events:
            self.logger.offer_events(robot_time, list(core.events))
        return True

    def _put_actuator(self, command: m.ActuatorCommand) -> None:
        """Sign and publish; the seq is the node's own count (the loop's commands and the
        watchdog's share it, so the driver sees every one newer than the last)."""
        with self._put_lock:
            if not math.isfinite(command.track_left_mps + command.track_right_mps + command.flipper_front_rad
                                 + command.flipper_rear_rad):  # NaN flipper targets: nothing measured yet
                self.actuator_unsent += 1
                if self.actuator_unsent == 1:  # normal until the first frame: said once, counted at exit
                    self.say("no actuator command sent until the flippers are measured (flipper targets "
                             f"{command.flipper_front_rad!r}, {command.flipper_rear_rad!r})")
                return
            command = _with(command, seq=self._last_seq + 1)
            payload = encode_trusted(command)  # the core's own command, checked just above
            self._pub_actuators.put(payload, attachment=self.signer.sign(payload))
            self._last_seq = command.seq

    # ------------------------------------------------------------ the watchdog's edge

    def _watchdog_safe(self) -> None:
        """The watchdog's thread: the hold's safe command — tracks 0, flippers frozen at the
        newest finite measurement (else the last targets); nothing before any frame."""
        core = self.core
        if core._newest_frame_t is None:
            return
        est, refs = core.estimate, core.refs
        front = est.flipper_front_rad if math.isfinite(est.flipper_front_rad) else (refs.front if refs else math.nan)
        rear = est.flipper_rear_rad if math.isfinite(est.flipper_rear_rad) else (refs.rear if refs else math.nan)
        self._put_actuator(m.ActuatorCommand(seq=0, stamp_s=self.clock(), track_left_mps=0.0, track_right_mps=0.0,
                                             flipper_front_rad=front, flipper_rear_rad=rear))
        self.watchdog_sent += 1

    def _watchdog_latch(self, why: str) -> None:
        self._watchdog_why = why
        self.say(f"watchdog: {why}")

    def request_stall(self, seconds: float) -> None:
        """Fault injection (``agent --stall-on-signal``): the loop sleeps ``seconds`` at its
        next turn, its other threads (zenoh, the watchdog) running on."""
        self._stall_request_s = seconds
        self._urgent.set()  # wake the loop now

    def _put_event(self, ev: m.Event) -> None:
        try:
            self._pub_events.put(encode_trusted(ev))
        except WireError as exc:
            self.say(f"event not sent: {exc}")

    def _reply(self, query: Any, ack: m.Ack) -> None:
        try:  # a reply travels with its query's priority and congestion control (zenoh 1.10)
            query.reply(query.key_expr, encode(ack), express=ack.command == "abort")
        except (zenoh.ZError, WireError) as exc:  # the client is gone, or a bug in an Ack
            self.say(f"could not reply to {ack.command!r}: {exc}")
        finally:
            query.drop()  # finalises the query: the client's get() returns now

    def _reply_err(self, query: Any, text: bytes) -> None:
        try:
            query.reply_err(text)
        except zenoh.ZError:
            pass
        finally:
            query.drop()

    def _maybe_info(self, now: float) -> None:
        """A periodic info event when inputs were dropped since the last one (there is no
        telemetry field for it); the same line on stderr."""
        replays = self.replays.refused
        dropped = (self.counts.dropped_total() + self._queries.dropped + self._sensors.dropped
                   + self.replays.refused_total)
        if now < self._info_next_s or dropped == self._info_reported:
            return
        self._info_next_s, self._info_reported = now + INFO_PERIOD_S, dropped
        c = self.counts
        text = (f"inputs dropped since the agent started: {c.sensor_dropped} undecodable sensor frames, "
                f"{c.sensor_untrusted} refused as not the driver's stream, "
                f"{self._sensors.dropped} frames overflowed, {c.heartbeats_dropped} heartbeats, "
                f"{c.manual_dropped} manual setpoints, {c.commands_refused} commands refused unread, "
                f"{self._queries.dropped} command queries overflowed; in another operator's name or on a "
                f"wildcard key: {c.heartbeats_refused} heartbeats, {c.manual_refused} setpoints; replayed: "
                f"{replays[Stream.HEARTBEAT]} heartbeats, {replays[Stream.MANUAL]} setpoints, "
                f"{replays[Stream.COMMAND] + replays[Stream.ABORT]} commands; "
                f"{self.missed_deadlines} missed deadlines")
        self.core.info(text)  # the core's event seq: clients see no gap
        self.say(text)

    def _maybe_security_note(self, now: float) -> None:
        """An --insecure agent's info event at its first step and every INSECURE_NOTE_PERIOD_S."""
        if self.security_note is None or now < self._security_next_s:
            return
        self._security_next_s = now + INSECURE_NOTE_PERIOD_S
        self.core.info(f"INSECURE: {self.security_note}")

    @property
    def missed_deadlines(self) -> int:
        return self.schedule.missed if self.schedule is not None else 0

    # ------------------------------------------------------------ the loop

    def run(self, stop: threading.Event, *, on_ready: Callable[[], None] = lambda: None) -> NodeReport:
        """Tick until ``stop`` is set (checked at least once per period).

        Missed deadlines are skipped, not caught up in a burst (a controller gains
        nothing from stale ticks): the tick after a stall is reported to the core as an
        overrun with how late it started, so only a loop that keeps missing
        (LOOP_OVERRUN_TICKS in a row) or a tick later than the stale limit pauses, and a
        stall longer than ``supervisor.sensor_grace_s`` holds (docs/safety.md, "Graded
        responses"). A stall of ``stall_hold_s`` or more (the heartbeat timeout: the loop
        was as absent as a lost operator, and the driver may have stopped on its own) is
        also reported as LOOP_OVERRUN_TICKS overruns, so the robot holds until reset.
        """
        clock = self.clock
        sched = self.schedule = DeadlineSchedule(self.period_s, clock())  # no catch-up: stale ticks skipped
        forced = 0  # ticks still to report as overrun after a long stall
        watchdog = WatchdogThread(lambda: self._steps, self._watchdog_safe, self._watchdog_latch,
                                  watchdog=self.watchdog, clock=clock)
        watchdog.start()
        try:
            self._loop(stop, sched, forced, on_ready)
        finally:
            watchdog.stop()
        return self.report()

    def _loop(self, stop: threading.Event, sched: DeadlineSchedule, forced: int,
              on_ready: Callable[[], None]) -> None:
        clock = self.clock
        on_ready()
        while not stop.is_set():
            if self._stall_request_s > 0.0:  # an injected stall (request_stall)
                stall, self._stall_request_s = self._stall_request_s, 0.0
                self._urgent.clear()
                self.say(f"stalling the control loop for {stall:g} s (fault injection)")
                time.sleep(stall)
            wait = sched.wait_s(clock())
            if wait > 0.0:
                if self._urgent.wait(wait):
                    self.step(clock(), urgent=True)
                    continue
            elif not self._frame_came.is_set() and self._last_arrival_s is not None:
                # late, and no frame queued: a long step (numpy holds the GIL) may have kept the
                # callbacks out; wait for one, at most a period, so that it is not judged stale
                self._frame_came.wait(self.period_s)
            t0 = clock()
            start = sched.start_tick(t0)
            late_s = start.late_s
            self.late.add(max(0.0, late_s))
            if late_s >= self.stall_hold_s:
                forced = LOOP_OVERRUN_TICKS
            overrun = start.missed or forced > 0
            forced = max(0, forced - 1)
            if start.missed and (held := self._log_late.admit(t0)) is not None:
                self.say(f"tick started {late_s * 1e3:.1f} ms late ({sched.missed} late ticks, "
                         f"{sched.skipped} deadlines skipped so far; {held} more late since the last line)")
            self.tick_count += 1
            self.step(t0, overrun=overrun, telemetry=self.tick_count % self.telemetry_every == 0,
                      late_s=max(0.0, late_s))
            if self._last_arrival_s is not None:
                self.frame_age.add(max(0.0, t0 - self._last_arrival_s))
            if self._align_to_s is not None:  # ticks half a period after the frames: jitter both ways
                sched.align(self._align_to_s, ALIGN_OFFSET * self.period_s, clock())
                self._align_to_s = None
            self.ticks.add(clock() - t0)

    def report(self) -> NodeReport:
        sched = self.schedule
        c = self.counts.as_dict()
        counts: dict[str, int | float] = {
            "abort_steps": self.urgent_steps,
            "frame_age_p50_s": self.frame_age.quantile(0.5), "frame_age_p99_s": self.frame_age.quantile(0.99),
            "frames": c["sensor_frames"], "frames_non_finite": c["sensor_nonfinite"],
            "frames_dropped": c["sensor_dropped"], "frames_untrusted": c["sensor_untrusted"],
            "heartbeats": c["heartbeats"],
            "heartbeats_dropped": c["heartbeats_dropped"], "heartbeats_refused": c["heartbeats_refused"],
            "manual": c["manual"], "manual_dropped": c["manual_dropped"], "manual_refused": c["manual_refused"],
            "replays_refused": self.replays.refused_total, "commands": c["commands"],
            "commands_refused_unread": c["commands_refused"], "queries_dropped": self._queries.dropped,
            "actuator_commands_not_sent": self.actuator_unsent,
            "watchdog_trips": self.watchdog.trips, "watchdog_latches": self.watchdog.latches,
            "watchdog_commands": self.watchdog_sent,
            "rerun_records_dropped": self.logger.dropped if self.logger is not None else 0,
        }
        return NodeReport(
            node="agent", wall_time_s=self.clock() - self._wall0, ticks=self.tick_count,
            missed_deadlines=self.missed_deadlines, skipped_ticks=sched.skipped if sched is not None else 0,
            tick_p50_s=self.ticks.quantile(0.5), tick_p99_s=self.ticks.quantile(0.99), tick_max_s=self.ticks.max_s,
            late_p99_s=self.late.quantile(0.99), cpu_s=time.process_time() - self._cpu0, counts=counts)


def _mismatch(cmd: Any, ack: m.Ack) -> m.Ack:
    """Never hand one client another's Ack: a core that broke its one-Ack-per-command order."""
    return refusal(cmd.request_id, type(cmd).__struct_config__.tag, RefusalCode.MALFORMED,
                   f"internal error: the core answered request {ack.request_id!r} here")


RERUN_OFF = RerunTarget("off")


def main(config: zenoh.Config | None, robot: RobotProfile, robot_id: str, rerun: RerunTarget = RERUN_OFF,
         *, zenoh_port: int | None = None, recording_id: str | None = None, shock_mitigation: bool = True,
         actuator_congestion: str = "drop", stop: threading.Event | None = None,
         security_note: str | None = None, stall_on_signal_s: float | None = None) -> int:
    """Run the agent until ``stop`` is set. ``config``: a zenoh configuration (a
    ``--zenoh-config`` file), or None to join this machine's loopback peers through the
    rendezvous ``zenoh_port``. ``stall_on_signal_s``: fault injection, each SIGUSR1 stalls the
    control loop this long (``mission --live --inject agent_stall``). Bad arguments raise
    UserError. Returns the exit status."""
    try:
        robot_id = keys.check_robot_id(robot_id)
    except keys.BadRobotId as exc:
        raise UserError(str(exc)) from None
    stop = stop or threading.Event()
    recording_id = recording_id or f"agent-{robot_id}-{uuid.uuid4().hex[:12]}"
    logger = None
    if rerun.kind != "off":  # rerun takes a second to import: only when asked for
        from robot_agent.node.rerun_log import open_logger

        logger = open_logger(rerun, recording_id, robot, robot_id, warn=LOG.warning)
    try:
        session = open_session(config) if config is not None else open_local_session(zenoh_port)
        with session:
            node = AgentNode(session, robot, robot_id, shock_mitigation=shock_mitigation,
                             actuator_congestion=actuator_congestion, logger=logger,
                             security_note=security_note).open()
            if stall_on_signal_s is not None:
                import signal

                signal.signal(signal.SIGUSR1, lambda *_: node.request_stall(stall_on_signal_s))
            where = f"; rerun recording {recording_id} {logger.recording.describe()}" if logger else ""
            ready = (f"ready: robot {robot.name} as {robot_id!r} at {robot.supervisor.control_rate:g} Hz; "
                     f"sensors on {keys.sensors(robot_id)}, commands on {keys.any_operator_command(robot_id)}{where}"
                     + ("; INSECURE (--insecure)" if security_note else ""))
            try:
                report = node.run(stop, on_ready=lambda: _say(ready))
            finally:
                node.close()
    finally:
        if logger is not None:
            logger.close()
    LOG.info(report.line())
    return 0
