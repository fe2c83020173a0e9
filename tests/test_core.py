"""The agent core tick by tick (dt = 1/200 s): supervisor integration, control output,
pause, manual override. A scripted estimator stands in for the real one, so every
condition lands on a known tick; the story is in the comments."""

from __future__ import annotations

import dataclasses

import msgspec
import itertools
import math

import pytest

from robot_agent.core.agent_core import AgentCore, OperatorInputs
from robot_agent.estimation import Estimate
from shared import messages as m
from shared import wire
from shared.messages import Direction, HoldReason, Phase, RefusalCode
from shared.profiles import load_robot, load_stairs

KENAF = load_robot("kenaf")
DT = 1 / 200
DEG = math.radians
FOLDED = KENAF.controller.folded_start
S30 = load_stairs("paper-30-200")
OP = "op"


class ScriptedEstimator:
    """The estimate is what the test sets; a non-finite frame makes it invalid (as the real one)."""

    def __init__(self) -> None:
        self.est = Estimate(flipper_front_rad=FOLDED, flipper_rear_rad=FOLDED)
        self.last = msgspec.structs.replace(self.est, valid=False)
        self.incline = 0.0

    def update(self, frame: m.SensorFrame) -> Estimate:
        if not all(math.isfinite(v) for v in (*frame.accel_mps2, *frame.gyro_radps)):
            self.last = msgspec.structs.replace(self.last, valid=False)
        else:
            self.last = msgspec.structs.replace(self.est, t_s=frame.stamp_s)
        return self.last

    def set_stairs_incline(self, theta_s: float) -> None:
        self.incline = theta_s


def frame(t: float, nan: bool = False, stuck: bool = False) -> m.SensorFrame:
    # like a real IMU's, the readings differ frame to frame by their noise (unless stuck)
    noise = 0.0 if stuck else 1e-4 * (round(t / DT) % 7)
    a = (math.nan,) * 3 if nan else (0.0, 0.0, 9.81 + noise)
    return m.SensorFrame(seq=round(t / DT), stamp_s=t, accel_mps2=a, gyro_radps=(0.0, 0.0, 0.0),
                         track_left_m=0.0, track_right_m=0.0, flipper_front_rad=FOLDED, flipper_rear_rad=FOLDED)


class Rig:
    """A core, its clock, a perfect flipper servo (the scripted estimate measures the
    flippers where they were sent last tick) and an operator who beats every 0.1 s."""

    def __init__(self, robot=KENAF) -> None:
        self.est = ScriptedEstimator()
        self.core = AgentCore(robot, robot_id="rig", estimator=self.est)
        self.k = -1
        self.beating = True
        self.follow = True  # the perfect servo; False: the flippers stick where they are
        self.n = 0

    @property
    def t(self) -> float:
        return self.k * DT

    def cmd(self, cls, **kw):
        self.n += 1
        return cls(request_id=f"r{self.n}", operator_id=kw.pop("operator_id", OP), session_id="s1", seq=self.n, **kw)

    def tick(self, *commands, frame_ok=True, nan=False, manual=None, overrun=False) -> m.ActuatorCommand:
        self.k += 1
        t = self.t
        beats = (m.Heartbeat(operator_id=OP, session_id="s1", seq=self.k, stamp_s=t),) if self.beating and self.k % 20 == 0 else ()
        f = frame(t, nan) if frame_ok else None
        out = self.core.step(f, OperatorInputs(tuple(commands), beats, manual, "rig"), t, loop_overrun=overrun)
        if self.follow and math.isfinite(out.flipper_front_rad) and math.isfinite(out.flipper_rear_rad):
            self.est.est = msgspec.structs.replace(self.est.est, flipper_front_rad=out.flipper_front_rad,
                                               flipper_rear_rad=out.flipper_rear_rad)
        return out

    def ticks(self, n, **kw) -> list[m.ActuatorCommand]:
        return [self.tick(**kw) for _ in range(n)]

    @property
    def phase(self) -> Phase:
        return self.core.phase

    def climbing(self, direction=Direction.ASCEND) -> None:
        """Take control, set the paper's 30°/200 mm stairs, arm, start — one tick each."""
        self.tick(self.cmd(m.TakeControl))
        self.tick(self.cmd(m.SetStairs, incline_rad=S30.incline, pitch_m=S30.pitch, steps=S30.steps))
        self.tick(self.cmd(m.Arm, direction=direction))
        self.tick(self.cmd(m.Start))
        assert all(a.accepted for a in self.core.acks), self.core.acks


def held(rig: Rig) -> HoldReason:
    return rig.core.state.supervisor.reason


# ---------------------------------------------------------------- output at rest and when starting


def test_at_rest_the_tracks_stop_and_the_flippers_hold_what_they_measure():
    rig = Rig()
    out = rig.ticks(20)
    assert all(o.track_left_mps == 0.0 == o.track_right_mps for o in out)
    assert all(o.flipper_front_rad == FOLDED == o.flipper_rear_rad for o in out)  # no jump at start-up


def test_start_drives_toward_the_stairs_and_unfolds_the_flippers_at_the_rate_limit():
    rig = Rig()
    rig.climbing()
    assert rig.phase is Phase.PITCH_UP_ASCEND
    at_start = rig.core.refs.front
    out = rig.ticks(400)
    # pitch-up ascend begins at start: both belts at +ascend_speed
    assert all(o.track_left_mps == KENAF.controller.ascend_speed == o.track_right_mps for o in out)
    # the flippers swing from folded toward eqs. (3)-(4), never faster than max_rate
    step = KENAF.flippers.max_rate * DT
    fronts = [at_start] + [o.flipper_front_rad for o in out]
    assert max(abs(b - a) for a, b in itertools.pairwise(fronts)) <= step + 1e-12
    mu, d_f = KENAF.controller.mu, math.asin((KENAF.geometry.r_f - KENAF.geometry.r_m) / KENAF.geometry.l_f)
    assert fronts[-1] == pytest.approx(math.atan(1 / mu) + d_f)  # eq. (3) at θp = 0, reached in 2 s


def test_normal_climbing_steers_a_robot_yawed_left_to_the_right():
    rig = Rig()
    rig.climbing()
    # the scripted body lies on the flight, yawed 5° left: eq. (9) hands over to normal climbing
    rig.est.est = msgspec.structs.replace(rig.est.est, pitch_rad=S30.incline, heading_error_rad=DEG(5.0))
    out = rig.tick()
    assert rig.phase is Phase.NORMAL_CLIMBING_UP
    # eq. (6): Ω = −k_φ ϕ < 0, a right turn: the left belt runs faster than the right
    assert out.track_left_mps > KENAF.controller.ascend_speed > out.track_right_mps
    omega = (out.track_right_mps - out.track_left_mps) / KENAF.geometry.tread
    assert omega == pytest.approx(-KENAF.controller.k_phi * DEG(5.0))


# ---------------------------------------------------------------- every hold condition


def test_heartbeat_loss_holds_within_the_timeout_plus_one_tick():
    rig = Rig()
    rig.climbing()
    rig.ticks(40)
    last_beat = max(k for k in range(rig.k + 1) if k % 20 == 0) * DT
    rig.beating = False  # the console dies
    while rig.phase is not Phase.SAFE_HOLD:
        rig.tick()
        assert rig.t - last_beat <= KENAF.supervisor.heartbeat_timeout + DT + 1e-9
    assert held(rig) is HoldReason.HEARTBEAT_LOST
    # the first tick beyond the timeout, not one before
    assert rig.t - last_beat > KENAF.supervisor.heartbeat_timeout
    assert rig.t - DT - last_beat <= KENAF.supervisor.heartbeat_timeout + 1e-9


def test_a_sensor_gap_pauses_on_the_tick_the_newest_frame_is_older_than_the_limit_and_goes_on():
    rig = Rig()
    rig.climbing()
    rig.ticks(10)
    climb_t = rig.core.state.fsm.climb_t_s
    last_frame = rig.t
    limit = KENAF.supervisor.stale_imu_periods / KENAF.imu.rate  # 3 periods: 15 ms
    for _ in range(3):  # 5, 10, 15 ms old: at the limit is not beyond it
        rig.tick(frame_ok=False)
        assert rig.phase is Phase.PITCH_UP_ASCEND
    out = rig.tick(frame_ok=False)  # 20 ms old: a pause, not a hold
    assert rig.t - last_frame > limit
    assert rig.phase is Phase.PAUSED and out.track_left_mps == 0.0 == out.track_right_mps
    kinds = {(e.kind, e.code) for e in rig.core.events}
    assert (m.EventKind.PAUSE, "sensor_gap") in kinds and (m.EventKind.PHASE, "sensor_gap") in kinds
    tel = rig.core.telemetry()
    assert tel.pause_reason is m.PauseReason.SENSOR_GAP and tel.supervisor is m.SupervisorState.OK
    assert tel.hold_reason is HoldReason.NONE and "goes on by itself" in tel.hint
    rig.ticks(10, frame_ok=False)  # 0.07 s without frames: still paused
    # frames are back: after the settle time (30 ms: six fresh ticks) the climb goes on by itself
    for _ in range(6):
        rig.tick()
        assert rig.phase is Phase.PAUSED
    out = rig.tick()
    assert rig.phase is Phase.PITCH_UP_ASCEND and rig.core.state.fsm.climb_t_s == climb_t  # its progress kept
    assert any(e.kind is m.EventKind.PAUSE and "pause over" in e.text for e in rig.core.events)
    assert out.track_left_mps == KENAF.controller.ascend_speed
    assert rig.core.telemetry().pause_reason is m.PauseReason.NONE


def test_a_sensor_gap_beyond_the_grace_time_holds():
    rig = Rig()
    rig.climbing()
    rig.ticks(10)
    last_frame = rig.t
    while rig.phase is not Phase.SAFE_HOLD:
        rig.tick(frame_ok=False)
    assert held(rig) is HoldReason.SENSOR_STALE
    assert rig.t - last_frame == pytest.approx(KENAF.supervisor.sensor_grace + DT)
    assert rig.core.state.fsm.climb_phase is Phase.PITCH_UP_ASCEND  # kept for continue / retreat
    tel = rig.core.telemetry()
    assert tel.supervisor is m.SupervisorState.HOLD and tel.pause_reason is m.PauseReason.NONE
    assert tel.recovery == [m.ArmMode.CONTINUE, m.ArmMode.RETREAT] and "reset" in tel.hint


def test_frames_that_arrive_but_were_sampled_long_ago_pause_then_hold():
    rig = Rig()
    rig.climbing()
    rig.ticks(10)
    for lag_ticks in (10, 60):  # sampled 50 ms, then 300 ms, before they arrive
        k = rig.k + 1
        f = frame((k - lag_ticks) * DT)
        f = msgspec.structs.replace(f, stamp_s=(k - lag_ticks) * DT + 1e-6 * k)  # (stamps must advance)
        rig.k = k
        rig.core.step(f, OperatorInputs(), rig.t)
        if lag_ticks == 10:
            assert rig.phase is Phase.PAUSED and rig.core.sanity.lag_s == pytest.approx(0.05, abs=1e-4)
    assert rig.phase is Phase.SAFE_HOLD and held(rig) is HoldReason.SENSOR_STALE
    assert "sampled 0.300 s before it arrived" in rig.core.state.supervisor.detail


def test_a_stuck_imu_holds_with_its_own_reason_while_driving_only():
    rig = Rig()
    for _ in range(40):  # standing: identical readings are no fault (a still robot, a quiet IMU)
        rig.core.step(frame(rig.t + DT, stuck=True), OperatorInputs(), rig.t + DT)
        rig.k += 1
    assert rig.core.state.supervisor.reason is HoldReason.NONE
    rig.climbing()
    while rig.phase is not Phase.SAFE_HOLD and rig.k < 100:
        rig.k += 1
        rig.core.step(frame(rig.t, stuck=True), OperatorInputs(), rig.t)
    assert held(rig) is HoldReason.IMU_STUCK and "bit-identical" in rig.core.state.supervisor.detail


def test_a_non_finite_frame_holds_at_once():
    rig = Rig()
    rig.climbing()
    rig.ticks(10)
    out = rig.tick(nan=True)
    assert rig.phase is Phase.SAFE_HOLD and held(rig) is HoldReason.SENSOR_NONFINITE
    assert out.track_left_mps == 0.0 and math.isfinite(out.flipper_front_rad)


def _tilt(rig: Rig, pitch_deg: float) -> None:
    rig.est.est = msgspec.structs.replace(rig.est.est, pitch_rad=DEG(pitch_deg))


def test_attitude_limit_holds_only_after_the_debounce():
    rig = Rig()
    rig.climbing()
    debounce_ticks = round(KENAF.supervisor.attitude_debounce / DT)  # 50
    # nose down 65° (beyond the 60° limit) for 49 ticks (0.245 s): not held ...
    _tilt(rig, -65.0)
    rig.ticks(debounce_ticks - 1)
    assert rig.phase is Phase.PITCH_UP_ASCEND
    _tilt(rig, -10.0)
    rig.tick()  # ... one tick back within the limit restarts the timer
    _tilt(rig, -65.0)
    first_excess = rig.k + 1
    while rig.phase is not Phase.SAFE_HOLD:
        rig.tick()
    assert rig.k - first_excess == debounce_ticks and held(rig) is HoldReason.ATTITUDE_LIMIT


def test_attitude_limit_without_debounce_holds_on_the_first_excess():
    robot = dataclasses.replace(KENAF, supervisor=dataclasses.replace(KENAF.supervisor, attitude_debounce=0.0))
    rig = Rig(robot)
    rig.climbing()
    rig.ticks(5)
    _tilt(rig, -61.0)
    rig.tick()
    assert rig.phase is Phase.SAFE_HOLD and held(rig) is HoldReason.ATTITUDE_LIMIT


def test_a_stuck_flipper_holds_after_the_tracking_time():
    rig = Rig()
    rig.follow = False  # both flippers stuck folded while the references swing away at 60°/s
    rig.climbing()
    limit, lasting = KENAF.flippers.tracking_error_limit, KENAF.flippers.tracking_error_time
    while rig.phase is not Phase.SAFE_HOLD:
        rig.tick()
        assert rig.t < 5.0
    assert held(rig) is HoldReason.FLIPPER_TRACKING
    # the reference left the 25° band after 25°/(60°/s) ≈ 0.42 s; held 1.5 s later
    t_out = limit / KENAF.flippers.max_rate + 3 * DT  # (the start tick and its frame)
    assert rig.t == pytest.approx(t_out + lasting, abs=3 * DT)


def test_five_consecutive_loop_overruns_pause_and_a_long_stall_holds():
    rig = Rig()
    rig.climbing()
    for _ in range(4):
        rig.tick(overrun=True)
    rig.tick()  # a good tick restarts the count
    for _ in range(4):
        rig.tick(overrun=True)
        assert rig.phase is Phase.PITCH_UP_ASCEND
    rig.tick(overrun=True)
    assert rig.phase is Phase.PAUSED and rig.core.telemetry().pause_reason is m.PauseReason.LOOP_OVERRUN
    rig.ticks(7)  # on time again for the settle time: goes on
    assert rig.phase is Phase.PITCH_UP_ASCEND
    rig.k += 80  # the loop stalled 0.4 s (the beats queued meanwhile arrive now): beyond the grace time
    beat = (m.Heartbeat(operator_id=OP, session_id="s1", seq=9999, stamp_s=rig.t),)
    rig.core.step(frame(rig.t), OperatorInputs(heartbeats=beat), rig.t, loop_overrun=True, loop_late_s=0.4)
    assert rig.phase is Phase.SAFE_HOLD and held(rig) is HoldReason.LOOP_OVERRUN


def test_an_operator_pause_over_an_automatic_one_waits_for_resume():
    rig = Rig()
    rig.climbing()
    rig.ticks(5)
    rig.ticks(4, frame_ok=False)
    assert rig.phase is Phase.PAUSED and rig.core.state.fsm.paused_by is m.PauseReason.SENSOR_GAP
    rig.tick(rig.cmd(m.Resume), frame_ok=False)  # the supervisor's pause: resume is refused
    assert not rig.core.acks[0].accepted and "goes on by itself" in rig.core.acks[0].text
    rig.tick(rig.cmd(m.Pause, operator_id="observer"), frame_ok=False)  # anyone may pause
    assert rig.core.acks[0].accepted and rig.core.state.fsm.paused_by is m.PauseReason.OPERATOR
    rig.ticks(20)  # the data is back: the operator's pause stays
    assert rig.phase is Phase.PAUSED and rig.core.telemetry().pause_reason is m.PauseReason.OPERATOR
    rig.tick(rig.cmd(m.Resume))
    assert rig.core.acks[0].accepted and rig.phase is Phase.PITCH_UP_ASCEND


def test_the_hold_event_names_who_aborted():
    rig = Rig()
    rig.climbing()
    rig.tick(rig.cmd(m.Abort, operator_id="bob@console"))
    hold = next(e for e in rig.core.events if e.kind is m.EventKind.HOLD)
    assert hold.code == "abort" and "abort by 'bob@console'" in hold.text
    assert "abort by 'bob@console'" in rig.core.telemetry().hint


@pytest.mark.parametrize("order", ["start_then_abort", "abort_then_start"])
def test_abort_and_start_in_the_same_tick_hold_and_start_is_refused(order):
    rig = Rig()
    rig.tick(rig.cmd(m.TakeControl))
    rig.tick(rig.cmd(m.SetStairs, incline_rad=S30.incline, pitch_m=S30.pitch, steps=S30.steps))
    rig.tick(rig.cmd(m.Arm, direction=Direction.ASCEND))
    start, abort = rig.cmd(m.Start), rig.cmd(m.Abort)
    cmds = (start, abort) if order == "start_then_abort" else (abort, start)
    out = rig.tick(*cmds)
    acks = {a.request_id: a for a in rig.core.acks}
    assert [a.request_id for a in rig.core.acks] == [c.request_id for c in cmds]  # one Ack each, in order
    assert acks[abort.request_id].accepted
    assert not acks[start.request_id].accepted and acks[start.request_id].code is RefusalCode.HOLD_ACTIVE
    assert rig.phase is Phase.SAFE_HOLD and held(rig) is HoldReason.ABORT
    assert out.track_left_mps == 0.0 == out.track_right_mps


def test_abort_is_taken_from_anyone():
    rig = Rig()
    rig.climbing()
    rig.tick(rig.cmd(m.Abort, operator_id="bystander"))
    assert rig.phase is Phase.SAFE_HOLD and rig.core.acks[0].accepted


def test_reset_returns_to_idle_and_never_moves_the_robot():
    rig = Rig()
    rig.climbing()
    rig.ticks(100)  # flippers part-way through their swing
    measured = (rig.est.est.flipper_front_rad, rig.est.est.flipper_rear_rad)
    rig.tick(rig.cmd(m.Abort))
    frozen = (rig.core.refs.front, rig.core.refs.rear)
    assert frozen == measured and frozen[0] < FOLDED - DEG(20)  # frozen where measured at the latch
    rig.tick(rig.cmd(m.Reset))
    assert rig.core.acks[0].accepted and rig.phase is Phase.IDLE
    after = rig.ticks(400)
    # not a millimetre, not a degree: tracks stopped, the flipper targets where they were frozen
    assert all(o.track_left_mps == 0.0 == o.track_right_mps for o in after)
    assert all((o.flipper_front_rad, o.flipper_rear_rad) == frozen for o in after)
    assert rig.phase is Phase.IDLE
    rig.tick(rig.cmd(m.Start))
    assert rig.core.acks[0].code is RefusalCode.NOT_ARMED  # the operator must arm again


def test_reset_is_refused_while_a_cause_persists():
    rig = Rig()
    rig.climbing()
    rig.tick(nan=True)
    assert held(rig) is HoldReason.SENSOR_NONFINITE
    rig.tick(rig.cmd(m.Reset), nan=True)
    ack = rig.core.acks[0]
    assert not ack.accepted and ack.code is RefusalCode.SENSORS_STALE and rig.phase is Phase.SAFE_HOLD


def test_releasing_control_while_climbing_holds_the_robot():
    rig = Rig()
    rig.climbing()
    rig.tick(rig.cmd(m.ReleaseControl))
    rig.tick()
    assert rig.phase is Phase.SAFE_HOLD and held(rig) is HoldReason.HEARTBEAT_LOST


# ---------------------------------------------------------------- pause, auto-disarm, manual


def test_pause_stops_the_tracks_holds_the_flippers_and_resume_returns_to_the_phase():
    rig = Rig()
    rig.climbing()
    rig.ticks(50)
    before = rig.core.refs
    rig.tick(rig.cmd(m.Pause, operator_id="observer"))  # anyone may pause
    assert rig.phase is Phase.PAUSED
    out = rig.ticks(100)
    assert all(o.track_left_mps == 0.0 == o.track_right_mps for o in out)
    assert all((o.flipper_front_rad, o.flipper_rear_rad) == before for o in out)
    rig.tick(rig.cmd(m.Resume, operator_id="observer"))
    assert rig.core.acks[0].code is RefusalCode.NOT_IN_CONTROL  # only the holder resumes
    rig.tick(rig.cmd(m.Resume))
    assert rig.phase is Phase.PITCH_UP_ASCEND
    assert rig.tick().track_left_mps == KENAF.controller.ascend_speed


def test_armed_but_not_started_disarms_after_the_auto_disarm_time():
    rig = Rig()
    rig.tick(rig.cmd(m.TakeControl))
    rig.tick(rig.cmd(m.SetStairs, incline_rad=S30.incline, pitch_m=S30.pitch, steps=S30.steps))
    rig.tick(rig.cmd(m.Arm, direction=Direction.ASCEND))
    armed_at = rig.t
    while rig.phase is Phase.ARMED:
        rig.tick()
    assert rig.phase is Phase.IDLE
    assert rig.t - armed_at == pytest.approx(KENAF.supervisor.auto_disarm, abs=DT / 2)
    assert any("auto-disarm" in e.text for e in rig.core.events)


def sp(deadman=True, speed=0.2, yaw=0.0, front=0.5, rear=0.0, operator_id=OP):
    return m.ManualSetpoint(operator_id=operator_id, session_id="s1", seq=0, deadman=deadman, speed_mps=speed, yaw_rate_radps=yaw,
                            flipper_front_rate_radps=front, flipper_rear_rate_radps=rear)


def test_manual_override_moves_only_with_a_fresh_deadman_from_the_holder():
    rig = Rig()
    rig.tick(rig.cmd(m.TakeControl))
    rig.tick(rig.cmd(m.ManualOverride, enable=True))
    assert rig.phase is Phase.MANUAL
    out = rig.tick(manual=sp())
    assert out.track_left_mps == pytest.approx(0.2) == out.track_right_mps
    # the flipper rate is clamped to max_rate and integrated from the last reference
    assert out.flipper_front_rad == pytest.approx(FOLDED - 0.0 + min(0.5, KENAF.flippers.max_rate) * DT) \
        or out.flipper_front_rad == pytest.approx(KENAF.flippers.angle_max)
    # still fresh 0.3 s later (deadman_timeout), stale one tick after: tracks stop, flippers hold
    timeout_ticks = round(KENAF.supervisor.deadman_timeout / DT)
    out = rig.ticks(timeout_ticks - 1)
    assert out[-1].track_left_mps == pytest.approx(0.2)
    stale = rig.ticks(2)
    assert stale[-1].track_left_mps == 0.0
    assert stale[-1].flipper_front_rad == stale[0].flipper_front_rad
    # deadman released: nothing moves
    assert rig.tick(manual=sp(deadman=False)).track_left_mps == 0.0
    # someone else's setpoint: nothing moves
    assert rig.tick(manual=sp(operator_id="intruder")).track_left_mps == 0.0
    rig.tick(rig.cmd(m.ManualOverride, enable=False))
    assert rig.phase is Phase.IDLE


# ---------------------------------------------------------------- what the edge reads


def test_telemetry_and_events_go_over_the_wire():
    rig = Rig()
    rig.climbing()
    rig.ticks(5)
    tel = rig.core.telemetry()
    assert wire.decode(wire.encode(tel), m.Telemetry) == tel
    assert tel.phase is Phase.PITCH_UP_ASCEND and tel.direction is Direction.ASCEND and tel.armed
    assert tel.controller == OP and tel.track_left_mps == KENAF.controller.ascend_speed
    assert rig.est.incline == pytest.approx(S30.incline)  # eq. (8) knows θs once armed
    rig.tick(rig.cmd(m.Abort))
    kinds = [e.kind for e in rig.core.events]
    assert m.EventKind.HOLD in kinds and m.EventKind.PHASE in kinds
    for e in rig.core.events:
        assert wire.decode(wire.encode(e), m.Event) == e
    tel = rig.core.telemetry()
    assert tel.supervisor is m.SupervisorState.HOLD and tel.hold_reason is HoldReason.ABORT


def test_the_heading_error_knows_theta_s_from_the_stairs_set_in_every_phase():
    # manual driving up a flight is disarmed: eq. (8) still needs θs, or the robot reports no heading there
    rig = Rig()
    assert rig.est.incline == 0.0  # no stairs: no θs
    rig.tick(rig.cmd(m.TakeControl))
    rig.tick(rig.cmd(m.SetStairs, incline_rad=S30.incline, pitch_m=S30.pitch, steps=S30.steps))
    assert rig.est.incline == pytest.approx(S30.incline)  # idle, stairs set
    rig.tick(rig.cmd(m.ManualOverride, enable=True))
    assert rig.phase is Phase.MANUAL and rig.est.incline == pytest.approx(S30.incline)
    tel = rig.core.telemetry()
    assert tel.shock_g == 0.0  # a frame has come: measured (the scripted estimate feels none)


# ---------------------------------------------------------------- control, pure


def test_pitch_down_ascend_landing_folds_back_in_line_slowly_and_the_baseline_never_leaves_it():
    from robot_agent.core import control
    from robot_agent.core import fsm
    from robot_agent.laws.common import FlipperRefs
    from robot_agent.laws.plan import plan

    c = fsm.course_for(KENAF, plan(KENAF, S30, Direction.ASCEND))
    d_f, d_r = c.plan.delta_f, c.plan.delta_r
    # before landing: the plan's pitch-down angles (eqs. 10, 12 re-derived)
    refs, _ = control.climb_targets(Phase.PITCH_DOWN_ASCEND, c, S30.incline, False, FlipperRefs(d_f, d_r),
                                    control.ControlState(), 0.0, DT)
    assert refs == (c.plan.ascend.pitch_down_front, c.plan.ascend.pitch_down_rear)
    # landing: from there toward eq. (5) at 20°/s, a third of the servo's 60°/s
    prev = FlipperRefs(c.plan.ascend.pitch_down_front, c.plan.ascend.pitch_down_rear)
    refs, _ = control.climb_targets(Phase.PITCH_DOWN_ASCEND, c, DEG(20), True, prev, control.ControlState(), 0.0, DT)
    assert refs.front - prev.front == pytest.approx(DEG(20) * DT)
    assert refs.rear - prev.rear == pytest.approx(DEG(20) * DT)
    # the baseline (no shock mitigation) keeps eq. (5) throughout
    base = fsm.course_for(KENAF, plan(KENAF, S30, Direction.ASCEND), shock_mitigation=False)
    for landing in (False, True):
        refs, _ = control.climb_targets(Phase.PITCH_DOWN_ASCEND, base, DEG(20), landing, prev,
                                        control.ControlState(), 0.0, DT)
        assert refs == (d_f, d_r)


def test_manual_command_clamps_to_the_profile():
    from robot_agent.core import control
    from robot_agent.laws.common import FlipperRefs

    tracks, refs = control.manual_command(sp(speed=5.0, yaw=0.0, front=10.0, rear=-10.0), FlipperRefs(0.0, 0.0),
                                          KENAF, DT)
    assert tracks.left == pytest.approx(KENAF.tracks.max_speed) == tracks.right
    assert refs.front == pytest.approx(KENAF.flippers.max_rate * DT) and refs.rear == pytest.approx(-refs.front)
    tracks, _ = control.manual_command(sp(speed=0.0, yaw=10.0), FlipperRefs(0.0, 0.0), KENAF, DT)
    yaw = (tracks.right - tracks.left) / KENAF.geometry.tread
    assert yaw == pytest.approx(KENAF.tracks.max_yaw_rate)  # + = left turn, clamped
    stopped, held_refs = control.manual_command(None, FlipperRefs(0.3, 0.2), KENAF, DT)
    assert stopped == (0.0, 0.0) and held_refs == (0.3, 0.2)


def test_the_edge_can_add_an_info_event_in_the_core_sequence():
    rig = Rig()
    rig.climbing()
    seqs = [e.seq for e in rig.core.events]
    rig.core.info("agent stopping")
    last = rig.core.events[-1]
    assert last.kind is m.EventKind.INFO and last.text == "agent stopping" and last.seq == max(seqs) + 1
    rig.tick()
    assert rig.core.events == []  # replaced at every step


def test_a_pause_whose_reason_changes_still_goes_on_by_itself():
    rig = Rig()
    rig.climbing()
    rig.ticks(5)
    for _ in range(5):
        rig.tick(overrun=True)  # five overruns: a loop_overrun pause
    assert rig.phase is Phase.PAUSED and rig.core.state.fsm.paused_by is m.PauseReason.LOOP_OVERRUN
    rig.ticks(5, frame_ok=False)  # then the frames stop too: the (worse) sensor gap
    assert rig.core.state.supervisor.pause is m.PauseReason.SENSOR_GAP
    rig.ticks(7)
    assert rig.phase is Phase.PITCH_UP_ASCEND
