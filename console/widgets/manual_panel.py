"""Manual override: whether it is on, whether the deadman is held, what is being driven."""

from __future__ import annotations

import math

from rich.text import Text

from console.manual import Setpoint
from console.widgets.panel import Panel
from shared.messages import Phase, Telemetry


class ManualPanel(Panel):
    """Shown in every phase; says how to drive when manual override is on."""

    def show(self, t: Telemetry | None, setpoint: Setpoint, in_control: bool, compact: bool = False,
             turn_warning: str = "") -> None:
        """``turn_warning``: the console.slope warning, shown (red) while a turn is commanded on the slope."""
        manual = t is not None and t.phase is Phase.MANUAL
        turning = manual and in_control and setpoint.deadman and setpoint.yaw_rate_radps != 0 and bool(turn_warning)
        self.set_class(manual and not turning, "-manual")
        self.set_class(turning, "-turning")
        if turning:
            self.put(Text(turn_warning, style="bold"))
            return
        if not manual:
            self.put(Text("manual override off · [m] on" if compact
                          else "manual override off · [m] to drive by hand", style="dim"))
            return
        if not in_control:
            self.put(Text("MANUAL (another operator drives)", style="bold magenta"))
            return
        if setpoint.deadman:
            parts = [(name, v, unit) for name, v, unit in (
                ("drive", setpoint.speed_mps * 1000.0, "mm/s"), ("yaw", math.degrees(setpoint.yaw_rate_radps), "°/s"),
                ("front", math.degrees(setpoint.flipper_front_rate_radps), "°/s"),
                ("rear", math.degrees(setpoint.flipper_rear_rate_radps), "°/s")) if v]
            doing = ", ".join(f"{n} {v:+.0f} {u}" for n, v, u in parts)
            self.put(Text.assemble(("MANUAL ", "bold magenta"), (" DEADMAN HELD ", "bold black on green"),
                                      (f" {doing}", "bold")))
        else:
            self.put(Text.assemble(("MANUAL ", "bold magenta"), ("deadman released: stopped", "bold"),
                                      ("\nhold ↑↓ drive, ←→ turn, i/k front, o/l rear · [m] hand back", "dim")))
