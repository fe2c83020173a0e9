"""The main screen: the whole view of the robot, laid out from 80x24 up (console.layout).

Layout only: the app computes a :class:`~console.model.ConsoleView` and hands
it to :meth:`MainScreen.show`; key bindings name the app's actions. The footer
(:class:`~console.widgets.keybar.KeyBar`) shows the keys the state allows.
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Container, Horizontal, Vertical
from textual.message import Message
from textual.screen import Screen
from textual.widgets import Input, Select

from console import layout, slope
from console.journal import Journal
from console.keys import abort_binding
from console.manual import DRIVE_KEYS, Setpoint
from console.mission import MissionSummary
from console.model import ConsoleView, arm_allowed, prearm_checks
from console.presets import Preset
from console.widgets.event_log import EventLog
from console.widgets.keybar import KeyBar
from console.widgets.link_bar import LinkBar
from console.widgets.manual_panel import ManualPanel
from console.widgets.phase import PhaseBanner, PhaseSequence
from console.widgets.plan_preview import PlanPreviewPanel
from console.widgets.plots import Plots
from console.widgets.prearm import PreArm
from console.widgets.result_line import ResultLine
from console.widgets.robot_state import Attitude, Flippers, Progress, SupervisorPanel
from console.widgets.stairs_form import StairsFields
from console.widgets.summary import MissionSummaryPanel
from shared.messages import Phase, PlanPreview
from shared.profiles import RobotProfile

# Command keys: letters, so they never fire while a form field has focus (it takes
# printable keys); Esc leaves the form. Abort is the app's priority binding.
COMMAND_BINDINGS = [
    abort_binding(),
    Binding("a", "app.arm", "arm"),
    Binding("s", "app.send_stairs", "stairs"),
    Binding("d", "app.toggle_direction", "dir"),
    Binding("c", "app.control", "control"),
    Binding("p", "app.pause", "pause"),
    Binding("r", "app.resume", "resume"),
    Binding("R", "app.reset", "reset"),
    Binding("g", "app.arm_recovery('continue')", "continue"),
    Binding("b", "app.arm_recovery('retreat')", "retreat"),
    Binding("D", "app.disarm", "disarm"),
    Binding("m", "app.manual", "manual"),
    Binding("n", "app.next_robot", "robot"),
    Binding("v", "app.rerun", "rerun"),
    Binding("e", "app.events", "log"),
    Binding("f", "app.log_filter", "filter"),
    Binding("question_mark", "app.help", "help", key_display="?"),
    Binding("escape", "app.leave_form", "leave form", show=False),
]
DRIVE_BINDINGS = [Binding(key, f"app.drive('{key}')", what, show=False) for key, (_m, what) in DRIVE_KEYS.items()]


class MainScreen(Screen):
    BINDINGS = COMMAND_BINDINGS + DRIVE_BINDINGS
    AUTO_FOCUS = ""  # none: command keys work at once; the operator enters the form with Tab or a click
    HORIZONTAL_BREAKPOINTS = layout.HORIZONTAL_BREAKPOINTS
    VERTICAL_BREAKPOINTS = layout.VERTICAL_BREAKPOINTS

    def __init__(self, robot: RobotProfile, initial_form: dict[str, str] | None = None,
                 journal: Journal | None = None, presets: list[Preset] | None = None) -> None:
        super().__init__()
        self.robot = robot
        self.initial_form = initial_form
        self.presets = presets or []
        self.journal = journal if journal is not None else Journal()

    class Ready(Message):
        """The widgets are mounted: the app may start drawing and talking."""

    class FocusMoved(Message):
        """Focus entered or left a field: the footer's keys change meaning at once, not at the next redraw."""

    def on_mount(self) -> None:
        self.post_message(self.Ready())

    def on_descendant_focus(self) -> None:
        self.post_message(self.FocusMoved())

    def on_descendant_blur(self) -> None:
        self.post_message(self.FocusMoved())

    def compose(self) -> ComposeResult:
        yield LinkBar(id="link")
        yield PhaseBanner(id="banner")
        yield PhaseSequence(id="sequence")
        yield ResultLine(id="result")
        with Horizontal(id="body"):
            with Vertical(id="left"):
                yield StairsFields(self.robot, self.initial_form, self.presets, id="form")
                yield PlanPreviewPanel(id="preview")
                yield PreArm(id="prearm")
            with Container(id="right"):  # vertical; the plots beside the numbers on a very wide screen
                with Vertical(id="numbers"):
                    yield Attitude(id="attitude", classes="box")
                    yield Flippers(id="flippers", classes="box")
                    yield Progress(id="progress", classes="box")
                    yield SupervisorPanel(id="supervisor", classes="box")
                    yield ManualPanel(id="manual", classes="box")
                    yield MissionSummaryPanel(id="summary", classes="box")
                yield Plots(id="plots")
        yield EventLog(self.journal, id="log")
        yield KeyBar(id="keys")

    @property
    def compact(self) -> bool:
        """Short texts: the screen is narrow or short (console.layout)."""
        return layout.compact(self.size.width, self.size.height)

    def in_form(self) -> str | None:
        """What of the form has the keys ("field": letters are text there; "list": the stair
        profiles), or None."""
        focused = self.focused
        if focused is None:
            return None
        if isinstance(focused, Select) or any(isinstance(a, Select) for a in focused.ancestors):
            return "list"
        return "field" if isinstance(focused, Input) else None

    def show(self, v: ConsoleView, robots: list[str], preview: PlanPreview | None, preview_source: str,
             setpoint: Setpoint, now_s: float, phase_note: str = "", climb: MissionSummary | None = None) -> None:
        """Draw everything from one snapshot (called by the app's refresh)."""
        compact = self.compact
        self.query_one(LinkBar).show(v, robots, compact, with_note=not layout.short(self.size.height))
        self.query_one(PhaseBanner).show(v, phase_note, layout.short(self.size.height))
        self.query_one(PhaseSequence).show(v, compact)
        t = v.telemetry
        limit = self.robot.failures.heading_limit
        heading = slope.heading_text(t, v.sent.incline_rad if v.sent is not None and v.sent.accepted else None,
                                     v.level_tolerance_rad, limit, compact) if t is not None else ("—", "dim")
        self.query_one(Attitude).show(t, heading, compact)
        self.query_one(Flippers).show(t, compact)
        steps = v.sent.steps if v.sent is not None and v.sent.accepted else None
        self.query_one(Progress).show(t, steps, compact)
        self.query_one(SupervisorPanel).show(t, compact)
        warning = slope.turn_warning(t, v.level_tolerance_rad, limit) if t is not None else ""
        self.query_one(ManualPanel).show(t, setpoint, v.in_control, compact, warning)
        self.query_one(MissionSummaryPanel).show(climb, compact)
        self.query_one(Plots).push(t, now_s)
        direction = self.query_one(StairsFields).direction
        self.query_one(PlanPreviewPanel).show(preview, direction, preview_source, layout.short(self.size.height))
        self.query_one(PreArm).show(prearm_checks(v), arm_allowed(v), t is not None and t.phase is Phase.ARMED,
                                    compact)
        self.query_one(KeyBar).show(v, len(robots), self.in_form(), compact)
