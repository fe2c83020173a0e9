"""The agent's pure core: ``step(sensor_frame, operator_inputs, t) -> ActuatorCommand``.

No I/O, no clock of its own: the edge (the zenoh node, or the lockstep mission
runner) calls :meth:`AgentCore.step` once per control tick with the newest
sensor frame (None if none arrived), the operator inputs that arrived since the
last tick, and the agent-clock time t (s). After each step it reads
``core.acks`` (one Ack per command, in the order given), ``core.events`` (what
happened in this step; both lists are replaced at every step) and
:meth:`AgentCore.telemetry`.

One tick, in order (docs/autonomy.md):

1. heartbeats refresh the authority; a holder whose heartbeat is too old is dropped;
2. the frame (if any) updates the estimate;
3. the supervisor runs — every tick, every phase — and a new hold pre-empts the
   phase (→ safe hold); an abort in this tick's commands is part of its input;
   a short interruption pauses a climbing phase (→ paused) and, once over, the
   climb goes on by itself (docs/safety.md, "Graded responses");
4. the commands, in order (an abort wins over the rest of its tick);
5. auto-disarm; the climbing FSM takes at most one transition;
6. the output: the hold output whenever motion is not allowed, else the
   phase's control (rate-limited flipper references, track speeds).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import msgspec
from msgspec.structs import replace

from robot_agent.core import authority as auth
from robot_agent.core import commands
from robot_agent.core import control
from robot_agent.core import fsm
from robot_agent.core import recovery
from robot_agent.core.sanity import StreamSanity
from robot_agent.estimation import Estimate, Estimator
from robot_agent.estimation.estimator import frame_is_finite
from robot_agent.estimation import progress
from robot_agent.core.fsm import Trigger
from robot_agent.laws.common import FlipperRefs
from robot_agent.laws.plan import Plan, plan
from robot_agent.core.supervisor import (
    SupervisorInputs,
    SupervisorLimits,
    hold_output,
    motion_allowed,
    supervise,
)
from shared import messages as m
from shared.messages import AT_REST_PHASES, ActuatorCommand, ArmMode, Direction, EventKind, PauseReason, Phase, RefusalCode, Telemetry
from shared.profiles import RobotProfile, StairProfile


class OperatorInputs(msgspec.Struct, frozen=True):
    """What arrived from operators since the last tick (arrival = this tick's t)."""

    commands: tuple[m.Command, ...] = ()
    heartbeats: tuple[m.Heartbeat, ...] = ()
    manual: m.ManualSetpoint | None = None  # the newest manual setpoint, if one arrived
    robot_id: str | None = None  # for telemetry and events; None keeps the core's own
    plans: tuple[commands.StairsPlan, ...] = ()  # set_stairs plans made ahead (commands.plan_stairs)


NO_INPUTS = OperatorInputs()
# Where the robot lies on the nosings: the slip condition and the stair check judge there
# (pitch-up ascend also for the stair check: a flight shallower than entered never fires eq. 9).
SLIP_PHASES = frozenset({Phase.NORMAL_CLIMBING_UP, Phase.NORMAL_CLIMBING_DOWN})
STAIR_CHECK_PHASES = SLIP_PHASES | {Phase.PITCH_UP_ASCEND}
# Where the guards count slip-corrected travel (the share of belt travel that was progress,
# from the edge events' period): eq. (14)'s switch. The other guards of the descent and
# eqs. (9), (20), (25), (29) are pitch and flipper angles, which slip does not bias.
SLIP_CORRECTED_PHASES = frozenset({Phase.NORMAL_CLIMBING_UP})
# how the core plans stairs: robot_agent.laws.plan.plan on the agent; the lockstep runner's
# physics-only mode (the envelope bench, never the agent or the console) passes plan_physics_only
Planner = Callable[[RobotProfile, StairProfile, Direction], Plan]


class AgentCore:
    """Estimator + FSM + control + supervisor for one robot (see the module docstring).

    ``shock_mitigation=False`` keeps eq. (5)'s flipper angles through the
    pitch-down phases: the paper's baseline, for comparison.
    ``stamps_on_agent_clock=True`` says the driver stamps its frames on the
    agent's own clock (the lockstep runner), so a frame's lag is its arrival
    time minus its stamp; otherwise the lag is judged against the fastest
    delivery seen (robot_agent.core.sanity).
    """

    def __init__(self, robot: RobotProfile, *, robot_id: str = "robot", shock_mitigation: bool = True,
                 estimator: Estimator | None = None, stamps_on_agent_clock: bool = False,
                 planner: Planner = plan, slip_detection: bool = False) -> None:
        self.robot = robot
        self.planner = planner  # plan, always, on the agent (the node passes nothing)
        # the supervisor's slipping condition (docs/estimation.md, "Progress on the flight"): off by
        # default — its 1.25 p limit false-alarms on shallow short-pitch flights and comes after the
        # simulator's slip judge; the edge events and the slip-corrected switch run either way
        self.slip_detection = slip_detection
        self.robot_id = robot_id
        self.shock_mitigation = shock_mitigation
        self.limits = SupervisorLimits.from_profile(robot)
        self.dt = 1.0 / robot.supervisor.control_rate
        self.estimator = estimator or Estimator(robot)
        self.state = commands.AgentState()
        self.control = control.ControlState()
        self.estimate: Estimate = self.estimator.last
        self.acks: list[m.Ack] = []
        self.events: list[m.Event] = []
        self.refs: FlipperRefs | None = None  # flipper targets sent last tick
        self.tracks = control.STOPPED
        self.t_s = 0.0
        self._incline_set = 0.0
        self.last_course: fsm.Course | None = None  # the latest armed course (telemetry after completion)
        self._newest_frame_t: float | None = None
        self._frame_finite = True
        self._manual: m.ManualSetpoint | None = None
        self._manual_t: float | None = None
        self._seq = self._event_seq = self._telemetry_seq = 0
        self.sanity = StreamSanity(shared_clock=stamps_on_agent_clock)
        # progress on the flight (robot_agent.estimation.progress): reset at each climbing phase
        self.progress = progress.ProgressMonitor(progress.edge_event_threshold_g(
            robot.imu.accel_noise_density, robot.imu.rate))
        self._progress_key: tuple[Phase, float] | None = None
        self._mismatch_since: float | None = None
        self._mismatch_checked_off: float | None = None  # the entered θs the operator went on with after a mismatch
        self.detections: list[dict[str, object]] = []  # slip and stair-mismatch detections: t_s, kind, phase, text

    # ------------------------------------------------------------ the tick

    def step(self, frame: m.SensorFrame | None, inputs: OperatorInputs = NO_INPUTS, t: float = 0.0,
             *, loop_overrun: bool = False, loop_late_s: float = 0.0,
             untrusted_sensor: str = "", watchdog: str = "") -> ActuatorCommand:
        """One tick (the module doc). ``untrusted_sensor``: "" or why the edge just refused
        sensor frames as not the driver's stream (the supervisor holds, untrusted_sensor_stream).
        ``watchdog``: "" or why the node's watchdog saw the loop stuck (holds, loop_overrun)."""
        self.acks, self.events = [], []
        self.t_s = t
        if inputs.robot_id is not None:
            self.robot_id = inputs.robot_id
        st = self.state
        a = st.authority
        for hb in inputs.heartbeats:
            a = auth.on_heartbeat(a, hb.operator_id, t)
        a, lost = auth.expire(a, t, self.limits.heartbeat_timeout_s)
        if lost:
            beat = st.authority.heartbeat_t_s
            age = f"{t - beat:.3f} s old" if beat is not None else "missing"
            self._event(EventKind.CONTROL, f"'{st.authority.holder}' lost control: heartbeat {age}, older than "
                        f"{self.limits.heartbeat_timeout_s:.3f} s")
        if inputs.manual is not None:
            self._manual, self._manual_t = inputs.manual, t

        if frame is not None:
            self._newest_frame_t = t
            self._frame_finite = frame_is_finite(frame)
            if self._frame_finite:
                self.sanity.observe(frame, t, self.tracks.left != 0.0 or self.tracks.right != 0.0)
            self.estimate = self.estimator.update(frame)
        est = self.estimate
        self._track_progress(st.fsm, st.course, est, frame is not None)

        abort_by = ""
        if inputs.commands:
            abort_by = ", ".join(dict.fromkeys(f"'{c.operator_id}'" for c in inputs.commands if isinstance(c, m.Abort)))
        sup_in = self._supervisor_inputs(st.fsm, a, est, t, bool(abort_by), loop_overrun, abort_by, loop_late_s,
                                         untrusted_sensor, watchdog, st.course)
        before = st.supervisor
        sup = supervise(before, sup_in, self.limits)
        st = commands.AgentState(st.fsm, sup, a, st.stairs, st.course, st.plans, st.held)
        if sup.holding:
            st = self._on_hold(before, st, est)
        elif sup.pausing or before.pausing:
            st = self._on_pause(before, st, est)

        if inputs.commands:
            tick = commands.Tick(t, self.robot, self.limits, sup_in, est.pitch_rad, est.roll_rad,
                                 est.distance_m, self._sensors_problem(est, t), bool(abort_by), self.shock_mitigation,
                                 inputs.plans, self.planner)
            for cmd in inputs.commands:
                new, ack, notes = commands.handle(st, cmd, tick)
                if ack.accepted and isinstance(cmd, m.Arm) and cmd.mode is ArmMode.START:
                    why = self._calibrate_level()
                    if why:  # the arm is refused after all, and changes nothing
                        new, ack, notes = commands.refuse(
                            st, cmd, RefusalCode.NOT_LEVEL,
                            f"arm {cmd.direction.value} refused: level calibration failed: {why}")
                if ack.accepted and isinstance(cmd, m.Arm) and cmd.mode is ArmMode.START:
                    self._mismatch_checked_off = None  # a new climb: the stair check is on again
                st = new
                self.acks.append(ack)
                for n in notes:
                    self._event(n.kind, n.text, n.code, st.fsm.phase)
        st = self._automatic(st, est, t)
        self.state = st
        if st.course is not None:
            self.last_course = st.course
        self._sync_incline()
        return self._output(st, est, t)

    def _supervisor_inputs(self, f: fsm.FsmState, a: auth.Authority, est: Estimate, t: float, abort: bool,
                           overrun: bool, abort_by: str = "", late_s: float = 0.0,
                           untrusted_sensor: str = "", watchdog: str = "",
                           course: fsm.Course | None = None) -> SupervisorInputs:
        refs = self.refs
        sanity = self.sanity
        slip, slip_limit = 0.0, math.inf
        moving_in = f.climb_phase if f.phase is Phase.PAUSED else f.phase  # a pause keeps the slip it saw
        if self.slip_detection and moving_in in SLIP_PHASES and course is not None:
            slip, slip_limit = self.progress.since_signature_m, progress.slip_travel_limit(course.plan.pitch)
        return SupervisorInputs(
            t_s=t,
            newest_frame_t_s=self._newest_frame_t,
            frame_finite=self._frame_finite,
            estimate_valid=est.valid,
            pitch_rad=est.pitch_rad,
            roll_rad=est.roll_rad,
            flipper_front_ref_rad=refs.front if refs is not None else None,
            flipper_front_meas_rad=est.flipper_front_rad,
            flipper_rear_ref_rad=refs.rear if refs is not None else None,
            flipper_rear_meas_rad=est.flipper_rear_rad,
            last_heartbeat_t_s=a.heartbeat_t_s,
            armed_or_moving=f.phase not in AT_REST_PHASES,
            abort_requested=abort,
            loop_overrun=overrun,
            abort_by=abort_by,
            frame_lag_s=sanity.lag_s,
            imu_same_frames=sanity.same_frames,
            loop_late_s=late_s,
            untrusted_sensor=untrusted_sensor,
            watchdog=watchdog,
            slip_travel_m=slip,
            slip_limit_m=slip_limit,
        )

    def _track_progress(self, f: fsm.FsmState, course: fsm.Course | None, est: Estimate, fresh: bool) -> None:
        """Feed the progress monitor in a moving climbing phase; restart it with each new one."""
        if f.phase not in fsm.CLIMBING_PHASES or course is None:
            if f.phase is not Phase.PAUSED:  # a pause keeps the phase's progress; anything else ends it
                self._progress_key = None
            return
        key = (f.phase, f.climb_t_s)
        if key != self._progress_key:
            self._progress_key = key
            self.progress.reset(est.distance_m, est.pitch_rad, course.plan.pitch)
            self._mismatch_since = None
        if fresh and est.valid:
            driven = self.tracks.left != 0.0 or self.tracks.right != 0.0
            self.progress.update(est.distance_m, est.pitch_rad, est.accel_g, driven)

    def _corrected_share(self, f: fsm.FsmState, course: fsm.Course) -> float:
        """The share of belt travel eq. (14)'s guard counts (1 outside normal climbing-up), its
        correction capped at CORRECTION_CAP_OF_LEAD of the switch lead (progress.capped_share)."""
        a = course.plan.ascend
        if f.phase not in SLIP_CORRECTED_PHASES or a is None:
            return 1.0
        return progress.capped_share(self.progress.share, self.progress.travel_m,
                                     progress.CORRECTION_CAP_OF_LEAD * a.switch_lead)

    def _stair_check(self, st: commands.AgentState, est: Estimate, t: float) -> commands.AgentState:
        """The online stair check (docs/estimation.md, "Progress on the flight"): a steady pitch on the
        nosings that differs from the entered θs by more than e_p for the debounce pauses the climb."""
        f, course = st.fsm, st.course
        if f.phase not in STAIR_CHECK_PHASES or course is None or f.settling \
                or course.plan.incline == self._mismatch_checked_off:
            self._mismatch_since = None
            return st
        entered = course.plan.incline
        measured = self.progress.measured_incline()
        if measured is not None and measured < progress.STAIR_ON_FLIGHT_SHARE * entered:
            measured = None  # climbing the first riser, or leaving the last edge: not lying on the nosings
        if not progress.stair_mismatch(measured, entered, course.plan.e_p):
            self._mismatch_since = None
            return st
        if self._mismatch_since is None:
            self._mismatch_since = t
        if t - self._mismatch_since < progress.STAIR_DEBOUNCE_S - 1e-9:
            return st
        assert measured is not None
        words = progress.mismatch_text(measured, entered)
        self._mismatch_checked_off = entered  # not again for these stairs: set_stairs re-arms it
        self._mismatch_since = None
        new = fsm.fire(f, Trigger.AUTO_PAUSE, t, est.distance_m, paused_by=PauseReason.STAIRS_MISMATCH)
        self._event(EventKind.PAUSE, f"paused: stairs_mismatch ({words}, tolerance "
                    f"{math.degrees(course.plan.e_p):.1f}°); set the stairs and resume, resume to go on as "
                    "entered, or abort and retreat", PauseReason.STAIRS_MISMATCH.value)
        self._event(EventKind.PHASE, f"{f.phase.value} → paused: stairs_mismatch ({words})",
                    PauseReason.STAIRS_MISMATCH.value, Phase.PAUSED)
        self.detections.append({"t_s": round(t, 3), "kind": "stairs_mismatch", "phase": f.phase.value,
                                "text": words})
        return replace(st, fsm=new)

    def _on_hold(self, before, st: commands.AgentState, est: Estimate) -> commands.AgentState:
        """A new hold pre-empts whatever phase is running; a worse reason is reported."""
        sup = st.supervisor
        if not sup.holding:
            return st
        if not before.holding or sup.reason is not before.reason:
            self._event(EventKind.HOLD, f"safe hold: {sup.reason.value} ({sup.detail})", sup.reason.value)
        if fsm.may_fire(st.fsm, Trigger.HOLD):
            new_fsm = fsm.fire(st.fsm, Trigger.HOLD, self.t_s, est.distance_m)
            self._event(EventKind.PHASE, f"{st.fsm.phase.value} → safe_hold: {sup.reason.value}",
                        sup.reason.value, Phase.SAFE_HOLD)
            st = replace(st, fsm=new_fsm)
        return st

    def _on_pause(self, before, st: commands.AgentState, est: Estimate) -> commands.AgentState:
        """A short interruption pauses a climbing phase; once over, the climb goes on by itself."""
        sup, f = st.supervisor, st.fsm
        grace = self.limits.sensor_grace_s
        if sup.pausing and not before.pausing:
            then = "holds" if sup.pause is PauseReason.SLIPPING else "goes on by itself once it is over, holds"
            self._event(EventKind.PAUSE, f"paused: {sup.pause.value} ({sup.pause_detail}); tracks stopped, flippers "
                        f"held; {then} after {grace:.2f} s", sup.pause.value)
            if sup.pause is PauseReason.SLIPPING:
                self.detections.append({"t_s": round(self.t_s, 3), "kind": "slipping",
                                        "phase": (f.climb_phase or f.phase).value, "text": sup.pause_detail})
            if fsm.may_fire(f, Trigger.AUTO_PAUSE):
                new = fsm.fire(f, Trigger.AUTO_PAUSE, self.t_s, est.distance_m, paused_by=sup.pause)
                self._event(EventKind.PHASE, f"{f.phase.value} → paused: {sup.pause.value}", sup.pause.value,
                            Phase.PAUSED)
                st = replace(st, fsm=new)
        elif before.pausing and not sup.pausing:
            lasted = self.t_s - before.pause_t_s if before.pause_t_s is not None else 0.0
            auto = f.phase is Phase.PAUSED and f.paused_by in fsm.AUTO_PAUSES  # not an operator's
            goes_on = f"; {f.climb_phase.value} goes on" if auto and f.climb_phase is not None else ""
            self._event(EventKind.PAUSE, f"pause over after {lasted:.3f} s ({before.pause.value}){goes_on}",
                        before.pause.value)
            if auto:
                new = fsm.fire(f, Trigger.AUTO_RESUME, self.t_s, est.distance_m)
                self._event(EventKind.PHASE, f"paused → {new.phase.value}: {before.pause.value} over", "", new.phase)
                st = replace(st, fsm=new)
        return st

    def _calibrate_level(self) -> str | None:
        """At arming the robot stands on a horizontal floor (paper §2.2): the estimator learns
        its accelerometer bias there (docs/estimation.md). Returns why not, or None."""
        calibrate = getattr(self.estimator, "calibrate_level", None)
        return calibrate(self.robot.arming_tilt_limit()) if calibrate is not None else None

    def _sensors_problem(self, est: Estimate, t: float) -> str:
        if self._newest_frame_t is None:
            return "no sensor frame has arrived"
        age = t - self._newest_frame_t + self.sanity.lag_s
        if age > self.limits.stale_after_s + 1e-9:
            lag = f", sampled {self.sanity.lag_s:.3f} s before it arrived" if self.sanity.lag_s > 1e-9 else ""
            return (f"sensors stale: newest frame {age:.3f} s old{lag} "
                    f"(limit {self.limits.stale_after_s:.3f} s)")
        if not self._frame_finite or not est.valid:
            return "sensors unusable: the newest frame is non-finite or the estimate is invalid"
        return ""

    def _automatic(self, st: commands.AgentState, est: Estimate, t: float) -> commands.AgentState:
        """Auto-disarm, then at most one climbing transition (only while motion is allowed)."""
        f = st.fsm
        if f.phase is Phase.ARMED and t - f.phase_t_s >= self.robot.supervisor.auto_disarm - 1e-9:
            new = fsm.fire(f, Trigger.DISARM, t, est.distance_m)
            self._event(EventKind.PHASE, f"armed → idle: not started within "
                        f"{self.robot.supervisor.auto_disarm:.0f} s (auto-disarm)", "", new.phase)
            return replace(st, fsm=new, course=None)
        if f.phase not in fsm.CLIMBING_PHASES or st.course is None or not motion_allowed(st.supervisor):
            return st
        if f.settling and self._flippers_set(f, st.course, est, t):
            f = replace(f, settling=False)
            st = replace(st, fsm=f)
            self._event(EventKind.INFO, f"{f.phase.value}: flippers set, driving")
        st = self._stair_check(st, est, t)
        if st.fsm is not f:
            return st
        share = self._corrected_share(f, st.course)
        snap = fsm.snapshot(f, st.course, t, est.pitch_rad, est.roll_rad, est.flipper_front_rad,
                            est.flipper_rear_rad, est.distance_m, share)
        new, tr = fsm.climb_step(f, st.course, snap, est.distance_m, share)
        if new is f:
            return st
        if tr is not None:
            self._event(EventKind.PHASE, f"{tr.source.value} → {tr.target.value}: {tr.why}", "", tr.target)
        return replace(st, fsm=new, course=st.course if new.armed else None)

    def _flippers_set(self, f: fsm.FsmState, course: fsm.Course, est: Estimate, t: float) -> bool:
        """A continue or retreat entered: have the flippers reached the phase's angles (or has the
        settle time run out)? Until then the tracks stand (control.SETTLE_*)."""
        if t - f.phase_t_s >= control.SETTLE_TIMEOUT_S - 1e-9:
            return True
        target = control.law_targets(f.phase, course, est.pitch_rad)
        if target is None or self.refs is None:
            return True
        return control.flippers_set(self.refs, target, FlipperRefs(est.flipper_front_rad, est.flipper_rear_rad))

    def _sync_incline(self) -> None:
        """The estimator's θs for eq. (8): the armed stairs' inclination, else the stairs set
        (so the heading error is reported on the flight in every phase, manual driving
        included), 0 when none are set. Off the slope the estimator reports none whatever θs."""
        course, stairs = self.state.course, self.state.stairs
        incline = course.plan.incline if course is not None else stairs.incline if stairs is not None else 0.0
        if incline != self._incline_set:
            self.estimator.set_stairs_incline(incline)
            self._incline_set = incline

    # ------------------------------------------------------------ the output

    def _output(self, st: commands.AgentState, est: Estimate, t: float) -> ActuatorCommand:
        measured = FlipperRefs(est.flipper_front_rad, est.flipper_rear_rad)
        known = self._newest_frame_t is not None
        previous = self.refs if self.refs is not None else (measured if known else None)
        phase = st.fsm.phase
        if not motion_allowed(st.supervisor):
            hold = hold_output(st.supervisor)
            fallback = previous or FlipperRefs(math.nan, math.nan)
            refs = FlipperRefs(hold.flipper_front_rad if hold.flipper_front_rad is not None else fallback.front,
                               hold.flipper_rear_rad if hold.flipper_rear_rad is not None else fallback.rear)
            tracks = control.STOPPED
        elif previous is None:
            refs, tracks = FlipperRefs(math.nan, math.nan), control.STOPPED  # no target until measured
        elif phase in fsm.CLIMBING_PHASES and st.course is not None:
            landing = phase is Phase.PITCH_DOWN_ASCEND and fsm.cog_over_upper_floor(st.course, fsm.snapshot(
                st.fsm, st.course, t, est.pitch_rad, est.roll_rad, est.flipper_front_rad, est.flipper_rear_rad,
                est.distance_m))
            target, self.control = control.climb_targets(phase, st.course, est.pitch_rad, landing, previous,
                                                         self.control, st.fsm.climb_t_s, self.dt)
            refs = control.limited(previous, target, self.robot, self.dt)
            tracks = control.climb_tracks(phase, st.course, est.heading_error_rad, self.robot.tracks.max_speed,
                                          est.pitch_rate_radps)
            if st.fsm.settling:  # a continue or retreat: flippers first, then drive
                tracks = control.STOPPED
        elif phase is Phase.MANUAL:
            tracks, refs = control.manual_command(self._fresh_manual(st, t), previous, self.robot, self.dt)
        else:  # idle, armed, completed, paused: stand still, flippers where they were sent
            refs, tracks = previous, control.STOPPED
        if math.isfinite(refs.front) and math.isfinite(refs.rear):
            self.refs = refs
        self.tracks = tracks
        self._seq += 1
        return ActuatorCommand(seq=self._seq, stamp_s=t, track_left_mps=tracks.left, track_right_mps=tracks.right,
                               flipper_front_rad=refs.front, flipper_rear_rad=refs.rear)

    def _fresh_manual(self, st: commands.AgentState, t: float) -> m.ManualSetpoint | None:
        """The manual setpoint if the holder sent it with the deadman held within the timeout."""
        sp, arrived = self._manual, self._manual_t
        if sp is None or arrived is None or not sp.deadman:
            return None
        if t - arrived > self.robot.supervisor.deadman_timeout + 1e-9:
            return None
        allowed, _code, _text = auth.may_command(st.authority, sp.operator_id, "manual_setpoint")
        return sp if allowed else None

    # ------------------------------------------------------------ what the edge reads

    def _event(self, kind: EventKind, text: str, code: str = "", phase: Phase | None = None) -> None:
        self._event_seq += 1
        self.events.append(m.Event(robot_id=self.robot_id, seq=self._event_seq, stamp_s=self.t_s, kind=kind,
                                   phase=phase or self.state.fsm.phase, text=text, code=code))

    def info(self, text: str) -> None:
        """An INFO event from the edge (e.g. the node shutting down), in the core's event sequence;
        it appears in ``events`` until the next step."""
        self._event(EventKind.INFO, text)

    @property
    def phase(self) -> Phase:
        return self.state.fsm.phase

    def telemetry(self) -> Telemetry:
        """The robot's state after the last step (every number finite, as the wire wants)."""
        st, est = self.state, self.estimate
        refs = self.refs or FlipperRefs(est.flipper_front_rad, est.flipper_rear_rad)
        link = self.t_s - self._newest_frame_t if self._newest_frame_t is not None else self.t_s
        self._telemetry_seq += 1
        return Telemetry(
            robot_id=self.robot_id, seq=self._telemetry_seq, stamp_s=self.t_s, phase=st.fsm.phase,
            direction=st.fsm.direction, armed=st.fsm.armed, manual=st.fsm.phase is Phase.MANUAL,
            pitch_rad=_finite(est.pitch_rad), roll_rad=_finite(est.roll_rad),
            heading_error_rad=est.heading_error_rad if est.heading_error_rad is None
            else _finite(est.heading_error_rad),
            flipper_front_rad=_finite(est.flipper_front_rad), flipper_rear_rad=_finite(est.flipper_rear_rad),
            flipper_front_ref_rad=_finite(refs.front), flipper_rear_ref_rad=_finite(refs.rear),
            track_left_mps=_finite(self.tracks.left), track_right_mps=_finite(self.tracks.right),
            distance_m=_finite(est.distance_m), steps_passed=self.steps_passed(),
            supervisor=st.supervisor.status, hold_reason=st.supervisor.reason,
            controller=st.authority.holder or "", link_age_s=_finite(link),
            pause_reason=self.pause_reason(), recovery=self.recovery_modes(), hint=self.hint()[:m.MAX_HINT],
            shock_g=None if self._newest_frame_t is None or not est.valid else _finite(est.shock_peak_g),
        )

    def pause_reason(self) -> PauseReason:
        """Why motion is paused without a hold: the supervisor's pause, else an operator's."""
        st = self.state
        if st.supervisor.pausing:
            return st.supervisor.pause
        if st.fsm.phase is Phase.PAUSED:
            return st.fsm.paused_by if st.fsm.paused_by is not PauseReason.NONE else PauseReason.OPERATOR
        return PauseReason.NONE

    def held_climb(self) -> recovery.HeldClimb | None:
        """The climb continue and retreat would start from: kept after a reset, or (in safe hold)
        the one the reset will keep."""
        st = self.state
        if st.fsm.phase is Phase.SAFE_HOLD:
            return recovery.held_climb(st.fsm, st.course, self.estimate.distance_m, self.estimate.pitch_rad) \
                or st.held
        return st.held

    def recovery_modes(self) -> list[m.ArmMode]:
        """Continue / retreat, where a hold stopped a climb (in safe hold: after the reset)."""
        st = self.state
        if st.fsm.phase not in (Phase.SAFE_HOLD, Phase.IDLE):
            return []
        return recovery.offered(self.held_climb(), st.plans)

    def hint(self) -> str:
        """What the operator can do next, in words (telemetry's ``hint``)."""
        st, sup = self.state, self.state.supervisor
        modes = " or ".join(mo.value for mo in self.recovery_modes())
        if sup.holding:
            then = f"arm {modes}" if modes else "arm and start again"
            who = f" ({sup.detail})" if sup.reason is m.HoldReason.ABORT else ""
            return f"safe hold: {sup.reason.value}{who}; reset once the cause is gone, then {then}"
        if sup.pausing and sup.pause is PauseReason.SLIPPING:
            return (f"paused: slipping ({sup.pause_detail}); holds after {self.limits.sensor_grace_s:.2f} s, "
                    "then reset and retreat")
        if sup.pausing:
            return (f"paused: {sup.pause.value}; goes on by itself once it is over, holds after "
                    f"{self.limits.sensor_grace_s:.2f} s")
        if st.fsm.phase is Phase.PAUSED and st.fsm.paused_by is PauseReason.STAIRS_MISMATCH:
            last = self.detections[-1]["text"] if self.detections else "the stairs differ from those entered"
            return (f"paused: {last}; set the stairs and resume, resume to go on as entered, "
                    "or abort and retreat")
        if st.fsm.phase is Phase.PAUSED:
            return "paused by an operator: resume to go on (holder of control), or abort"
        if sup.must_pass_idle and st.fsm.phase is not Phase.IDLE:
            return "reset accepted: nothing moves until the robot is disarmed"
        if st.fsm.phase is Phase.IDLE and modes:
            pitch = self.estimate.pitch_rad
            if abs(pitch) > self.robot.supervisor.level_tolerance:
                return f"on the flight (pitch {math.degrees(pitch):+.1f}°): arm {modes}"
            return f"arm {modes} (the held climb), or arm start for a new climb"
        if st.fsm.phase is Phase.ARMED:
            entry = st.fsm.entry
            what = f"{entry.mode.value} ({entry.phase.value})" if entry is not None else "the climb"
            return f"armed: start to {what}, or wait {self.robot.supervisor.auto_disarm:.0f} s to disarm"
        return ""

    def steps_passed(self) -> int:
        """Step edges the CoG has passed in the climbing direction, from the phases and odometry."""
        st, course = self.state, self.state.course
        f = st.fsm
        if f.phase is Phase.COMPLETED and self.last_course is not None:
            return self.last_course.plan.steps
        if course is None:
            return 0
        plan, n = course.plan, course.plan.steps
        phase = f.climb_phase if f.phase in (Phase.PAUSED, Phase.SAFE_HOLD) else f.phase
        travel = (self.estimate.distance_m - f.climb_travel0_m) * (1.0 if plan.speed >= 0 else -1.0)
        if phase is Phase.NORMAL_CLIMBING_UP and plan.ascend is not None:
            travel *= self._corrected_share(f, course)  # slip-corrected, as eq. (14)'s guard counts it
            first = plan.ascend.cog_over_edge_travel + plan.ascend.normal_entry_offset - (n - 1) * plan.pitch
            return max(0, min(n, sum(1 for k in range(n) if travel >= first + k * plan.pitch)))
        if phase is Phase.PITCH_DOWN_ASCEND:
            return n
        if phase is Phase.NORMAL_CLIMBING_DOWN:
            return max(1, min(n - 1, 1 + int(travel // plan.pitch)))
        if phase is Phase.PITCH_DOWN_DESCEND:
            return n - 1
        return 0


def _finite(x: float) -> float:
    return x if math.isfinite(x) else 0.0


__all__ = ["NO_INPUTS", "AgentCore", "OperatorInputs"]
