"""Small live plots (Sparkline) of pitch and the flipper angles over the last seconds."""

from __future__ import annotations

import math
from collections import deque

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.widgets import Sparkline

from console.widgets.panel import Panel
from shared.messages import Telemetry

SAMPLES = 120  # at the plot rate below: the last 12 s
PLOT_PERIOD_S = 0.1
QUANTUM_DEG = 0.5  # plotted to this step: sensor noise at rest would otherwise fill the autoscaled plot
SERIES = (("pitch", "pitch_rad"), ("front flipper", "flipper_front_rad"), ("rear flipper", "flipper_rear_rad"))


def _signed(deg: float, digits: int) -> str:
    """``+1.5`` / ``-0.3``, and never ``-0``."""
    value = 0.0 if round(deg, digits) == 0 else deg
    return f"{value:+.{digits}f}"


class Plots(Vertical):
    """One labelled sparkline per series; the label carries the newest value and the range shown."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.history: dict[str, deque[float]] = {attr: deque(maxlen=SAMPLES) for _n, attr in SERIES}
        self._last_sample_s: float | None = None

    def compose(self) -> ComposeResult:
        for name, attr in SERIES:
            with Horizontal(classes="plot-row"):
                yield Panel(name, id=f"label-{attr}", classes="plot-label")
                yield Sparkline([], id=f"spark-{attr}", summary_function=max, classes="plot")

    def push(self, t: Telemetry | None, now_s: float) -> None:
        """Add one sample per PLOT_PERIOD_S (s, the app's clock) and redraw."""
        if t is None or (self._last_sample_s is not None and now_s - self._last_sample_s < PLOT_PERIOD_S):
            return
        self._last_sample_s = now_s
        for name, attr in SERIES:
            values = self.history[attr]
            values.append(math.degrees(getattr(t, attr)))
            lo, hi = min(values), max(values)
            self.query_one(f"#label-{attr}", Panel).put(
                f"{name} {_signed(values[-1], 1)}° [{_signed(lo, 0)}..{_signed(hi, 0)}]")
            spark = self.query_one(f"#spark-{attr}", Sparkline)
            plotted = [round(x / QUANTUM_DEG) * QUANTUM_DEG for x in values]
            if list(spark.data or []) != plotted:
                spark.data = plotted

