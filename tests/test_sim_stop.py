"""A stop acts when it arrives: Simulator.command_now and the driver node that uses it.

A motor driver acts on a command when it comes, not at the next sensor sample. The
simulator takes a command given ``at_s`` into a period from the next physics step;
the driver node wakes on every actuator payload and gives a stop of moving tracks to
the simulator at once (docs/simulator.md, "Driver node")."""

from __future__ import annotations

import threading
import time

import msgspec
import pytest

from robot_agent.drivers.sim import Simulator
from robot_agent.drivers.sim import openloop as ol
from robot_agent.drivers.sim.node import run_node
from shared import keys
from shared.messages import ActuatorCommand
from shared.profiles import load_robot, load_stairs
from shared.security.hwlink import ActuatorSigner
from shared.wire import encode

ROBOT = load_robot("kenaf")
STAIRS = load_stairs("paper-30-200")
IN_LINE = ol.in_line_angles(ROBOT)


def drive(speed: float, seq: int = 0) -> ActuatorCommand:
    return ActuatorCommand(seq=seq, stamp_s=0.0, track_left_mps=speed, track_right_mps=speed,
                           flipper_front_rad=IN_LINE[0], flipper_rear_rad=IN_LINE[1])


def moving_sim(seed: int = 1) -> Simulator:
    sim = Simulator(ROBOT, STAIRS, seed=seed)
    sim.reset(flipper_rad=IN_LINE, gap_m=1.0)
    go = drive(0.05)
    for _ in range(200):  # 1 s: the belts at speed on the floor
        sim.step(go)
    return sim


def test_a_command_at_the_start_of_a_period_is_the_same_as_one_at_its_step():
    a, b = moving_sim(), moving_sim()
    stop = drive(0.0)
    b.command_now(stop, 0.0)
    assert msgspec.msgpack.encode(a.step(stop)) == msgspec.msgpack.encode(b.step(stop))
    assert a.truth() == b.truth()


@pytest.mark.parametrize("fraction", [0.4, 0.7, 0.95])
def test_a_stop_during_a_period_acts_from_the_next_physics_step(fraction):
    late, now, early = moving_sim(), moving_sim(), moving_sim()
    stop = drive(0.0)
    before = late.truth().belt_travel_m
    late.step(drive(0.05))  # the stop waits for the next period
    now.command_now(stop, fraction * now.dt)
    now.step(stop)
    early.step(stop)  # the stop from the period's start
    travel = [s.truth().belt_travel_m - before for s in (late, now, early)]
    assert travel[0] > travel[1] > travel[2]  # part of the period at speed, the rest slowing
    steps_at_speed = int(fraction * now.physics_steps + 1e-9)
    part = steps_at_speed / now.physics_steps
    expected = part * travel[0] + (1 - part) * travel[2]  # at speed, then as a stop from the start
    assert travel[1] == pytest.approx(expected, rel=1e-9)


def test_command_now_refuses_a_time_outside_the_period():
    sim = moving_sim()
    for at in (-0.001, sim.dt, float("nan")):
        with pytest.raises(ValueError, match="at_s"):
            sim.command_now(drive(0.0), at)


def test_the_driver_node_applies_a_stop_when_it_arrives(zenoh_pair):
    robot_session, agent_session = zenoh_pair
    sim = Simulator(ROBOT, STAIRS, seed=2)
    first = sim.reset(flipper_rad=IN_LINE, gap_m=1.0)
    applied: list[tuple[float, float]] = []
    command_now = sim.command_now

    def spy(cmd: ActuatorCommand, at_s: float) -> None:
        applied.append((time.perf_counter(), at_s))
        command_now(cmd, at_s)

    sim.command_now = spy  # type: ignore[method-assign]
    stop = threading.Event()
    report: list = []
    node = threading.Thread(target=lambda: report.append(run_node(robot_session, sim, "stopper", first, stop)),
                            daemon=True)
    node.start()
    # as the agent: a pairing token, and every command signed with its key, seq rising
    signer = ActuatorSigner("stopper")
    token = agent_session.liveliness().declare_token(signer.token_key)
    pub = agent_session.declare_publisher(keys.actuators("stopper"))
    seq = 0

    def put(cmd: ActuatorCommand) -> None:
        payload = encode(cmd)
        pub.put(payload, attachment=signer.sign(payload))

    try:
        deadline = time.monotonic() + 10.0
        while sim.truth().belt_speed_mps < 0.04 and time.monotonic() < deadline:  # an agent driving at 200 Hz
            seq += 1
            put(drive(0.05, seq))
            time.sleep(0.005)
        assert sim.truth().belt_speed_mps >= 0.04
        sent = time.perf_counter()
        put(drive(0.0, seq + 1))
        deadline = time.monotonic() + 2.0
        while not applied and time.monotonic() < deadline:
            time.sleep(0.0005)
    finally:
        stop.set()
        node.join(5.0)
        token.undeclare()
    assert applied, "the stop was not applied on arrival"
    at, at_s = applied[0]
    assert 0.0 <= at_s < sim.dt
    assert at - sent < sim.dt  # on arrival, not held for a whole period (loopback: well under 1 ms)
    assert report and report[0].counts["stops_on_arrival"] >= 1
