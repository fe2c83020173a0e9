"""Acceptance: the console under Pilot against a real ``stairpilot sim`` and ``stairpilot agent``.

Both run as subprocesses on this test's own loopback port (stopped by their id);
the console's session and a separate checking client connect to that port. What
the console shows is compared with what the agent itself publishes. Every wait
is a bounded loop on a condition.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from contextlib import ExitStack

import pytest
from agent_live_helpers import Recorder
from live_stall import rerun_on_stall, scheduling_holds, stall_explains

from console.app import make_app
from shared import keys
from shared.client import StairpilotClient
from shared.discovery import wait_for_queryable, wait_for_token
from shared.messages import Direction, Event, EventKind, Heartbeat, HoldReason, Phase, RefusalCode
from shared.profiles import load_robot
from shared.proc import ChildProcess, free_port, realtime_prefix, stairpilot_argv
from shared.zenoh_config import make_config, open_session

# Real-time processes on a shared 2-core VM: CPU steal stalls them for 20-800 ms now and
# then and the supervisor rightly holds the robot. In the tests that wait on the robot at
# rest or moving, a failure while the agent announced such a hold is a live_stall.LiveStall
# (stall_explained), and they are rerun for that only (rerun_on_stall).
pytestmark = [pytest.mark.live, pytest.mark.slow]

SIZE = (120, 40)
HEARTBEAT_TIMEOUT_S = load_robot("kenaf").supervisor.heartbeat_timeout
TICK_S = 1.0 / load_robot("kenaf").supervisor.control_rate
READY_S = 60.0  # imports and a first connect on 2 busy cores
WAIT_S = 10.0


@pytest.fixture(autouse=True)
def pilot_idle_threshold(monkeypatch):
    """As in test_console_app: Pilot's idle heuristic (under 5 % CPU) never holds while zenoh
    decodes 50 Hz telemetry, so every key would cost 2 s; the tests wait on their own conditions."""
    import textual._wait

    monkeypatch.setattr(textual._wait, "SLEEP_IDLE", textual._wait.SLEEP_GRANULARITY / 2)


@pytest.fixture(autouse=True)
def state_home(tmp_path, monkeypatch):
    """The session logs go under this test's own XDG_STATE_HOME, never the user's."""
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))


class LiveRobot:
    """A simulated robot on the paper's 30°/200 mm stairs and its agent, on their own port."""

    def __init__(self, robot_id: str, log_dir) -> None:
        self.robot_id = robot_id
        self.port = free_port()
        self._stack = ExitStack()
        self.sessions = []
        self.sim = self._start("sim", "--stairs", "paper-30-200", log_dir=log_dir)
        self.sim.wait_for_line(r"ready", READY_S)  # the sim first: it holds the rendezvous port
        self.agent = self._start("agent", log_dir=log_dir)
        self.agent.wait_for_line(r"ready", READY_S)
        self.check = self.session()  # the test's own view of the robot
        self.events = Recorder(Event)  # every event the agent announces, for its scheduling holds
        self._stack.callback(self.check.declare_subscriber(keys.events(robot_id), self.events.on_sample).undeclare)
        self.settled = 0  # events before this index happened before the robot was last brought to rest
        assert wait_for_token(self.check, keys.alive(robot_id), WAIT_S)
        assert wait_for_queryable(self.check, keys.operator_command(robot_id, "abort", "op-check"), WAIT_S)

    def _start(self, what: str, *args: str, log_dir) -> ChildProcess:
        argv = realtime_prefix() + stairpilot_argv(what, "--robot-id", self.robot_id, "--zenoh-port", str(self.port), *args)
        return self._stack.enter_context(ChildProcess(argv, name=f"{what}-{self.robot_id}", log_dir=log_dir))

    def session(self):
        s = open_session(make_config(connect_ports=[self.port]))
        self.sessions.append(s)
        return s

    def client(self, operator: str) -> StairpilotClient:
        c = StairpilotClient(self.session(), self.robot_id, operator).open()
        self._stack.callback(c.close)
        deadline = time.monotonic() + WAIT_S
        while c.latest_telemetry() is None:
            assert time.monotonic() < deadline, "no telemetry from the agent"
            time.sleep(0.02)
        return c

    def stalls(self) -> list[str]:
        """The agent's scheduling holds (sensor_stale, loop_overrun) since it was last brought to rest."""
        return scheduling_holds(self.events.values()[self.settled:])

    def close(self) -> None:
        self._stack.close()  # clients, then the agent and the sim, by their ids
        for s in reversed(self.sessions):
            s.close()


def stall_explained(test):
    """A failure of ``test`` (its first argument the ``live`` robot) is a LiveStall when the agent
    held for a scheduling reason since the robot was last brought to rest (at_rest)."""

    @functools.wraps(test)
    async def run(live, *args, **kwargs):
        with stall_explains(live.stalls):
            return await test(live, *args, **kwargs)

    return run


@pytest.fixture
def live(tmp_path, request):
    robot = LiveRobot(f"live-{request.node.name[5:25].replace('_', '-')}", tmp_path / "logs")
    yield robot
    robot.close()


async def until(pilot, condition, what: str, timeout_s: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            log = "\n".join(pilot.app.screen_stack[0].query_one("#log").lines_text[-12:])
            raise AssertionError(f"not within {timeout_s} s: {what} (result line: {pilot.app.result_text!r}; "
                                 f"phase {pilot.app.view.phase}); the console's log ends:\n{log}")
        await pilot.pause(0.02)


def text_of(app, selector: str) -> str:
    return app.screen_stack[0].query_one(selector).shown_text


async def type_into(pilot, app, field: str, text: str) -> None:
    """Focus the field, empty it, and type ``text`` key by key."""
    box = app.screen_stack[0].query_one(f"#{field}")
    box.focus()
    box.value = ""
    await pilot.press(*text)


async def at_rest(live, pilot, app, tries: int = 5) -> None:
    """In control and at rest. The agent may hold for stale sensors by itself on a busy machine
    (its limit is 3 IMU periods, 15 ms), as soon as it starts; such a hold is reset here, as an
    operator would (and stairpilot demo does), a bounded number of times."""
    if not app.view.in_control:
        await pilot.press("escape", "c")
        await until(pilot, lambda: app.view.in_control, "in control")
    for _ in range(tries):
        if app.view.phase in (Phase.IDLE, Phase.COMPLETED):
            live.settled = len(live.events.items)
            return
        await pilot.press("escape", "R")
        await until(pilot, lambda: app.view.phase is not Phase.SAFE_HOLD or "reset: refused" in app.result_text,
                    "the reset answered")
    raise AssertionError(f"the robot did not come to rest: {app.view.phase}")


async def start_climb(live, pilot, app) -> None:
    """From rest: send the stairs, arm, confirm the start and see pitch-up ascend. A hold on the
    way fails the test (a LiveStall if it was a scheduling hold: then the test is rerun)."""
    arm = app.screen_stack[0].query_one("#arm")
    await at_rest(live, pilot, app)
    if not (app.sent is not None and app.sent.accepted and app.view.sent_matches_form()):
        await pilot.press("escape", "s")
        await until(pilot, lambda: "robot's answer: accepted" in text_of(app, "#preview"), "the robot's plan")
        assert "feasible to ascend" in app.result_text
    await until(pilot, lambda: not arm.disabled, "arm enabled")
    await pilot.press("a")
    await until(pilot, lambda: type(app.screen).__name__ == "StartConfirm", "the start dialog")
    assert app.screen.question == "Start ASCENT of 4 steps, 30°, 200 mm?"
    await pilot.press("enter")
    await until(pilot, lambda: app.view.phase in (Phase.PITCH_UP_ASCEND, Phase.SAFE_HOLD), "pitch-up ascend")
    assert app.view.phase is Phase.PITCH_UP_ASCEND, f"held while starting: {text_of(app, '#supervisor')}"


@rerun_on_stall
@stall_explained
async def test_abort_with_the_pitch_field_focused_then_climb_and_abort(live):
    checker = live.client("op-check")
    app = make_app(live.session(), live.robot_id, "op-live")
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: "LINK OK" in text_of(app, "#link"), "link OK")
        # abort while a text field has focus: the field keeps its text, the agent holds
        await type_into(pilot, app, "pitch", "20")
        await pilot.press("f9")
        await until(pilot, lambda: app.result_text.startswith("ABORT accepted"), "abort accepted")
        assert app.screen_stack[0].query_one("#pitch").value == "20"
        await until(pilot, lambda: checker.latest_telemetry().telemetry.hold_reason is HoldReason.ABORT,
                    "the agent holding for the abort")
        await until(pilot, lambda: "SAFE HOLD" in text_of(app, "#banner"), "SAFE HOLD shown")

        # the paper's stairs, typed: the local preview first
        await type_into(pilot, app, "pitch", "200")
        await type_into(pilot, app, "incline", "30")
        await type_into(pilot, app, "steps", "4")
        await until(pilot, lambda: "FEASIBLE to ascend" in text_of(app, "#preview"), "local preview")
        assert "local preview" in text_of(app, "#preview") and "+27.1°" in text_of(app, "#preview")

        # send, arm, confirm in the modal: pitch-up ascend on the console and in the agent
        await start_climb(live, pilot, app)
        assert "PITCH-UP ASCEND" in text_of(app, "#banner") and "PITCH-UP ASCEND" in text_of(app, "#sequence")
        assert "robot's answer: accepted" in text_of(app, "#preview")

        # abort mid-climb: SAFE HOLD on the console and in the agent's own telemetry
        await pilot.press("ctrl+x")
        await until(pilot, lambda: "SAFE HOLD" in text_of(app, "#banner"), "SAFE HOLD")
        await until(pilot, lambda: "abort" in text_of(app, "#supervisor"), "the hold's reason shown")
        await until(pilot, lambda: checker.latest_telemetry().telemetry.hold_reason is HoldReason.ABORT,
                    "the agent holding for the abort")
        t = checker.latest_telemetry().telemetry
        assert t.phase is Phase.SAFE_HOLD and t.track_left_mps == 0.0 and t.track_right_mps == 0.0


@rerun_on_stall
@stall_explained
async def test_invalid_pitch_shows_the_reason_and_arming_stays_disabled(live):
    checker = live.client("op-check")
    app = make_app(live.session(), live.robot_id, "op-live")
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: "LINK OK" in text_of(app, "#link"), "link OK")
        await at_rest(live, pilot, app)
        await type_into(pilot, app, "incline", "30")
        await type_into(pilot, app, "pitch", "500")
        await type_into(pilot, app, "steps", "4")
        await until(pilot, lambda: "L ≥ 2p" in text_of(app, "#pitch-error"), "the field's reason")
        assert "390 mm" in text_of(app, "#pitch-error")
        await until(pilot, lambda: "L >= 2p" in text_of(app, "#preview"), "the plan's reason")
        await pilot.press("escape", "s", "a")
        await pilot.pause(0.2)
        assert app.screen_stack[0].query_one("#arm").disabled and app.result_text.startswith("arm: not ready")
        t = checker.latest_telemetry().telemetry
        assert not t.armed and t.phase is not Phase.ARMED  # nothing was armed
        # the agent gives the very reason the console showed (asked by the checker, once released)
        if app.view.in_control:
            await pilot.press("c")
        await until(pilot, lambda: checker.latest_telemetry().telemetry.controller != "op-live", "control released")
        r = checker.take_control()
        assert r.accepted, r.describe()
        for _ in range(3):  # at rest first: the agent may have held for stale sensors meanwhile
            if checker.latest_telemetry().telemetry.phase is not Phase.SAFE_HOLD:
                break
            checker.reset()
            time.sleep(0.05)
        r = checker.set_stairs(math.radians(30.0), 0.5, 4)
        assert r.code is RefusalCode.INVALID_STAIRS and "L >= 2p" in r.text, r.describe()


@rerun_on_stall
@stall_explained
async def test_stopping_the_agent_makes_the_link_stale_and_disables_arming(live):
    app = make_app(live.session(), live.robot_id, "op-live", initial_form={"incline": "30", "pitch": "200",
                                                                           "steps": "4"})
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: "LINK OK" in text_of(app, "#link"), "link OK")
        await at_rest(live, pilot, app)
        await pilot.press("s")
        arm = app.screen_stack[0].query_one("#arm")
        await until(pilot, lambda: not arm.disabled, "arm enabled")
        live.agent.stop()
        t0 = time.monotonic()
        await until(pilot, lambda: "STALE" in text_of(app, "#link"), "STALE", timeout_s=3.0)
        assert time.monotonic() - t0 < 1.5  # 0.5 s limit plus a redraw, on a busy machine
        assert arm.disabled and "STALE" in text_of(app, "#banner")
        await until(pilot, lambda: "agent gone" in text_of(app, "#link"), "the agent's token gone")
        await pilot.press("a")
        await pilot.pause(0.1)
        assert "STALE" in app.result_text


@rerun_on_stall
@stall_explained
async def test_a_frozen_console_loop_holds_the_robot_within_the_heartbeat_timeout(live):
    """Issue 12: the real console's event loop blocked for 2 s (its process alive, its zenoh
    session open): its heartbeats come from that loop, so they stop, and the agent holds more than
    the timeout and at most the timeout + 2 ticks after the last beat it got (stamps on this
    machine's monotonic clock: the console's beat, the agent's hold event)."""
    beats = Recorder(Heartbeat)
    sub = live.check.declare_subscriber(keys.any_operator_heartbeat(live.robot_id), beats.on_sample)
    app = make_app(live.session(), live.robot_id, "op-frozen", initial_form={"incline": "30", "pitch": "200",
                                                                             "steps": "4"})
    try:
        async with app.run_test(size=SIZE) as pilot:
            await until(pilot, lambda: "LINK OK" in text_of(app, "#link"), "link OK")
            await start_climb(live, pilot, app)
            await pilot.pause(0.3)
            frozen_at = time.monotonic()
            time.sleep(2.0)  # this is the console's event loop: blocked, nothing of the app runs
            holds = [e for e in live.events.values() if e.kind is EventKind.HOLD and e.stamp_s > frozen_at]
            assert holds, "no hold while the console was frozen"
            hold = holds[0]
            last = [hb for _t, hb in beats.items if hb.operator_id == "op-frozen" and hb.stamp_s < hold.stamp_s][-1]
            after = hold.stamp_s - last.stamp_s
            print(f"frozen console: held {after * 1e3:.1f} ms after its last beat (timeout {HEARTBEAT_TIMEOUT_S:g} s)")
            assert hold.code == HoldReason.HEARTBEAT_LOST.value, hold.text
            assert HEARTBEAT_TIMEOUT_S < after <= HEARTBEAT_TIMEOUT_S + 2 * TICK_S + 0.005
            assert last.stamp_s <= frozen_at + 0.001  # the loop beat no more once blocked
            # the loop runs again: the console shows the hold, and it stays
            await until(pilot, lambda: app.view.phase is Phase.SAFE_HOLD, "the console shows the hold")
    finally:
        sub.undeclare()


async def test_an_observer_console_cannot_arm_but_its_abort_holds_the_robot(live):
    # not rerun: nothing here waits on the robot's motion, and an abort outranks any hold
    holder = live.client("op-main")
    beating = threading.Event()

    def beat() -> None:  # the controlling operator's loop, as a console's would be
        while not beating.wait(0.1):
            holder.beat()

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        assert holder.take_control().accepted
        app = make_app(live.session(), live.robot_id, "op-watch", observer=True,
                       initial_form={"incline": "30", "pitch": "200", "steps": "4"})
        async with app.run_test(size=SIZE) as pilot:
            await until(pilot, lambda: "op-main" in text_of(app, "#link"), "the holder shown")
            assert "OBSERVER" in text_of(app, "#link")
            for key in ("c", "s", "a"):
                await pilot.press(key)
                await pilot.pause(0.05)
                assert "observer console" in app.result_text, key
            assert app.screen_stack[0].query_one("#arm").disabled
            assert holder.latest_telemetry().telemetry.controller == "op-main"  # control never moved
            await pilot.press("f9")  # any console may abort
            await until(pilot, lambda: app.result_text.startswith("ABORT accepted"), "the observer's abort")
            await until(pilot, lambda: holder.latest_telemetry().telemetry.hold_reason is HoldReason.ABORT,
                        "the agent holding for the observer's abort")
            assert holder.arm(Direction.ASCEND).code is not RefusalCode.NONE  # held: the holder must reset first
    finally:
        beating.set()
        thread.join(timeout=2)
