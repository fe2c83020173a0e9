"""The console app under Textual's Pilot against a robot side written here (real zenoh on loopback).

The robot side answers every command query with an Ack the test decides and
publishes telemetry the test sets, so each UI path is checked quickly and
exactly; tests/test_console_live.py runs the same console against the real
agent and simulator. Every wait is a bounded loop on a condition.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from dataclasses import dataclass, field

import pytest
import zenoh

from console.app import make_app
from console.journal import read_records
from console.manual import Deadman, ManualDrive, ManualRates
from robot_agent.laws.plan import merged_preview, plan
from console import format as fmt
from shared import keys
from shared.messages import (
    Abort,
    Ack,
    Arm,
    ArmMode,
    Direction,
    Disarm,
    Event,
    EventKind,
    Heartbeat,
    HoldReason,
    ManualSetpoint,
    Phase,
    PlanPreview,
    RefusalCode,
    SetStairs,
    Start,
    SupervisorState,
    TakeControl,
    Telemetry,
)
from shared.profiles import ProfileError, load_robot, stairs_from_values
from shared.wire import decode, decode_command, encode

pytestmark = pytest.mark.live

ROBOT = "fake-1"
ME = "op-a"
WAIT_S = 5.0
SIZE = (120, 40)


def agent_preview(cmd: SetStairs) -> PlanPreview | None:
    """The preview the agent's Ack carries for these stairs: Kenaf's plan of both directions."""
    try:
        stairs = stairs_from_values(math.degrees(cmd.incline_rad), cmd.pitch_m * 1000.0, cmd.steps)
    except ProfileError:
        return None
    kenaf = load_robot("kenaf")
    return merged_preview(plan(kenaf, stairs, Direction.ASCEND), plan(kenaf, stairs, Direction.DESCEND))


def telemetry(**kw) -> Telemetry:
    fields = dict(robot_id=ROBOT, seq=1, stamp_s=1.0, phase=Phase.IDLE, direction=None, armed=False, manual=False,
                  pitch_rad=0.0, roll_rad=0.0, heading_error_rad=None, flipper_front_rad=0.0, flipper_rear_rad=0.0,
                  flipper_front_ref_rad=0.0, flipper_rear_ref_rad=0.0, track_left_mps=0.0, track_right_mps=0.0,
                  distance_m=0.0, steps_passed=0, supervisor=SupervisorState.OK, hold_reason=HoldReason.NONE,
                  controller=ME, link_age_s=0.005)
    fields.update(kw)
    return Telemetry(**fields)


@dataclass
class FakeRobot:
    """Command queryable + liveliness token + telemetry at 50 Hz from a thread, all on ``session``."""

    session: zenoh.Session
    state: Telemetry = field(default_factory=telemetry)
    received: list = field(default_factory=list)
    refuse: dict = field(default_factory=dict)  # command tag -> (code, text)
    after: dict = field(default_factory=dict)  # command tag -> the state once it is accepted
    publishing: threading.Event = field(default_factory=threading.Event)

    def __post_init__(self) -> None:
        s = self.session
        self._queryable = s.declare_queryable(keys.any_operator_command(ROBOT), self._on_query, complete=True)
        self._token = s.liveliness().declare_token(keys.alive(ROBOT))
        self._pub = s.declare_publisher(keys.telemetry(ROBOT))
        self._events = s.declare_publisher(keys.events(ROBOT))
        self._event_seq = 0
        self.beats: list[Heartbeat] = []
        self.setpoints: list[ManualSetpoint] = []
        self._subs = [
            s.declare_subscriber(keys.any_operator_heartbeat(ROBOT),
                                 lambda x: self.beats.append(decode(x.payload, Heartbeat))),
            s.declare_subscriber(keys.any_operator_manual(ROBOT),
                                 lambda x: self.setpoints.append(decode(x.payload, ManualSetpoint))),
        ]
        self._stop = threading.Event()
        self.publishing.set()
        self._thread = threading.Thread(target=self._publish, daemon=True)
        self._thread.start()

    def _publish(self) -> None:
        seq = 0
        while not self._stop.wait(0.02):
            if self.publishing.is_set():
                seq += 1
                self._pub.put(encode(Telemetry(**{**{f: getattr(self.state, f) for f in self.state.__struct_fields__},
                                                  "seq": seq})))

    def _on_query(self, query: zenoh.Query) -> None:
        cmd = decode_command(query.payload)
        self.received.append(cmd)
        tag = type(cmd).__struct_config__.tag
        code, text = self.refuse.get(tag, (RefusalCode.NONE, f"{tag} done"))
        plan = agent_preview(cmd) if isinstance(cmd, SetStairs) else None
        ack = Ack(request_id=cmd.request_id, command=tag, accepted=code is RefusalCode.NONE, code=code, text=text,
                  plan=plan)
        if ack.accepted and tag in self.after:
            self.state = self.after[tag]
        with query:
            query.reply(query.key_expr, encode(ack))

    def event(self, kind: EventKind, text: str, code: str = "") -> None:
        """Publish one event of the agent's, in the current phase."""
        self._event_seq += 1
        self._events.put(encode(Event(robot_id=ROBOT, seq=self._event_seq, stamp_s=2.0, kind=kind,
                                      phase=self.state.phase, text=text, code=code)))

    def of(self, cls: type) -> list:
        return [c for c in self.received if isinstance(c, cls)]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for e in (*self._subs, self._pub, self._events, self._queryable, self._token):
            e.undeclare()


@pytest.fixture(autouse=True)
def pilot_idle_threshold(monkeypatch):
    """Pilot's press() waits (up to 2 s a key) for the process to look idle: under 5 % CPU.
    Zenoh threads decoding 50 Hz telemetry keep it busier than that, so every key took
    the full 2 s. Every test here waits on its own conditions (until()), so only the
    heuristic's threshold is raised: idle = under half a core."""
    import textual._wait

    monkeypatch.setattr(textual._wait, "SLEEP_IDLE", textual._wait.SLEEP_GRANULARITY / 2)


@pytest.fixture(autouse=True)
def state_home(tmp_path, monkeypatch):
    """The session logs go under this test's own XDG_STATE_HOME, never the user's."""
    home = tmp_path / "state"
    monkeypatch.setenv("XDG_STATE_HOME", str(home))
    return home


@pytest.fixture
def robot(zenoh_pair):
    fake = FakeRobot(zenoh_pair[0])
    yield fake
    fake.close()


async def until(pilot, condition, what: str, timeout_s: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout_s} s: {what} (result line: {pilot.app.result_text!r})")
        await pilot.pause(0.02)


def app_on(zenoh_pair, **kw):
    return make_app(zenoh_pair[1], kw.pop("robot_id", None), kw.pop("operator", ME), **kw)


def text_of(app, selector: str) -> str:
    return app.screen_stack[0].query_one(selector).shown_text


async def test_the_only_robot_alive_is_selected_and_its_link_shown(zenoh_pair, robot):
    app = app_on(zenoh_pair)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: "LINK OK" in text_of(app, "#link"), "link OK")
        assert ROBOT in text_of(app, "#link") and "you (op-a)" in text_of(app, "#link")
        assert text_of(app, "#banner") == "IDLE"
        assert fmt.OPEN_LOOPBACK_TEXT not in text_of(app, "#link")  # a secured link says nothing


async def test_an_open_loopback_link_says_anyone_on_this_machine_may_command(zenoh_pair, robot):
    app = app_on(zenoh_pair, open_loopback=True)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: "LINK OK" in text_of(app, "#link"), "link OK")
        assert "open loopback: anyone on this machine may command" in text_of(app, "#link")


async def test_abort_key_works_while_the_pitch_field_has_focus(zenoh_pair, robot):
    app = app_on(zenoh_pair)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        pitch = app.screen_stack[0].query_one("#pitch")
        pitch.focus()
        await pilot.press("2", "0")
        assert pitch.value == "20" and app.focused is pitch  # the field took the printable keys
        await pilot.press("f9")
        await until(pilot, lambda: robot.of(Abort), "an Abort query")
        assert robot.of(Abort)[0].operator_id == ME
        await until(pilot, lambda: app.result_text.startswith("ABORT accepted"), "the abort's Ack shown")
        await pilot.press("ctrl+x")  # the second abort key, still in the field
        await until(pilot, lambda: len(robot.of(Abort)) == 2, "a second Abort")
        assert pitch.value == "20"  # ctrl+x did not cut the text: abort came first


async def test_invalid_pitch_shows_why_next_to_the_field_and_arming_stays_disabled(zenoh_pair, robot):
    app = app_on(zenoh_pair)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        main = app.screen_stack[0]
        for name, value in (("incline", "30"), ("pitch", "500"), ("steps", "4")):
            main.query_one(f"#{name}").focus()
            await pilot.press(*value)
        await pilot.pause(0.1)
        assert "390 mm" in text_of(app, "#pitch-error") and "L ≥ 2p" in text_of(app, "#pitch-error")
        assert main.query_one("#pitch").has_class("-invalid")
        preview = text_of(app, "#preview")  # the plan's own reasons, though the field already refused
        assert "REFUSED to ascend" in preview and "L >= 2p" in preview and "local preview" in preview
        assert main.query_one("#arm").disabled
        await pilot.press("enter")  # Enter in a field sends the stairs: refused here, nothing sent
        await pilot.pause(0.1)
        assert "390 mm" in app.result_text and not robot.of(SetStairs)
        await pilot.press("escape", "a")
        await pilot.pause(0.1)
        assert app.result_text.startswith("arm: not ready") and not robot.of(Arm)


async def test_stale_telemetry_is_loud_and_disables_arming(zenoh_pair, robot):
    app = app_on(zenoh_pair, initial_form={"incline": "30", "pitch": "200", "steps": "4"})
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        await pilot.press("s")
        await until(pilot, lambda: app.sent is not None and app.sent.accepted, "stairs accepted")
        arm = app.screen_stack[0].query_one("#arm")
        await until(pilot, lambda: not arm.disabled, "arm enabled with a fresh link")
        robot.publishing.clear()
        t0 = time.monotonic()
        await until(pilot, lambda: "STALE" in text_of(app, "#link"), "STALE", timeout_s=2.0)
        assert time.monotonic() - t0 < 1.0 + 0.25  # 0.5 s limit plus refresh and scheduling slack
        assert "STALE" in text_of(app, "#banner") and arm.disabled
        assert app.screen_stack[0].query_one("#link").has_class("-stale")
        await pilot.press("a")
        await pilot.pause(0.1)
        assert "STALE" in app.result_text and not robot.of(Arm)
        robot.publishing.set()
        await until(pilot, lambda: not arm.disabled, "arm enabled again once telemetry is fresh")


async def test_arm_then_confirm_start_in_the_modal(zenoh_pair, robot):
    app = app_on(zenoh_pair, initial_form={"incline": "30", "pitch": "200", "steps": "4"})
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        await pilot.press("s")
        await until(pilot, lambda: app.sent is not None, "stairs answered")
        robot.after["arm"] = telemetry(phase=Phase.ARMED)
        await pilot.press("a")
        await until(pilot, lambda: app.screen.__class__.__name__ == "StartConfirm", "the confirm modal")
        assert app.screen.question == "Start ASCENT of 4 steps, 30°, 200 mm?"
        assert not robot.of(Start)
        await pilot.press("enter")
        await until(pilot, lambda: robot.of(Start), "a Start query")
        assert robot.of(Arm)[0].direction.value == "ascend"


async def test_after_a_hold_on_the_flight_g_arms_continue_and_the_start_is_confirmed(zenoh_pair, robot):
    robot.state = telemetry(pitch_rad=0.52, recovery=[ArmMode.CONTINUE, ArmMode.RETREAT],
                            hint="on the flight (pitch +29.8°): arm continue or retreat")
    app = app_on(zenoh_pair)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        assert "[g] continue · [b] retreat" in text_of(app, "SupervisorPanel")
        await pilot.press("a")  # a climb from a landing: the console's own pre-arm checks refuse (not level)
        await pilot.pause(0.05)
        assert "not level" in app.result_text and not robot.of(Arm)
        robot.after["arm"] = telemetry(phase=Phase.ARMED, direction=Direction.ASCEND, pitch_rad=0.52)
        await pilot.press("g")
        await until(pilot, lambda: app.screen.__class__.__name__ == "StartConfirm", "the confirm modal")
        (arm,) = robot.of(Arm)
        assert arm.mode is ArmMode.CONTINUE and arm.direction is None
        await pilot.press("enter")
        await until(pilot, lambda: robot.of(Start), "a Start query")


async def test_retreat_is_refused_here_when_the_robot_offers_none(zenoh_pair, robot):
    app = app_on(zenoh_pair)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        await pilot.press("b")
        await pilot.pause(0.05)
        assert "offers no retreat" in app.result_text and robot.received == []


async def test_cancel_in_the_modal_sends_no_start_and_says_the_robot_stays_armed(zenoh_pair, robot):
    app = app_on(zenoh_pair, initial_form={"incline": "30", "pitch": "200", "steps": "4"})
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        await pilot.press("s")
        await until(pilot, lambda: app.sent is not None, "stairs answered")
        robot.after["arm"] = telemetry(phase=Phase.ARMED)
        await pilot.press("a")
        await until(pilot, lambda: app.screen.__class__.__name__ == "StartConfirm", "the confirm modal")
        await until(pilot, lambda: app.view.phase is Phase.ARMED, "armed telemetry")
        await pilot.press("escape")
        await pilot.pause(0.1)
        assert "stays ARMED" in app.result_text and not robot.of(Start)


async def test_a_refusal_shows_the_agents_reason_on_the_result_line(zenoh_pair, robot):
    robot.refuse["take_control"] = (RefusalCode.CONTROL_HELD, "control is held by 'op-b'")
    robot.state = telemetry(controller="op-b")
    app = app_on(zenoh_pair)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        await pilot.press("c")
        await until(pilot, lambda: "refused" in app.result_text, "the refusal")
        assert "control_held" in app.result_text and "op-b" in app.result_text
        log = app.screen_stack[0].query_one("#log").lines_text
        assert any("control is held by 'op-b'" in line for line in log)


async def test_observer_cannot_take_control_or_arm_but_can_abort(zenoh_pair, robot):
    robot.state = telemetry(controller="op-main")
    app = app_on(zenoh_pair, operator="op-watch", observer=True,
                 initial_form={"incline": "30", "pitch": "200", "steps": "4"})
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        assert "OBSERVER" in text_of(app, "#link")
        for key in ("c", "s", "a"):
            await pilot.press(key)
            await pilot.pause(0.05)
            assert "observer console" in app.result_text, key
        assert app.screen_stack[0].query_one("#arm").disabled
        await pilot.press("f9")
        await until(pilot, lambda: robot.of(Abort), "the observer's abort")
        assert not robot.of(TakeControl) and not robot.of(Arm) and not robot.of(SetStairs)
        assert not [b for b in robot.beats if b.operator_id == "op-watch"]  # an observer never beats


async def test_heartbeat_comes_from_the_console_loop(zenoh_pair, robot):
    app = app_on(zenoh_pair)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: len(robot.beats) >= 5, "five heartbeats")
        seqs = [b.seq for b in robot.beats]
        assert seqs == sorted(seqs) and robot.beats[0].operator_id == ME


async def test_abort_from_the_help_screen_returns_to_the_main_view(zenoh_pair, robot):
    app = app_on(zenoh_pair)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        await pilot.press("question_mark")
        await until(pilot, lambda: app.screen.__class__.__name__ == "HelpScreen", "help")
        await pilot.press("f9")
        await until(pilot, lambda: robot.of(Abort), "abort from help")
        assert app.screen is app.screen_stack[0]


async def test_manual_drive_sends_the_deadman_only_while_keys_repeat(zenoh_pair, robot):
    robot.state = telemetry(phase=Phase.MANUAL, manual=True)
    app = app_on(zenoh_pair)
    # a first hold long enough that the panel is surely read while it lasts, however slow the press
    app.manual = ManualDrive(ManualRates.for_robot(app.robot), Deadman(hold_s=0.3, first_hold_s=3.0))
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.phase is Phase.MANUAL, "manual telemetry")
        await pilot.press("up")
        await until(pilot, lambda: any(s.deadman and s.speed_mps > 0 for s in robot.setpoints), "a held setpoint")
        await until(pilot, lambda: "DEADMAN HELD" in text_of(app, "#manual"), "the panel says held")
        n = len(robot.setpoints)
        await until(pilot, lambda: any(not s.deadman for s in robot.setpoints[n:]), "the deadman released")
        await until(pilot, lambda: "released" in text_of(app, "#manual"), "the panel says released")
        released = [s for s in robot.setpoints[n:] if not s.deadman][0]
        assert released.speed_mps == 0.0 and released.operator_id == ME


async def test_keys_in_the_wrong_state_each_get_one_message(zenoh_pair, robot):
    app = app_on(zenoh_pair)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        for key, words in (("R", "not in SAFE HOLD"), ("r", "not PAUSED"), ("p", "not climbing"),
                           ("up", "manual override is off"), ("s", "form has errors")):
            await pilot.press(key)
            await pilot.pause(0.05)
            assert words in app.result_text, key
        assert robot.received == []


async def test_a_robot_that_is_not_there_is_shown_waiting_and_commands_say_no_reply(zenoh_pair):
    app = app_on(zenoh_pair, robot_id="ghost-9")
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause(0.2)
        assert "ghost-9" in text_of(app, "#link") and "not alive" in text_of(app, "#link")
        await pilot.press("f9")
        await until(pilot, lambda: "ABORT NOT CONFIRMED" in app.result_text, "the abort's failure shown")
        assert "no_reply" in app.result_text
        await asyncio.sleep(0)


async def test_enter_in_a_field_sends_the_stairs_and_gives_the_keys_back_to_the_screen(zenoh_pair, robot):
    app = app_on(zenoh_pair, initial_form={"incline": "30", "pitch": "", "steps": "4"})
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        pitch = app.screen_stack[0].query_one("#pitch")
        pitch.focus()
        await pilot.press("2", "0", "0", "enter")
        await until(pilot, lambda: robot.of(SetStairs), "the stairs sent on Enter")
        assert app.focused is None  # the form let go of the keys
        robot.after["arm"] = telemetry(phase=Phase.ARMED)
        await until(pilot, lambda: app.sent is not None and app.sent.accepted, "stairs accepted")
        await until(pilot, lambda: not app.screen_stack[0].query_one("#arm").disabled, "arm enabled")
        await pilot.press("a")  # a command now, not text in the pitch field
        await until(pilot, lambda: robot.of(Arm), "the Arm query")
        assert pitch.value == "200"


async def test_every_event_of_the_session_is_in_its_json_lines_file_after_quitting(zenoh_pair, robot, state_home):
    app = app_on(zenoh_pair)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        robot.event(EventKind.PHASE, "normal_climbing_up → paused: paused by op-b")
        robot.event(EventKind.HOLD, "safe hold: abort (operator abort by op-b)", "abort")
        log = app.screen_stack[0].query_one("#log")
        await until(pilot, lambda: any("by op-b)" in line for line in log.lines_text), "the hold event logged")
        await pilot.press("f9")
        await until(pilot, lambda: app.result_text.startswith("ABORT accepted"), "our abort accepted")
        await pilot.press("ctrl+q")
    files = list((state_home / "stairpilot" / "console").glob("*.jsonl"))
    assert len(files) == 1
    records = list(read_records(files[0]))
    assert records[0]["record"] == "session" and records[0]["operator"] == ME and records[-1]["record"] == "end"
    texts = [r["text"] for r in records[1:-1]]
    events = [r["event"] for r in records if "event" in r]
    assert [e["text"] for e in events] == ["normal_climbing_up → paused: paused by op-b",
                                           "safe hold: abort (operator abort by op-b)"]
    # our own abort names us, sent and accepted
    assert any("ABORT: sent by you (op-a)" in t for t in texts)
    assert any("console    ABORT accepted (sent by you, op-a)" in t for t in texts)


async def test_the_log_filters_housekeeping_out_and_its_own_screen_scrolls_everything(zenoh_pair, robot):
    app = app_on(zenoh_pair)
    async with app.run_test(size=SIZE) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        for k in range(30):
            robot.event(EventKind.INFO, f"housekeeping {k}")
        robot.event(EventKind.PHASE, "idle → armed: armed to ascend")
        log = app.screen_stack[0].query_one("#log")
        await until(pilot, lambda: any("armed to ascend" in line for line in log.lines_text), "events logged")
        await pilot.pause(0.1)
        shown = [str(line.text) for line in log.lines]  # what the log draws (one strip per line)
        assert any("armed to ascend" in s for s in shown) and not any("housekeeping" in s for s in shown)
        await pilot.press("f")  # everything
        await pilot.pause(0.1)
        assert log.shown.value == "everything" and any("housekeeping 29" in str(s.text) for s in log.lines)
        await pilot.press("e")
        await until(pilot, lambda: type(app.screen).__name__ == "LogScreen", "the log screen")
        full = app.screen.query_one("#full-log")
        assert app.focused is full and "kept in" in app.screen.query_one("#log-header").shown_text
        assert str(app.journal.path) in app.screen.query_one("#log-header").shown_text.replace("\n", "")
        await pilot.press("home")
        await pilot.pause(0.1)
        assert full.scroll_y == 0
        await pilot.press("f9")  # abort from the log screen: back to the main view
        await until(pilot, lambda: robot.of(Abort), "abort from the log screen")
        assert app.screen is app.screen_stack[0]


async def test_a_stair_profile_fills_the_form_and_an_edit_makes_it_free_values(zenoh_pair, robot):
    app = app_on(zenoh_pair)
    async with app.run_test(size=(80, 24)) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        main = app.screen_stack[0]
        form = main.query_one("#form")
        main.query_one("#preset").focus()
        await until(pilot, lambda: "pick a profile" in main.query_one("#keys").shown_text, "the list's keys")
        await pilot.press("enter", "down", "enter")  # open the list, the first profile, pick it
        await until(pilot, lambda: form.preset == "paper-30-200", "the profile picked")
        await until(pilot, lambda: app.form is not None, "the form valid")
        assert form.texts() == {"incline": "30", "pitch": "200", "steps": "4"} and app.focused is None
        assert "paper-30-200" in app.result_text and not robot.of(SetStairs)  # filled, not sent
        await pilot.press("s")
        await until(pilot, lambda: robot.of(SetStairs), "the stairs sent")
        assert robot.of(SetStairs)[0].pitch_m == pytest.approx(0.2)
        main.query_one("#pitch").focus()
        await pilot.press("backspace")
        await until(pilot, lambda: form.preset is None, "free values after an edit")
        await until(pilot, lambda: "send stairs" in main.query_one("#keys").shown_text, "the field's keys")
        keys = main.query_one("#keys").shown_text
        assert "Enter" in keys and "Esc" in keys and "arm" not in keys  # typing here
        await pilot.press("escape")
        await until(pilot, lambda: "help" in main.query_one("#keys").shown_text, "the command keys back")


async def test_manual_on_the_flight_shows_the_heading_and_a_turn_there_is_loudly_warned(zenoh_pair, robot):
    robot.state = telemetry(phase=Phase.MANUAL, manual=True, pitch_rad=math.radians(30.0),
                            roll_rad=math.radians(-6.0), heading_error_rad=math.radians(12.0))
    app = app_on(zenoh_pair)
    app.manual = ManualDrive(ManualRates.for_robot(app.robot), Deadman(hold_s=0.3, first_hold_s=3.0))
    async with app.run_test(size=(80, 24)) as pilot:
        await until(pilot, lambda: app.view.phase is Phase.MANUAL, "manual telemetry")
        await until(pilot, lambda: "+12.0° (fails ±20°)" in text_of(app, "#attitude"), "the heading on the flight")
        await pilot.press("left")
        await until(pilot, lambda: app.result_text.startswith("⚠ TURNING ON THE SLOPE"), "the warning")
        assert "+12.0°" in app.result_text and "±20°" in app.result_text
        manual = app.screen_stack[0].query_one("#manual")
        await until(pilot, lambda: manual.has_class("-turning"), "the manual panel turned red")
        assert "TURNING ON THE SLOPE" in text_of(app, "#manual")
        assert any(s.yaw_rate_radps > 0 for s in robot.setpoints)  # a warning, not a refusal: the turn is sent
        await until(pilot, lambda: not manual.has_class("-turning"), "the warning goes with the deadman")


async def test_the_end_of_a_climb_shows_its_summary_and_keeps_it_in_the_session_file(zenoh_pair, robot, state_home):
    app = app_on(zenoh_pair, initial_form={"incline": "30", "pitch": "200", "steps": "4"})
    async with app.run_test(size=(80, 24)) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        await pilot.press("s")
        await until(pilot, lambda: app.sent is not None and app.sent.accepted, "stairs accepted")
        summary = app.screen_stack[0].query_one("#summary")
        assert not summary.display  # no climb yet
        climb = dict(direction=Direction.ASCEND, armed=True, pitch_rad=math.radians(30.0))
        for state in (telemetry(phase=Phase.PITCH_UP_ASCEND, stamp_s=10.0, shock_g=0.3, **climb),
                      telemetry(phase=Phase.NORMAL_CLIMBING_UP, stamp_s=20.0, roll_rad=math.radians(-4.0),
                                heading_error_rad=math.radians(7.0), steps_passed=2, **climb),
                      telemetry(phase=Phase.PITCH_DOWN_ASCEND, stamp_s=40.0, shock_g=0.62, steps_passed=4, **climb)):
            robot.state = state
            await until(pilot, lambda s=state: app.view.telemetry.stamp_s == s.stamp_s, f"telemetry at {state.stamp_s}")
            await pilot.pause(0.15)
        assert "THIS CLIMB" in text_of(app, "#summary")
        robot.state = telemetry(phase=Phase.COMPLETED, stamp_s=51.5, steps_passed=4, direction=Direction.ASCEND)
        await until(pilot, lambda: "LAST CLIMB" in text_of(app, "#summary"), "the summary")
        shown = text_of(app, "#summary")
        assert "COMPLETED" in shown and "41.5 s" in shown and "4/4" in shown and "0.62 g" in shown
        assert "roll ≤4.0°" in shown and "heading ≤7.0°" in shown and "holds none" in shown
        await pilot.press("ctrl+q")
    [path] = (state_home / "stairpilot" / "console").glob("*.jsonl")
    [record] = [r for r in read_records(path) if r.get("data")]
    assert record["data"]["result"] == "COMPLETED" and record["data"]["peak_shock_g"] == 0.62
    assert record["data"]["duration_s"] == 41.5 and record["text"].split("console    ")[1].startswith("CLIMB SUMMARY")


async def test_armed_the_footer_offers_start_and_disarm_and_d_disarms(zenoh_pair, robot):
    app = app_on(zenoh_pair, initial_form={"incline": "30", "pitch": "200", "steps": "4"})
    async with app.run_test(size=(80, 24)) as pilot:
        await until(pilot, lambda: app.view.telemetry is not None, "telemetry")
        keys = app.screen_stack[0].query_one("#keys")
        assert "disarm" not in keys.shown_text and "start" not in keys.shown_text
        await pilot.press("D")  # not armed: one message, nothing sent
        await pilot.pause(0.1)
        assert "not ARMED; nothing to disarm" in app.result_text and not robot.of(Disarm)
        robot.state = telemetry(phase=Phase.ARMED, direction=Direction.ASCEND, armed=True)
        await until(pilot, lambda: "disarm" in keys.shown_text and "start" in keys.shown_text, f"the armed keys ({keys.shown_text!r})")
        robot.after["disarm"] = telemetry(phase=Phase.IDLE)
        await pilot.press("D")
        await until(pilot, lambda: robot.of(Disarm), "a Disarm query")
        await until(pilot, lambda: app.view.phase is Phase.IDLE, "idle again")
        assert robot.of(Disarm)[0].operator_id == ME and "disarm: accepted" in app.result_text
