"""The operator console: a Textual app over one zenoh session (docs/console.md).

Wiring only. Zenoh news arrives as coalescing messages (console.ui_messages)
posted from zenoh threads; a timer at ``refresh_hz`` beats the heartbeat
(from this loop, so a frozen console stops beating and the robot holds),
sends manual setpoints while the deadman is held, and redraws from a
:class:`~console.model.ConsoleView` snapshot. Commands run in worker threads
(a query may wait a second) and come back as :class:`CommandFinished`.
The abort key is a priority binding of the app: it works on every screen,
in every modal, with a text field focused, and never waits behind another command.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

import zenoh
from textual import on
from textual.app import App, ScreenStackError
from textual.binding import Binding
from textual.css.query import NoMatches
from textual.widgets import Button

from console import format as fmt
from console.banner import PhaseNotes
from console.commands import CommandActions
from console.journal import Category, Journal, Shown, console_entry, log_dir, next_filter, robot_entry
from console.keys import abort_binding
from console.link import RobotLink
from console.manual import RELEASED, ManualDrive, ManualRates
from console.mission import MissionTracker, summary_text
from console.model import ConsoleView, SentStairs
from console.presets import stair_presets
from console.screens.confirm import StartConfirm
from console.screens.help import HelpScreen
from console.screens.log import LogScreen
from console.screens.main import MainScreen
from console.ui_messages import LinkUpdated, RobotsChanged
from console.validate import StairsForm, local_preview
from console.viewer import ViewerLauncher
from console.widgets.event_log import EventLog
from console.widgets.link_bar import LinkBar
from console.widgets.result_line import ResultLine
from console.widgets.stairs_form import StairsFields
from shared.client import HeartbeatPacer, StairpilotClient
from shared.messages import STALE_AFTER_S, HoldReason, Phase, PlanPreview
from shared.profiles import RobotProfile, load_robot

REFRESH_HZ = 20.0  # the loop: heartbeat due?, manual setpoint, redraw due?
REDRAW_HZ = 10.0  # full redraws from telemetry; events and command results redraw at once
JUST_ARMED_GRACE_S = 1.0  # after an accepted Arm, telemetry may still say IDLE for a tick or two
# what touching the widgets raises once the app is closing (a timer or a message arrived late)
SHUTTING_DOWN = (NoMatches, ScreenStackError, IndexError)


class ConsoleApp(CommandActions, App[None]):
    CSS_PATH = "console.tcss"
    TITLE = "stairpilot console"
    ENABLE_COMMAND_PALETTE = False
    BINDINGS = [abort_binding(), Binding("ctrl+q", "quit", "quit", priority=True)]

    def __init__(self, session: zenoh.Session, *, robot_id: str | None = None, operator: str = "operator",
                 observer: bool = False, robot: RobotProfile | None = None,
                 initial_form: dict[str, str] | None = None, stale_after_s: float = STALE_AFTER_S,
                 refresh_hz: float = REFRESH_HZ, command_timeout_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic, wall_clock: Callable[[], float] = time.time,
                 viewer: ViewerLauncher | None = None, status_note: str = "",
                 start_lines: list[str] | None = None, open_loopback: bool = False,
                 journal_dir: Path | None = None) -> None:
        super().__init__()
        self.status_note = status_note  # where to find this robot: zenoh port, rerun viewer URL (the link bar)
        self.start_lines = list(start_lines or [])  # the robot's state when this console joined (console.cli)
        self.open_loopback = open_loopback  # no mTLS: anyone on this machine may command (shown)
        self.robot = robot or load_robot("kenaf")
        self.operator = operator
        self.observer = observer
        self.pinned_robot = robot_id
        self.stale_after_s = stale_after_s
        self.refresh_hz = refresh_hz
        self.clock, self.wall_clock = clock, wall_clock
        self.viewer = viewer or ViewerLauncher()
        self.link = RobotLink(session, operator, self.post_message, clock=clock, command_timeout_s=command_timeout_s)
        self.initial_form = initial_form
        self.journal = Journal()  # the session's log lines; its file opens once the screen is up
        self.journal_dir = journal_dir  # None: console.journal.log_dir() (XDG_STATE_HOME) at open
        self.notes = PhaseNotes(operator)  # why the robot is in its phase, from the agent's events
        self.mission = MissionTracker()  # the climb as this console saw it
        self._fed_seq: int | None = None
        self.form: StairsForm | None = None
        self.form_errors: dict[str, str] = {}
        self.form_numbers: StairsForm | None = None  # the fields as numbers, even when a check fails
        self.sent: SentStairs | None = None
        self.pacer = HeartbeatPacer()
        self.manual = ManualDrive(ManualRates.for_robot(self.robot))
        self.in_flight: dict[str, StairsForm | None] = {}  # command tag -> what it carried (set_stairs: the form)
        self.just_armed_s: float | None = None  # clock time of our accepted Arm
        self.view = self._snapshot()
        self._last_refresh_s = float("-inf")
        self._local_preview: tuple[StairsForm, PlanPreview] | None = None

    # ------------------------------------------------------------ lifecycle

    def get_default_screen(self) -> MainScreen:
        return MainScreen(self.robot, self.initial_form, self.journal, stair_presets())

    @on(MainScreen.Ready)
    def _main_ready(self) -> None:
        self.get_screen_main().query_one(LinkBar).note = self.status_note
        self.link.open()
        if self.pinned_robot is not None:
            self.link.select(self.pinned_robot)
        self._robots_changed()
        self.set_interval(1.0 / self.refresh_hz, self._tick)
        role = "observer (never takes control)" if self.observer else "operator"
        self._log(f"console started as {role} '{self.operator}'; abort: F9 or ctrl+x", "bold")
        self._open_journal()
        for line in self.start_lines:
            self._log(line, "bold")

    @on(MainScreen.FocusMoved)
    def _focus_moved(self) -> None:
        self._refresh_if_up()

    def _open_journal(self) -> None:
        session = {"operator": self.operator, "observer": self.observer, "robot_id": self.pinned_robot,
                   "robot_profile": self.robot.name, "pid": os.getpid()}
        path = self.journal.open(self.journal_dir or log_dir(), session, self.wall_clock())
        if path is None:
            self._log(f"{self.journal.write_error}; the log is kept on screen only", "bold red", Category.HOLD)
        else:
            self._log(f"session log: {path}")

    def on_unmount(self) -> None:
        self.link.close()
        self.journal.close(self.wall_clock())

    # ------------------------------------------------------------ the loop

    def _tick(self) -> None:
        now = self.clock()
        client = self.link.client
        if client is not None:
            try:
                if not self.observer and self.pacer.due(now):
                    client.beat()
                if self.view.phase is Phase.MANUAL and self.view.in_control:
                    self._send_setpoint(client, now)
            except (zenoh.ZError, RuntimeError):
                pass  # the session is closing: nothing to beat to
        if now - self._last_refresh_s >= 1.0 / REDRAW_HZ - 1e-3:
            self._refresh_if_up(now)

    def _refresh_if_up(self, now: float | None = None) -> None:
        try:
            self._refresh(now)
        except SHUTTING_DOWN:
            pass  # the app is shutting down: the widgets are gone

    def _send_setpoint(self, client: StairpilotClient, now: float) -> None:
        sp = self.manual.setpoint(now)
        client.drive(deadman=sp.deadman, speed_mps=sp.speed_mps, yaw_rate_radps=sp.yaw_rate_radps,
                     flipper_front_rate_radps=sp.flipper_front_rate_radps,
                     flipper_rear_rate_radps=sp.flipper_rear_rate_radps)

    def _snapshot(self, now: float | None = None) -> ConsoleView:
        client = self.link.client
        sample = client.latest_telemetry() if client is not None else None
        now = self.clock() if now is None else now
        robot_id = self.link.robot_id
        return ConsoleView(
            robot_id=robot_id, alive=robot_id in self.link.robots() if robot_id else False,
            telemetry=sample.telemetry if sample else None, age_s=now - sample.received_s if sample else None,
            operator_id=self.operator, observer=self.observer, open_loopback=self.open_loopback,
            form=self.form, form_errors=self.form_errors,
            sent=self.sent, level_tolerance_rad=self.robot.arming_tilt_limit(),
            stale_after_s=self.stale_after_s, just_armed=self.just_armed_s is not None,
        )

    def _refresh(self, now: float | None = None) -> None:
        now = self.clock() if now is None else now
        self._last_refresh_s = now
        self.view = v = self._snapshot(now)
        if self.just_armed_s is not None and (
                v.phase is not Phase.IDLE or now - self.just_armed_s > JUST_ARMED_GRACE_S):
            self.just_armed_s = None
        client = self.link.client
        if client is not None:
            for event in client.events():
                self.notes.on_event(event)
                self.journal.add(robot_entry(event, self.wall_clock()))
            for failure in client.failures():  # the simulator's judges: a mock robot only
                self._log(f"GROUND TRUTH FAILURE {failure.mode} at sim t = {failure.t_s:.2f} s: {failure.detail}",
                          "bold red", Category.HOLD)
        if isinstance(self.screen, StartConfirm) and self.just_armed_s is None and v.phase is not Phase.ARMED:
            self.screen.dismiss(False)
            self._result("info", f"start cancelled: the robot is no longer ARMED (now {fmt.phase_label(v.phase)})")
        preview, source = self._preview(v)
        setpoint = self.manual.setpoint(now) if v.phase is Phase.MANUAL else RELEASED
        self.notes.saw(v.phase)
        note = self.notes.for_phase(v.phase, v.telemetry.hold_reason if v.telemetry is not None else HoldReason.NONE)
        self._track_climb(v, note)
        self.get_screen_main().show(v, self.link.robots(), preview, source, setpoint, now, note,
                                    self.mission.current)
        if isinstance(self.screen, LogScreen):
            self.screen.show(v, note)

    def _track_climb(self, v: ConsoleView, note: str) -> None:
        """Each new telemetry sample to the climb's figures; its summary to the log when it ends."""
        t = v.telemetry
        if t is None or t.seq == self._fed_seq:
            return
        self._fed_seq = t.seq
        steps = v.sent.steps if v.sent is not None and v.sent.accepted else None
        ended = self.mission.feed(t, steps, note if t.phase is Phase.SAFE_HOLD else "")
        if ended is not None:
            self.journal.add(console_entry(summary_text(ended), self.wall_clock(),
                                           "bold green" if ended.end_phase is Phase.COMPLETED else "bold red",
                                           Category.PHASE, data=ended.record()))

    def get_screen_main(self) -> MainScreen:
        return self.screen_stack[0]  # type: ignore[return-value]

    def _preview(self, v: ConsoleView) -> tuple[PlanPreview | None, str]:
        """The robot's preview of the stairs in the form if it answered them, else the local one."""
        if v.sent is not None and v.sent.preview is not None and v.sent_matches_form():
            return v.sent.preview, f"the robot's answer: {'accepted' if v.sent.accepted else 'refused'}"
        form = v.form or self.form_numbers
        if form is None:
            return None, "type numbers in every field to see the plan"
        if self._local_preview is None or self._local_preview[0] != form:
            self._local_preview = (form, local_preview(self.robot, form))  # a plan costs ms: once per form
        return self._local_preview[1], f"local preview, {self.robot.name} profile; not sent [s]"

    @on(LinkUpdated)
    def _link_updated(self, message: LinkUpdated) -> None:
        # telemetry comes at 50 Hz: redraw at most at the redraw rate; events at once
        if message.channel == "events" or self.clock() - self._last_refresh_s >= 1.0 / REDRAW_HZ:
            self._refresh_if_up()

    @on(RobotsChanged)
    def _robots_changed(self, _message: RobotsChanged | None = None) -> None:
        self.link.drain_changes()
        robots = self.link.robots()
        if self.pinned_robot is None and self.link.robot_id is None and len(robots) == 1:
            self._select(robots[0])
        elif self.link.robot_id is None and len(robots) > 1:
            self._result("info", f"{len(robots)} robots alive: {', '.join(robots)}; [n] selects the next")

    @on(StairsFields.Changed)
    def _form_changed(self, message: StairsFields.Changed) -> None:
        self.form, self.form_errors, self.form_numbers = message.form, message.errors, message.numbers

    @on(StairsFields.PresetChosen)
    def _preset_chosen(self, message: StairsFields.PresetChosen) -> None:
        self.set_focus(None)  # the list is done with: the keys are commands again
        p = message.preset
        self._result("info", f"stairs {p.name} in the form ({p.incline_deg:g}°, {p.pitch_mm:g} mm, {p.steps} steps); "
                             "[s] sends them")

    @on(StairsFields.Submitted)
    def _form_submitted(self) -> None:
        # Enter sends the stairs and hands the keys back to the screen: the next letters
        # are commands again, not field text (the operator typed the stairs and is done)
        self.set_focus(None)
        self.action_send_stairs()

    @on(Button.Pressed, "#arm")
    def _arm_pressed(self) -> None:
        self.action_arm()

    # ------------------------------------------------------------ results

    def _log(self, text: str, style: str = "dim", category: Category = Category.NOTE) -> None:
        """A console line in the journal (every log view shows it, the session file keeps it)."""
        self.journal.add(console_entry(text, self.wall_clock(), style, category))

    def _result(self, kind: str, text: str, category: Category | None = None) -> None:
        """The result line, and the same text in the log: a command's outcome is a COMMAND line,
        "sent, waiting" and notes are housekeeping, unless the caller says otherwise (abort: a HOLD)."""
        try:
            self.get_screen_main().query_one(ResultLine).show(kind, text, fmt.clock_time(self.wall_clock()))
        except SHUTTING_DOWN:
            return
        styles = {"accepted": "green", "refused": "yellow", "local": "yellow", "failed": "bold red",
                  "warning": "bold white on red"}
        if category is None:
            category = Category.COMMAND if kind in ("accepted", "refused", "local", "failed") else Category.NOTE
        self._log(text, styles.get(kind, "dim"), category)

    @property
    def result_text(self) -> str:
        """The result line's text (what the operator reads under the phase)."""
        return self.get_screen_main().query_one(ResultLine).text

    def action_next_robot(self) -> None:
        robots = self.link.robots()
        current = self.link.robot_id
        if self.view.in_control:
            self._result("local", f"next robot: you hold control of {current}; release it first [c]")
            return
        if not robots:
            self._result("local", "next robot: no agent is alive on zenoh")
            return
        nxt = robots[(robots.index(current) + 1) % len(robots)] if current in robots else robots[0]
        if nxt == current:
            self._result("info", f"{current} is the only robot alive")
            return
        self.pinned_robot = nxt
        self._select(nxt)

    def _select(self, robot_id: str) -> None:
        self.link.select(robot_id)
        self.sent, self.just_armed_s = None, None
        self.mission, self._fed_seq = MissionTracker(), None  # another robot: its own climbs
        self.in_flight.clear()
        self.manual.release()
        self._result("info", f"robot {robot_id} selected")

    def action_rerun(self) -> None:
        running, text = self.viewer.open(self.link.robot_id)
        self._result("accepted" if running else "info", text)

    def action_help(self) -> None:
        if not isinstance(self.screen, HelpScreen):
            self.push_screen(HelpScreen(self.journal.path, self.journal.write_error))

    def action_events(self) -> None:
        """The whole log on its own screen, scrollable by keys (everything shown at first)."""
        if not isinstance(self.screen, LogScreen):
            self.push_screen(LogScreen(self.journal, Shown.ALL))

    def action_log_filter(self) -> None:
        """The main screen's log: phases and holds ⇄ everything."""
        log = self.get_screen_main().query_one(EventLog)
        log.set_filter(next_filter(log.shown))

    def action_toggle_direction(self) -> None:
        self.get_screen_main().query_one(StairsFields).toggle_direction()

    def action_leave_form(self) -> None:
        self.set_focus(None)


def make_app(session: zenoh.Session, robot_id: str | None = None, operator: str = "operator",
             observer: bool = False, **kwargs) -> ConsoleApp:
    """The console on ``session`` (the caller's: it stays open after the app exits)."""
    return ConsoleApp(session, robot_id=robot_id, operator=operator, observer=observer, **kwargs)
