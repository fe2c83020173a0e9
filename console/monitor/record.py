"""Recording sinks of ``stairpilot monitor``: events as JSON lines, telemetry and events to rerun.

Both get every message the monitor drained, in arrival order. The loop calls
``flush()`` after every drain (the events file is then on disk; the rerun
telemetry batch goes out at most every RerunLog.BATCH_S) and ``close()`` on
every way out, SIGTERM included, which writes whatever is left.

Rerun layout (one recording stream, application id ``stairpilot``): a
``robot_time`` timeline (the agent's stamp_s, s) and, per robot,

    robots/<id>/attitude/{pitch_deg, roll_deg, heading_error_deg}
    robots/<id>/flippers/{front_deg, front_ref_deg, rear_deg, rear_ref_deg}
    robots/<id>/tracks/{left_mps, right_mps}
    robots/<id>/progress/{distance_m, steps_passed}
    robots/<id>/link/sensor_age_s
    robots/<id>/supervisor/hold          (1 while the supervisor holds, else 0)
    robots/<id>/events                   (TextLog: "kind phase: text [code]")

Angles are in degrees because the recording is read by people (the unit is in
the entity name); heading error is only logged while it is observable.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import IO, Any

from shared.errors import UserError
from shared.messages import Event, EventKind, SupervisorState, Telemetry
from shared.wire import encode_json

ROBOT_TIME = "robot_time"
APPLICATION_ID = "stairpilot"
# rerun's TextLog levels per event kind: what an operator should look at first
EVENT_LEVELS = {
    EventKind.HOLD: "ERROR",
    EventKind.REFUSAL: "WARN",
    EventKind.PHASE: "INFO",
    EventKind.RESET: "INFO",
    EventKind.CONTROL: "INFO",
    EventKind.INFO: "DEBUG",
}


def telemetry_scalars(tel: Telemetry) -> dict[str, float]:
    """Entity path (below robots/<id>/) -> value, in the units the path names."""
    out = {
        "attitude/pitch_deg": math.degrees(tel.pitch_rad),
        "attitude/roll_deg": math.degrees(tel.roll_rad),
        "flippers/front_deg": math.degrees(tel.flipper_front_rad),
        "flippers/front_ref_deg": math.degrees(tel.flipper_front_ref_rad),
        "flippers/rear_deg": math.degrees(tel.flipper_rear_rad),
        "flippers/rear_ref_deg": math.degrees(tel.flipper_rear_ref_rad),
        "tracks/left_mps": tel.track_left_mps,
        "tracks/right_mps": tel.track_right_mps,
        "progress/distance_m": tel.distance_m,
        "progress/steps_passed": float(tel.steps_passed),
        "link/sensor_age_s": tel.link_age_s,
        "supervisor/hold": 0.0 if tel.supervisor is SupervisorState.OK else 1.0,
    }
    if tel.heading_error_rad is not None:
        out["attitude/heading_error_deg"] = math.degrees(tel.heading_error_rad)
    return out


def event_text(ev: Event) -> str:
    code = f" [{ev.code}]" if ev.code else ""
    return f"{ev.kind.value} {ev.phase.value}: {ev.text}{code}"


def _open_for_writing(option: str, path: str | os.PathLike, mode: str) -> IO[Any]:
    try:
        return open(path, mode)
    except OSError as exc:
        raise UserError(f"{option} {str(path)!r}: cannot write there ({exc.strerror or exc})") from None


class JsonlEventLog:
    """``--events FILE``: one event a line, as shared.wire.encode_json writes it (overwrites FILE)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = path
        self._file: IO[bytes] | None = _open_for_writing("--events", path, "wb")
        self.written = 0

    def telemetry(self, tel: Telemetry) -> None:
        pass  # events only

    def event(self, ev: Event) -> None:
        if self._file is not None:
            self._file.write(encode_json(ev) + b"\n")
            self.written += 1

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        f, self._file = self._file, None
        if f is not None:
            f.flush()
            os.fsync(f.fileno())
            f.close()


class RerunLog:
    """``--record FILE.rrd``: telemetry scalars and events on the robot_time timeline (see the module doc).

    Telemetry is buffered and sent as columns (one ``send_columns`` per entity
    per batch, not one ``log`` per value), at the latest every BATCH_S of the
    monitor's clock or BATCH_SAMPLES messages; events are logged at once.
    """

    BATCH_S = 0.5
    BATCH_SAMPLES = 500

    def __init__(self, path: str | os.PathLike, recording_id: str | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        import rerun as rr  # only when recording: it is a heavy import

        # check the path ourselves: rerun reports a bad one on its own thread, not here
        _open_for_writing("--record", path, "ab").close()
        self._rr = rr
        self._clock = clock
        self.path = path
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        self.rec.save(str(path))
        self.logged = 0
        self._pending: dict[str, tuple[list[float], list[float]]] = {}  # entity -> (robot times, values)
        self._pending_samples = 0
        self._last_send_s = clock()
        self._closed = False

    def telemetry(self, tel: Telemetry) -> None:
        base = f"robots/{tel.robot_id}"
        for path, value in telemetry_scalars(tel).items():
            times, values = self._pending.setdefault(f"{base}/{path}", ([], []))
            times.append(tel.stamp_s)
            values.append(value)
        self._pending_samples += 1
        self.logged += 1

    def event(self, ev: Event) -> None:
        rr, rec = self._rr, self.rec
        rec.set_time(ROBOT_TIME, duration=ev.stamp_s)
        rec.log(f"robots/{ev.robot_id}/events", rr.TextLog(event_text(ev), level=EVENT_LEVELS[ev.kind]))
        self.logged += 1

    def _send_pending(self) -> None:
        rr = self._rr
        for entity, (times, values) in self._pending.items():
            self.rec.send_columns(entity, indexes=[rr.TimeColumn(ROBOT_TIME, duration=times)],
                                  columns=rr.Scalars.columns(scalars=values))
        self._pending.clear()
        self._pending_samples = 0
        self._last_send_s = self._clock()

    def flush(self) -> None:
        """Send the buffered telemetry if the batch is due (rerun's own thread writes the file)."""
        if self._pending_samples and (self._pending_samples >= self.BATCH_SAMPLES
                                      or self._clock() - self._last_send_s >= self.BATCH_S):
            self._send_pending()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            if self._pending_samples:
                self._send_pending()
            self.rec.flush()
            self.rec.disconnect()  # writes the file's footer
