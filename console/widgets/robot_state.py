"""The robot's state as numbers: attitude, flippers, tracks and progress, the supervisor."""

from __future__ import annotations

import math

from rich.text import Text

from console import format as fmt
from console.widgets.panel import Panel
from shared.messages import Phase, SupervisorState, Telemetry

NO_DATA = Text("no telemetry", style="dim")


class Attitude(Panel):
    """Pitch (nose-up +), roll (left side up +) and heading error to the stairs' fall line
    (yawed left +), or why there is none (console.slope)."""

    def show(self, t: Telemetry | None, heading: tuple[str, str] = ("—", "dim"), compact: bool = False) -> None:
        if t is None:
            self.put(NO_DATA)
            return
        text, style = heading
        self.put(Text.assemble(
            ("pitch ", "bold"), (f"{fmt.deg(t.pitch_rad):>7}", "bold cyan"),
            ("   roll ", "bold"), (f"{fmt.deg(t.roll_rad):>7}", "bold cyan"),
            ("\nheading " if compact else "\nheading error ", "bold"), (text, style),
        ))


def _flipper_row(name: str, measured: float, ref: float, compact: bool = False) -> Text:
    err = abs(measured - ref)
    style = "bold red" if err > math.radians(10.0) else "green"
    w, gap = (7, " ") if compact else (8, "  ")  # compact: at most 35 cells, "front +165.2° ref +165.2° off 12.3°"
    return Text.assemble((f"{name:<6}" if compact else f"{name:<5}", "bold"), (f"{fmt.deg(measured):>{w}}", "bold cyan"),
                         (f"{gap}ref ", "dim"), (f"{fmt.deg(ref):>{w}}", ""),
                         (f"{gap}off ", "dim"), (fmt.deg(err, signed=False), style))


class Flippers(Panel):
    """Each flipper pair's measured angle (0 = straight out, + = up) and its reference."""

    def show(self, t: Telemetry | None, compact: bool = False) -> None:
        if t is None:
            self.put(NO_DATA)
            return
        self.put(Text("\n").join([
            _flipper_row("front", t.flipper_front_rad, t.flipper_front_ref_rad, compact),
            _flipper_row("rear", t.flipper_rear_rad, t.flipper_rear_ref_rad, compact),
        ]))


class Progress(Panel):
    """Track speeds, distance travelled along the stairs, steps passed of the steps sent."""

    def show(self, t: Telemetry | None, steps: int | None, compact: bool = False) -> None:
        if t is None:
            self.put(NO_DATA)
            return
        of = f"/{steps}" if steps is not None else ""
        self.put(Text.assemble(
            ("tracks ", "bold"), ("L ", "dim"), (fmt.mm_per_s(t.track_left_mps), "cyan"),
            ("  R ", "dim"), (fmt.mm_per_s(t.track_right_mps), "cyan"),
            ("\ndistance ", "bold"), (fmt.metres(t.distance_m), "bold cyan"),
            ("  steps " if compact else "   steps passed ", "bold"), (f"{t.steps_passed}{of}", "bold cyan"),
        ))


class SupervisorPanel(Panel):
    """OK, or SAFE HOLD in red with the reason and what clears it."""

    def show(self, t: Telemetry | None, compact: bool = False) -> None:
        holding = t is not None and (t.supervisor is SupervisorState.HOLD or t.phase is Phase.SAFE_HOLD)
        self.set_class(holding, "-hold")
        if t is None:
            self.put(Text("supervisor: no telemetry", style="dim"))
        elif holding:
            self.put(Text.assemble(("SAFE HOLD", "bold"), (f": {fmt.hold_text(t.hold_reason)}", "bold"),
                                      ("\n[R] reset (never moves)" if compact
                                       else "\ntracks stopped, flippers held · [R] reset (never moves)", ""),
                                      (f"\n{fmt.next_step(t)}" if t.hint else "", "")))
        elif fmt.next_step(t):  # paused, or idle after a hold on the flight: what to do next
            self.put(Text.assemble(("supervisor ", "bold"), ("OK", "bold green"), (f"\n{fmt.next_step(t)}", "bold")))
        else:
            self.put(Text.assemble(("supervisor ", "bold"), ("OK", "bold green"),
                                   (" · no hold" if compact else "\nno hold: every safety check passes", "dim")))
