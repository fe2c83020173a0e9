"""set_stairs off the control tick, an abort that waits for nothing, and the lean codec on the
agent's own messages (issue 15, item 4). The core stays pure: it plans itself when given no
plan, and takes a plan the edge made ahead when given one."""

from __future__ import annotations

import contextlib
import math
import threading
import time

import pytest

from agent_live_helpers import wait_until
from robot_agent.core.agent_core import AgentCore, OperatorInputs
from robot_agent.core.commands import StairsPlan, plan_stairs
from robot_agent.estimation.estimator import LEVEL_WINDOW_S
from robot_agent.node.agent_node import AgentNode
from robot_agent.node.planner import PLAN_TIMEOUT_S, StairsPlanner
from shared import keys
from shared import messages as m
from shared.client import StairpilotClient
from shared.messages import Direction, Phase
from shared.profiles import load_robot
from shared.wire import decode, encode

ROBOT = load_robot("kenaf")
OP = "op"


def set_stairs(rid: str = "s-1", incline_deg: float = 30.0, pitch_m: float = 0.2, steps: int = 4) -> m.SetStairs:
    return m.SetStairs(request_id=rid, operator_id=OP, session_id="s1", seq=2, incline_rad=math.radians(incline_deg),
                       pitch_m=pitch_m, steps=steps)


def level_frame(seq: int, t: float) -> m.SensorFrame:
    return m.SensorFrame(seq=seq, stamp_s=t, accel_mps2=(0.0, 0.0, 9.80665), gyro_radps=(0.0, 0.0, 0.0),
                         track_left_m=0.0, track_right_m=0.0, flipper_front_rad=0.5, flipper_rear_rad=0.5)


def wait_for(predicate, timeout_s: float = 10.0) -> bool:
    return wait_until(predicate, timeout_s)


# ---------------------------------------------------------------- the core with and without a plan


def core_with_control() -> AgentCore:
    core = AgentCore(ROBOT, robot_id="r")
    beat = m.Heartbeat(operator_id=OP, session_id="s1", seq=0, stamp_s=0.0)
    take = m.TakeControl(request_id="t", operator_id=OP, session_id="s1", seq=1)
    core.step(level_frame(1, 0.0), OperatorInputs(commands=(take,), heartbeats=(beat,)), 0.0)
    return core


def test_a_plan_made_ahead_gives_the_same_answer_as_planning_in_the_tick():
    cmd = set_stairs()
    inline, ahead = core_with_control(), core_with_control()
    inline.step(level_frame(2, 0.005), OperatorInputs(commands=(cmd,)), 0.005)
    planned = plan_stairs(ROBOT, cmd.incline_rad, cmd.pitch_m, cmd.steps)
    ahead.step(level_frame(2, 0.005), OperatorInputs(commands=(cmd,), plans=(planned,)), 0.005)
    assert inline.acks == ahead.acks and inline.acks[0].accepted
    assert inline.state.plans == ahead.state.plans and inline.state.stairs == ahead.state.stairs


def test_a_plan_for_other_values_is_not_used():
    cmd = set_stairs(incline_deg=30.0)
    other = plan_stairs(ROBOT, math.radians(45.0), 0.2, 4)
    core = core_with_control()
    core.step(level_frame(2, 0.005), OperatorInputs(commands=(cmd,), plans=(other,)), 0.005)
    assert core.state.stairs is not None and core.state.stairs.incline == pytest.approx(math.radians(30.0))


def test_values_that_make_no_stairs_are_refused_the_same_either_way():
    cmd = set_stairs(steps=0)
    planned = plan_stairs(ROBOT, cmd.incline_rad, cmd.pitch_m, cmd.steps)
    assert isinstance(planned, StairsPlan) and planned.stairs is None and planned.error
    a, b = core_with_control(), core_with_control()
    a.step(level_frame(2, 0.005), OperatorInputs(commands=(cmd,)), 0.005)
    b.step(level_frame(2, 0.005), OperatorInputs(commands=(cmd,), plans=(planned,)), 0.005)
    assert a.acks == b.acks and a.acks[0].code is m.RefusalCode.INVALID_STAIRS


# ---------------------------------------------------------------- the planner process


def test_the_planner_process_plans_what_the_core_would():
    lines: list[str] = []
    planner = StairsPlanner(ROBOT, say=lines.append).start()
    try:
        assert wait_for(lambda: planner.ready, 60.0)  # the worker's interpreter is up
        cmd = set_stairs()
        planner.submit(cmd)
        assert wait_for(lambda: planner.result(cmd)[0])
    finally:
        planner.close()
    assert planner.planned == 1 and planner.inline == 0, lines


def test_without_a_worker_or_past_the_timeout_the_core_plans():
    now = [0.0]
    planner = StairsPlanner(ROBOT, clock=lambda: now[0])  # never started: no worker
    cmd = set_stairs()
    planner.submit(cmd)
    assert planner.result(cmd) == (True, None) and planner.inline == 1

    class NeverDone:
        def done(self) -> bool:
            return False

        def cancel(self) -> bool:
            return True

    lines: list[str] = []
    planner = StairsPlanner(ROBOT, clock=lambda: now[0], say=lines.append)
    planner._jobs[id(cmd)] = (NeverDone(), 0.0)  # a worker that hangs
    assert planner.result(cmd) == (False, None)
    now[0] = PLAN_TIMEOUT_S
    assert planner.result(cmd) == (True, None) and "planned in the tick" in lines[0]


# ---------------------------------------------------------------- one node, in-process, over zenoh


def in_control_at_rest(node: AgentNode, client: StairpilotClient) -> None:
    """Take control; clear a hold the start-up may have caused on a loaded machine (the planner's
    interpreter starting can make the loop miss ticks, which holds loop_overrun); wait until the
    level calibration has its window of frames (an arm before it is refused)."""
    assert wait_for(lambda: client.take_control().accepted)
    assert wait_for(lambda: time.monotonic() - node.frames_since >= LEVEL_WINDOW_S + 0.2, 15.0)
    tried: list[str] = []
    assert wait_for(lambda: node.core.phase is not Phase.SAFE_HOLD or tried.append(client.reset().describe()), 10.0), \
        (node.core.state.supervisor.reason, node.core.state.supervisor.detail, tried[-3:])


@contextlib.contextmanager
def beating(client: StairpilotClient):
    """The operator's heartbeats every 0.1 s, as a console sends them, while the block runs."""
    done = threading.Event()

    def beat() -> None:
        while True:
            client.beat()
            if done.wait(0.1):
                return

    th = threading.Thread(target=beat, daemon=True)
    th.start()
    try:
        yield
    finally:
        done.set()
        th.join(2.0)


@pytest.fixture
def running_node(zenoh_pair):
    robot_session, operator_session = zenoh_pair
    node = AgentNode(robot_session, ROBOT, "speed", say=lambda line: None).open()
    stop = threading.Event()
    frames = threading.Event()
    pub = robot_session.declare_publisher(keys.sensors("speed"))

    def driver() -> None:  # a level robot at rest, 200 Hz
        k = 0
        while not frames.wait(0.005):
            k += 1
            pub.put(encode(level_frame(k, time.monotonic())))

    threads = [threading.Thread(target=node.run, args=(stop,), daemon=True),
               threading.Thread(target=driver, daemon=True)]
    for th in threads:
        th.start()
    node.frames_since = time.monotonic()  # the test's own note: when the frames began
    yield node, operator_session
    stop.set()
    frames.set()
    for th in threads:
        th.join(5.0)
    node.close()


def test_set_stairs_is_planned_off_the_tick_and_answered(running_node):
    node, peer = running_node
    assert wait_for(lambda: node.planner.ready, 60.0)
    with StairpilotClient(peer, "speed", OP) as client, beating(client):
        in_control_at_rest(node, client)
        result = client.set_stairs(math.radians(30.0), 0.2, 4)
        assert result.accepted, result.describe()
        assert result.ack.plan is not None and result.ack.plan.feasible
        assert client.arm(Direction.ASCEND).accepted  # after set_stairs, in order
    assert node.planner.planned == 1 and node.planner.inline == 0  # the core was handed the plan


def test_an_abort_during_set_stairs_is_acted_on_at_once(running_node):
    node, peer = running_node
    assert wait_for(lambda: node.planner.ready, 60.0)
    aborted = threading.Event()
    result = node.planner.result

    def slow_result(cmd):  # a plan that takes until the abort has been acted on
        return result(cmd) if aborted.is_set() else (False, None)

    node.planner.result = slow_result
    with StairpilotClient(peer, "speed", OP) as client, beating(client):
        in_control_at_rest(node, client)
        late: dict[str, object] = {}
        th = threading.Thread(target=lambda: late.setdefault("r", client.set_stairs(math.radians(30.0), 0.3, 6)))
        th.start()
        assert wait_for(lambda: node._held, 2.0)  # the set_stairs waits for its plan
        abort = client.abort()  # answered while the set_stairs is still being planned
        aborted.set()
        th.join(5.0)
    assert abort.accepted and node.urgent_steps >= 1
    stairs = late["r"]
    assert not stairs.accepted and stairs.ack.code is m.RefusalCode.NOT_IDLE  # the abort came first and won


def test_commands_after_a_set_stairs_wait_for_it_an_abort_does_not(running_node):
    node, peer = running_node
    assert wait_for(lambda: node.planner.ready, 60.0)
    with StairpilotClient(peer, "speed", OP) as client, beating(client):
        in_control_at_rest(node, client)
        results: dict[str, object] = {}

        def send(fn) -> None:
            r = fn()
            results[r.command] = r

        first = threading.Thread(target=send, args=(lambda: client.set_stairs(math.radians(30.0), 0.2, 4),))
        first.start()
        assert wait_for(lambda: node._held, 2.0)
        second = threading.Thread(target=send, args=(lambda: client.arm(Direction.ASCEND),))
        second.start()
        first.join(5.0)
        second.join(5.0)
    # the arm, sent while the set_stairs was planned, reached the core after it (an arm before
    # any stairs is refused): both accepted
    assert results["set_stairs"].accepted, results["set_stairs"].describe()
    assert results["arm"].accepted, results["arm"].describe()
    assert node.core.phase is Phase.ARMED  # the arm saw the stairs the set_stairs set


def test_the_agents_own_messages_decode_as_before():
    """encode_trusted on the node's own messages: what it sends, a strict decode accepts."""
    core = core_with_control()
    cmd = core.step(level_frame(2, 0.005), OperatorInputs(), 0.005)
    from shared.wire import encode_trusted

    for msg in (cmd, core.telemetry(), *core.events):
        assert decode(encode_trusted(msg), type(msg)) == msg
