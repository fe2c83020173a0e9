"""The plan preview: feasible or the refusal reasons, and the thresholds and angles it will use (°, mm)."""

from __future__ import annotations

from rich.text import Text

from console import format as fmt
from console.widgets.panel import Panel
from shared.messages import Direction, PlanPreview


class PlanPreviewPanel(Panel):
    """Whose preview this is (the robot's Ack, or the console's own while typing) and what it says."""

    def show(self, preview: PlanPreview | None, direction: Direction, source: str, compact: bool = False) -> None:
        """``compact``: one line, feasible or the first reason (the rows need a taller screen)."""
        t = Text()
        if compact:
            t.append("PLAN ", "bold")
            if preview is None:
                t.append("fill in the stairs", "dim")
            elif fmt.feasible_for(preview, direction):
                t.append(f" FEASIBLE to {direction.value} ", "bold black on green")
            else:
                why = fmt.reasons_for(preview, direction) or ["the plan is refused"]
                t.append(" REFUSED ", "bold white on red").append(f" {why[0]}", "red")
            t.append(f" ({source.split(';')[0].split(',')[0]})", "dim")
            self.put(t)
            return
        t.append("PLAN ", "bold").append(f"({source})\n", "dim")
        if preview is None:
            t.append("fill in the stairs to see the plan", "dim")
            self.put(t)
            return
        reasons = fmt.reasons_for(preview, direction)
        if fmt.feasible_for(preview, direction):
            t.append(f" FEASIBLE to {direction.value} ", "bold black on green")
        else:
            t.append(f" REFUSED to {direction.value} ", "bold white on red")
            for r in reasons or ["the plan is refused"]:
                t.append(f"\n • {r}", "red")
        rows = fmt.preview_rows(preview, direction)
        for label, value in rows:
            t.append(f"\n  {label:<34}", "").append(f"{value:>9}", "cyan")
        self.put(t)
