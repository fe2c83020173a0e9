"""The climb: its figures while it lasts, and the summary of the last one once it ended."""

from __future__ import annotations

from rich.text import Text

from console.mission import MissionSummary, summary_lines
from console.widgets.panel import Panel
from shared.messages import Phase


class MissionSummaryPanel(Panel):
    """Result, duration, steps, peak shock, max |roll| and |heading error|, holds and pauses."""

    def show(self, summary: MissionSummary | None, compact: bool = False) -> None:
        self.display = summary is not None
        if summary is None:
            return
        style = ("bold cyan" if summary.running else "bold green" if summary.end_phase is Phase.COMPLETED
                 else "bold red" if summary.end_phase is Phase.SAFE_HOLD else "bold yellow")
        first, *rest = summary_lines(summary, compact)
        t = Text(first, style=style)
        for line in rest:
            t.append("\n" + line)
        self.set_class(summary.end_phase is Phase.SAFE_HOLD, "-held")
        self.put(t)
