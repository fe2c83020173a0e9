"""Is this sensor frame the driver's stream? Stamps that go back or run ahead are refused (pure).

The hardware link is not authenticated on the robot's loopback (docs/security.md):
a local process can put frames on ``hw/sensors`` beside the driver's. This
cannot tell a well-forged frame from a real one, but it refuses the two kinds
that would do the most harm, and makes an interleaved second stream show:

* **goes back**: a frame whose ``seq`` or ``stamp_s`` is not later than the last
  trusted frame's (the driver's are strictly increasing: docs/hardware-contract.md).
  Two streams mixed on one key make one of them go back at once.
* **runs ahead**: a frame whose stamp advanced more than :data:`LEAD_PERIODS`
  IMU periods beyond its arrival time, both since the last trusted frame:
  ``(stamp − stamp₀) − (arrival − arrival₀) > LEAD_PERIODS / imu_rate``. A
  real frame arrives at or after its time (queues and bursts only make it
  later: that is never refused); a frame stamped in the future would, once
  taken, make the estimator skip every real frame after it.

Each frame is judged against the last *trusted* one. A forger could so creep
ahead by less than the limit frame after frame; then the driver's own next
frame goes back and is refused, and the robot holds. What no stamp check can
catch is a forger alone on the key (the driver dead) sending plausible frames:
only authenticating the driver would (docs/security.md, "What is not protected").

A refused frame never reaches the estimator, so the estimate, and with it the
angles a hold freezes the flippers at, are the last trusted measurement's. The
node reports :meth:`untrusted` to the supervisor, which holds
(``untrusted_sensor_stream``) and refuses a reset while a frame was refused
within the last :data:`HOLDOFF_S`: normal frames after that let an operator
reset.

After :data:`REANCHOR_S` with no trusted frame (the driver stopped, or was
restarted and counts from 0 again) the next frame starts a new stream; the node
then resets the estimator if that stream's stamps do not continue the old one.
A frame with a non-finite stamp is passed on untouched (the supervisor holds it
as ``sensor_nonfinite``) and anchors nothing.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from shared.messages import SensorFrame

# A frame's stamp may run ahead of its arrival by this many IMU periods (20 ms at 200 Hz):
# jitter of a few ms on either side, and a sample stamped a period before it is published, pass.
LEAD_PERIODS = 4
# The hold's cause persists this long after the last refused frame (a reset is refused until then).
HOLDOFF_S = 0.25
# With no trusted frame for this long, the next frame starts a new stream (a restarted driver).
REANCHOR_S = 1.0


class Verdict(NamedTuple):
    trusted: bool
    why: str = ""  # why a frame was refused, for logs
    new_stream: bool = False  # trusted, and it starts a stream that does not continue the last one


class _Last(NamedTuple):
    seq: int
    stamp_s: float
    arrived_s: float


class SensorStreamGuard:
    """Judges frames in arrival order (arrival times on the agent's clock, s)."""

    def __init__(self, imu_rate_hz: float, *, lead_periods: float = LEAD_PERIODS, holdoff_s: float = HOLDOFF_S,
                 reanchor_s: float = REANCHOR_S) -> None:
        if not (math.isfinite(imu_rate_hz) and imu_rate_hz > 0):
            raise ValueError(f"IMU rate {imu_rate_hz!r} Hz is not allowed; use a positive number")
        self.max_lead_s = lead_periods / imu_rate_hz
        self.holdoff_s, self.reanchor_s = holdoff_s, reanchor_s
        self._last: _Last | None = None
        self._refused_at_s: float | None = None
        self._refused_why = ""
        self.refused = 0  # frames refused since start
        self.new_streams = 0  # streams started after the first

    def admit(self, frame: SensorFrame, arrived_s: float) -> Verdict:
        """Whether ``frame``, arrived at ``arrived_s`` (s), is taken; a trusted frame is the new reference."""
        stamp, last = frame.stamp_s, self._last
        if not math.isfinite(stamp):
            return Verdict(True)  # the supervisor holds it (sensor_nonfinite); it anchors nothing
        if last is not None and arrived_s - last.arrived_s <= self.reanchor_s:
            why = ""
            if frame.seq <= last.seq or stamp <= last.stamp_s:
                why = (f"goes back: seq {frame.seq}, stamp {stamp:.6f} s after seq {last.seq}, "
                       f"stamp {last.stamp_s:.6f} s")
            else:
                lead = (stamp - last.stamp_s) - (arrived_s - last.arrived_s)
                if lead > self.max_lead_s:
                    why = (f"runs ahead: stamp {lead * 1e3:.1f} ms ahead of its arrival "
                           f"(limit {self.max_lead_s * 1e3:.1f} ms)")
            if why:
                self.refused += 1
                self._refused_at_s, self._refused_why = arrived_s, why
                return Verdict(False, why)
            self._last = _Last(frame.seq, stamp, arrived_s)
            return Verdict(True)
        new_stream = last is not None and (stamp <= last.stamp_s or frame.seq <= last.seq)
        self.new_streams += last is not None
        self._last = _Last(frame.seq, stamp, arrived_s)
        return Verdict(True, new_stream=new_stream)

    def untrusted(self, now_s: float) -> str:
        """Words for the supervisor while a frame was refused within HOLDOFF_S of ``now_s``, else ""."""
        if self._refused_at_s is None or now_s - self._refused_at_s > self.holdoff_s:
            return ""
        return f"{self.refused} sensor frame(s) refused; the last {self._refused_why}"


__all__ = ["HOLDOFF_S", "LEAD_PERIODS", "REANCHOR_S", "SensorStreamGuard", "Verdict"]
