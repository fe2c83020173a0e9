"""Every key of the console, on one screen."""

from __future__ import annotations

from pathlib import Path

from rich.markup import escape
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Footer, Static

from console.keys import abort_binding
from console.manual import DEADMAN_FIRST_HOLD_S, DEADMAN_HOLD_S, DRIVE_KEYS

# Lines of at most 76 columns: the help fits an 80-column terminal without ragged wraps.
HELP_TEXT = f"""\
[b]stairpilot console: keys[/b]

[b red]F9  or  ctrl+x   ABORT[/]: safe hold now (tracks stop, flippers hold). Works
      on every screen, also while typing in a field. Any console may abort,
      observers too.

[b]a[/]   arm, then confirm the start in a dialog ([b]Enter[/] start, [b]Esc[/] cancel);
      armed, [b]a[/] again to start
[b]D[/]   disarm: armed and not started, back to IDLE now (else the robot disarms
      by itself after its auto-disarm time)
[b]s[/]   send the stairs in the form to the robot (also [b]Enter[/] in a field, which
      then gives the keys back); the robot answers with its plan
[b]d[/]   toggle the direction in the form: ascend / descend
[b]c[/]   take control of the robot / release it (one operator holds control; it
      needs this console's heartbeat)
[b]p[/]   pause the climb (tracks stop, flippers hold);  [b]r[/] resume it
[b]R[/]   reset after a SAFE HOLD: back to IDLE, disarmed. Reset never starts
      motion: arm and start again
[b]g[/]   after the reset of a hold on the flight: arm [b]continue[/] (finish the
      climb from where it is), then confirm
[b]b[/]   after the reset of a hold on the flight: arm [b]retreat[/] (back to the
      landing it started from), then confirm
      PAUSED (a sensor gap, a loop overrun) goes on by itself; past 0.25 s
      it becomes a SAFE HOLD
[b]m[/]   manual override on / off (off hands back to autonomy: IDLE, arm again)
[b]n[/]   next robot (when several agents are alive; release control first)
[b]v[/]   rerun viewer: one opens where there is a display, else it says how
[b]e[/]   the whole event log on its own screen (↑↓ PgUp PgDn Home End scroll it,
      [b]f[/] filters it, Esc goes back)
[b]f[/]   filter the log here: phases and holds / everything
[b]Tab[/] into the form and between its fields (the first is the list of stair
      profiles: Enter opens it);  [b]Esc[/] leaves the form (letters are
      commands again)
[b]?[/]   this help;  [b]ctrl+q[/] quit (a robot this console controls then holds:
      heartbeat lost)

The footer shows the keys the robot's state allows now; any other key says
why it does nothing.

[b]Manual drive[/] (manual override on, you in control): hold a key; the robot
moves only while it repeats (deadman: {DEADMAN_FIRST_HOLD_S:g} s after the first press,
{DEADMAN_HOLD_S:g} s after each repeat). Turning on the slope is warned: off the fall line
the robot may slide sideways or tip.
""" + "\n".join(f"  [b]{key:<6}[/] {what}" for key, (_m, what) in DRIVE_KEYS.items())


def log_text(path: Path | None, error: str = "") -> str:
    """Where this session's events are kept (markup)."""
    if path is not None:
        return f"[b]Session log[/] (every event and result of this session, one JSON object a line):\n  {escape(str(path))}"
    return f"[b]Session log[/]: [b red]not kept[/] ({escape(error or 'not opened yet')}); the screen's log only"


class HelpScreen(ModalScreen[None]):
    BINDINGS = [abort_binding(), Binding("escape,q,question_mark", "close", "close")]

    def __init__(self, log_path: Path | None = None, log_error: str = "") -> None:
        super().__init__()
        self.log_path = log_path
        self.log_error = log_error

    def compose(self) -> ComposeResult:
        with VerticalScroll(id="help-box"):
            yield Static(log_text(self.log_path, self.log_error), id="help-log")
            yield Static(HELP_TEXT, id="help-text")
        yield Footer()

    def action_close(self) -> None:
        self.dismiss(None)
