"""Frames that are not the driver's stream (robot_agent/node/sensor_guard.py), the supervisor's
hold on them, and one node in-process over zenoh: a future-stamped forged frame holds at once,
the flippers stay at the last trusted measurement, and normal frames let a reset through."""

from __future__ import annotations

import math
import time

import pytest
from live_stall import SCHEDULING_HOLDS, LiveStall, rerun_on_stall

from robot_agent.core.supervisor import (
    SupervisorInputs,
    SupervisorLimits,
    SupervisorState,
    request_reset,
    reset_refusal,
    supervise,
)
from robot_agent.node.agent_node import AgentNode
from robot_agent.node.sensor_guard import HOLDOFF_S, LEAD_PERIODS, REANCHOR_S, SensorStreamGuard
from shared import keys
from shared import messages as m
from shared.messages import HoldReason, RefusalCode
from shared.profiles import load_robot
from shared.wire import encode
from agent_live_helpers import wait_until

ROBOT = load_robot("kenaf")
RATE = ROBOT.imu.rate
P = 1.0 / RATE  # one IMU period (s)
LIMITS = SupervisorLimits.from_profile(ROBOT)


def frame(seq: int, stamp: float, flippers: float = 0.5, pitch_accel: float = 0.0) -> m.SensorFrame:
    return m.SensorFrame(seq=seq, stamp_s=stamp, accel_mps2=(pitch_accel, 0.0, 9.80665), gyro_radps=(0.0, 0.0, 0.0),
                         track_left_m=0.0, track_right_m=0.0, flipper_front_rad=flippers, flipper_rear_rad=flippers)


# ---------------------------------------------------------------- the guard


def test_a_steady_stream_with_jitter_and_bursts_is_trusted():
    g = SensorStreamGuard(RATE)
    t = 100.0
    for k in range(200):  # arrival jitter of ±2 ms around each stamp
        assert g.admit(frame(k, 5.0 + k * P), t + k * P + (0.002 if k % 2 else -0.002)).trusted
    # a stall, then the backlog in one burst: late arrivals are never refused
    for k in range(200, 260):
        assert g.admit(frame(k, 5.0 + k * P), t + 260 * P + 0.1 + (k - 200) * 1e-5).trusted
    assert g.refused == 0 and g.untrusted(t + 2.0) == ""


def test_a_frame_that_goes_back_is_refused_and_changes_no_reference():
    g = SensorStreamGuard(RATE)
    assert g.admit(frame(10, 1.0), 50.0).trusted
    for bad in (frame(10, 1.005), frame(11, 1.0), frame(9, 0.9)):
        v = g.admit(bad, 50.005)
        assert not v.trusted and "goes back" in v.why
    assert g.admit(frame(11, 1.005), 50.005).trusted  # the stream goes on where it was
    assert g.refused == 3


def test_a_frame_stamped_ahead_of_its_arrival_is_refused():
    g = SensorStreamGuard(RATE)
    assert g.admit(frame(1, 1.0), 50.0).trusted
    v = g.admit(frame(2, 11.0), 50.005)  # 10 s in the future
    assert not v.trusted and "runs ahead" in v.why
    ok_lead = (LEAD_PERIODS - 0.5) * P  # just within the limit: taken
    assert g.admit(frame(2, 1.0 + P + ok_lead), 50.0 + P).trusted
    over = (LEAD_PERIODS + 0.5) * P  # beyond it, judged against the last trusted frame: refused
    assert not g.admit(frame(3, 1.0 + 2 * P + ok_lead + over), 50.0 + 2 * P).trusted


def test_a_second_stream_beside_the_drivers_shows_at_once():
    # a forger creeping ahead within the limit, frame by frame, makes the driver's next frame go back
    g = SensorStreamGuard(RATE)
    assert g.admit(frame(1, 1.0), 50.0).trusted
    assert g.admit(frame(2, 1.0 + 3 * P), 50.001).trusted  # forged, 3 periods ahead: within the limit
    v = g.admit(frame(2, 1.0 + P), 50.0 + P)  # the driver's own next frame
    assert not v.trusted and "goes back" in v.why


def test_the_cause_persists_for_the_holdoff_after_the_last_refused_frame():
    g = SensorStreamGuard(RATE)
    g.admit(frame(1, 1.0), 50.0)
    g.admit(frame(2, 99.0), 50.005)
    assert "runs ahead" in g.untrusted(50.005) and "1 sensor frame" in g.untrusted(50.005)
    assert g.untrusted(50.005 + HOLDOFF_S) != ""
    assert g.untrusted(50.005 + HOLDOFF_S + 0.01) == ""


def test_after_a_silence_a_restarted_driver_starts_a_new_stream():
    g = SensorStreamGuard(RATE)
    g.admit(frame(500, 30.0), 50.0)
    assert not g.admit(frame(0, 0.0), 50.5).trusted  # counts from 0 again: goes back
    v = g.admit(frame(1, 0.005), 50.0 + REANCHOR_S + 0.01)  # nothing trusted for REANCHOR_S
    assert v.trusted and v.new_stream
    assert g.admit(frame(2, 0.010), 50.0 + REANCHOR_S + 0.015).trusted
    assert g.new_streams == 1


def test_a_nonfinite_stamp_is_passed_on_for_the_supervisor():
    g = SensorStreamGuard(RATE)
    g.admit(frame(1, 1.0), 50.0)
    assert g.admit(frame(2, math.nan), 50.005).trusted
    assert g.admit(frame(2, 1.005), 50.005).trusted  # it anchored nothing


# ---------------------------------------------------------------- the supervisor


def inputs(t: float, untrusted: str = "", flipper: float = 0.3) -> SupervisorInputs:
    return SupervisorInputs(t_s=t, newest_frame_t_s=t, flipper_front_meas_rad=flipper, flipper_rear_meas_rad=flipper,
                            untrusted_sensor=untrusted)


def test_untrusted_frames_hold_at_once_and_refuse_a_reset_until_they_stop():
    s = supervise(SupervisorState(), inputs(0.0), LIMITS)
    assert not s.holding
    s = supervise(s, inputs(0.005, "1 sensor frame(s) refused; the last runs ahead"), LIMITS)
    assert s.holding and s.reason is HoldReason.UNTRUSTED_SENSOR_STREAM and "runs ahead" in s.detail
    assert (s.frozen_flipper_front_rad, s.frozen_flipper_rear_rad) == (0.3, 0.3)
    code, text = reset_refusal(s, inputs(0.01, "still"), LIMITS)
    assert code is RefusalCode.SENSORS_STALE and "untrusted_sensor_stream" in text
    s2, accepted, _ = request_reset(s, inputs(0.01, "still"), LIMITS)
    assert not accepted and s2 is s
    _, accepted, _ = request_reset(s, inputs(0.3), LIMITS)
    assert accepted


def test_untrusted_frames_rank_just_below_abort():
    order = list(HoldReason)
    assert order.index(HoldReason.UNTRUSTED_SENSOR_STREAM) == order.index(HoldReason.ABORT) + 1


# ---------------------------------------------------------------- one node, in-process, over zenoh


@pytest.fixture
def node_and_peer(zenoh_pair):
    robot_session, operator_session = zenoh_pair
    node = AgentNode(robot_session, ROBOT, "guard", say=lambda line: None).open()
    yield node, operator_session
    node.close()


@pytest.mark.live
@rerun_on_stall
def test_a_future_stamped_frame_holds_and_the_flippers_stay_at_the_trusted_measurement(node_and_peer):
    node, peer = node_and_peer
    pub = peer.declare_publisher(keys.sensors("guard"))
    trusted_flippers = 0.5

    def send(f: m.SensorFrame) -> None:
        n = node.counts.sensor_frames + node.counts.sensor_untrusted
        pub.put(encode(f))
        assert wait_until(lambda: len(node._sensors._items) >= 1)
        node.step(time.monotonic())
        assert node.counts.sensor_frames + node.counts.sensor_untrusted == n + 1

    t0 = time.monotonic()
    seq = 0
    while time.monotonic() - t0 < 0.3:  # real frames, paced and stamped like a driver's (its clock)
        seq += 1
        send(frame(seq, 10.0 + (time.monotonic() - t0), trusted_flippers))
        time.sleep(P)
    if (reason := node.core.state.supervisor.reason).value in SCHEDULING_HOLDS:  # this loop went unscheduled
        raise LiveStall(f"the test's own 200 Hz loop was descheduled: the agent held {reason.value}")
    assert reason is HoldReason.NONE
    # the forgery: 10 s in the future, flippers at 1.5 rad, the robot "pitched up"
    send(frame(seq + 1, 10.0 + (time.monotonic() - t0) + 10.0, 1.5, pitch_accel=5.0))
    sup = node.core.state.supervisor
    assert sup.holding and sup.reason is HoldReason.UNTRUSTED_SENSOR_STREAM
    cmd = node.core.refs
    assert abs(cmd.front - trusted_flippers) < math.radians(1) and abs(cmd.rear - trusted_flippers) < math.radians(1)
    assert node.core.estimate.flipper_front_rad == trusted_flippers  # the forged frame never reached it
    assert node.counts.sensor_untrusted == 1
