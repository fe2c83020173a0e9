"""The fast simulator computes what its models say, bit for bit.

``Simulator.step`` runs the whole sensor period in one function from one read of
pymunk's state (docs/simulator.md, "Performance"). tests/sim_reference.py is the
same period as the models' own functions called in turn — the simulator as it was
written before the speed work. Both are stepped with the same commands; every
frame, every truth (contacts included) and every failure must be equal, faults and
all: a change to the model has to be made in both.
"""

from __future__ import annotations

import math

import msgspec
import pytest

from robot_agent.drivers.sim import Simulator
from robot_agent.drivers.sim import openloop as ol
from shared.messages import ActuatorCommand
from shared.profiles import load_robot, load_stairs
from sim_reference import ReferenceSimulator

ROBOT = load_robot("kenaf")


def commands(n: int, dt: float, *, descend: bool = False, turn: float = 0.3):
    """The open-loop ascent (or a descent), with the tracks made to differ so that the
    heading and lateral drift move."""
    script = ol.ascent_script(ROBOT, ol.in_line_angles(ROBOT))
    for i in range(n):
        speed, theta_f, theta_r = script(i * dt, None)  # type: ignore[arg-type]
        if descend:
            speed = -abs(speed)
        yield ActuatorCommand(seq=i, stamp_s=i * dt, track_left_mps=speed * (1.0 + turn * math.sin(i * 0.01)),
                              track_right_mps=speed, flipper_front_rad=theta_f, flipper_rear_rad=theta_r)


def as_data(x):
    """Comparable: NaN equal to NaN (a fault frame), everything else exactly."""
    return msgspec.msgpack.encode(x)


CASES = [
    # stairs, placement, noise, seed, seconds, truth every n periods (0: at the end), faults
    ("paper-30-200", "ascend", "default", 0, 40.0, 1, []),
    ("paper-45-200", "ascend", "harsh", 2, 20.0, 3, []),
    ("paper-30-300", "ascend", "none", 3, 12.0, 0, []),
    ("paper-45-200", "descend", "default", 5, 25.0, 2, []),
    ("paper-30-200", "ascend", "default", 1, 8.0, 4,
     [("imu_dropout", 3.0, 0.1), ("imu_dropout", 3.2, 0.005), ("imu_nonfinite", 5.0), ("latency", 0.02)]),
    ("paper-30-200", "ascend", "default", 7, 6.0, 1, [("imu_dropout", 2.5575, 0.1)]),  # across a noise block
]


@pytest.mark.parametrize("stairs,placement,noise,seed,seconds,truth_every,faults", CASES)
def test_the_fast_step_equals_the_models_run_one_by_one(stairs, placement, noise, seed, seconds, truth_every, faults):
    fast = Simulator(ROBOT, load_stairs(stairs), seed=seed, noise=noise)
    ref = ReferenceSimulator(ROBOT, load_stairs(stairs), seed=seed, noise=noise)
    assert as_data(fast.reset(placement=placement)) == as_data(ref.reset(placement=placement))
    for sim in (fast, ref):
        for kind, *args in faults:
            getattr(sim, "inject_" + kind)(*args)
    for i, cmd in enumerate(commands(round(seconds / fast.dt), fast.dt, descend=placement == "descend")):
        assert as_data(fast.step(cmd)) == as_data(ref.step(cmd)), f"frame {i}"
        if truth_every and i % truth_every == 0:
            assert as_data(fast.truth()) == as_data(ref.truth()), f"truth {i}"
    assert as_data(fast.truth()) == as_data(ref.truth())
    assert fast.failures() == ref.failures()
    assert fast.failure_count == len(ref.failures())
    assert fast.roll_and_heading() == (ref.truth().roll_rad, ref.truth().heading_rad)


def test_the_state_read_once_per_period_is_the_worlds_body_state():
    sim = Simulator(ROBOT, load_stairs("paper-30-200"), seed=4)
    sim.reset()
    for i, cmd in enumerate(commands(1200, sim.dt)):
        sim.step(cmd)
        if i % 97 == 0:
            st, tr = sim.world.body_state(), sim.truth()
            assert (tr.x_m, tr.z_m) == st.origin and (tr.cog_x_m, tr.cog_z_m) == st.cog
            assert (tr.flipper_front_rad, tr.flipper_rear_rad) == (st.theta_f, st.theta_r)


def test_replaying_the_physics_inputs_alone_retraces_the_physics():
    """The floor of ``stairpilot bench sim``: the belt speed and servo rates the simulator gave
    pymunk, replayed on a world reset alike, give the very same bodies."""
    sim, bare = (Simulator(ROBOT, load_stairs("paper-30-200"), seed=2) for _ in range(2))
    sim.reset()
    bare.reset()
    inputs = []
    for cmd in commands(2400, sim.dt):
        sim.step(cmd)
        inputs.append(sim.physics_inputs)
    bare.world.replay(inputs, bare.physics_steps, bare.physics_dt)
    a, b = sim.world.main, bare.world.main
    assert (a.position, a.angle, a.velocity) == (b.position, b.angle, b.velocity)
