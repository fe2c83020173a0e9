"""What one run of the agent node did: the line ``stairpilot agent`` prints on exit."""

from __future__ import annotations

from dataclasses import dataclass

PREFIX = "stairpilot agent:"


@dataclass
class NodeReport:
    """What a run did, printed on exit (times in s)."""

    ticks: int
    urgent_steps: int
    missed_deadlines: int
    skipped_ticks: int
    tick_p50_s: float
    tick_p99_s: float
    tick_max_s: float
    late_p99_s: float
    frame_age_p50_s: float
    frame_age_p99_s: float
    counts: dict[str, int]
    actuator_unsent: int
    queries_dropped: int
    rerun_dropped: int

    def line(self) -> str:
        c = self.counts
        return (f"{PREFIX} stopped after {self.ticks} ticks (+{self.urgent_steps} abort steps), "
                f"{self.missed_deadlines} missed deadlines, {self.skipped_ticks} skipped; tick "
                f"p50 {self.tick_p50_s * 1e3:.2f} ms, p99 {self.tick_p99_s * 1e3:.2f} ms, max "
                f"{self.tick_max_s * 1e3:.2f} ms; start late p99 {self.late_p99_s * 1e3:.2f} ms; newest frame's age at "
                f"a tick p50 {self.frame_age_p50_s * 1e3:.2f} ms, p99 {self.frame_age_p99_s * 1e3:.2f} ms; "
                f"frames {c['sensor_frames']} ({c['sensor_nonfinite']} non-finite, {c['sensor_dropped']} dropped); "
                f"heartbeats {c['heartbeats']} ({c['heartbeats_dropped']} dropped); manual {c['manual']} "
                f"({c['manual_dropped']} dropped); commands {c['commands']} ({c['commands_refused']} refused "
                f"unread, {self.queries_dropped} dropped); {self.actuator_unsent} actuator commands not sent; "
                f"{self.rerun_dropped} rerun records dropped")
