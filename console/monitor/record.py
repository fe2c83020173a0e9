"""Recording sinks of ``stairpilot monitor``: events as JSON lines, telemetry and events to rerun.

Both get every message the monitor drained, in arrival order, with its arrival
time on the monitor's clock. The loop calls ``flush()`` after every drain (the
events file is then on disk; the rerun telemetry batch goes out at most every
RerunLog.BATCH_S) and ``close()`` on every way out, SIGTERM included, which
writes whatever is left.

Rerun: one recording stream (application id ``stairpilot``) in the shared
scheme of :mod:`shared.rerun_log` — per robot, ``robots/<id>/estimate/…``,
``flippers/…``, ``tracks/…``, ``progress/…``, ``supervisor/hold``,
``link/sensor_age_ms`` (telemetry_scalars) and the ``log/phases`` and
``log/events`` TextLogs — on the ``robot_time`` timeline (the agent's
``stamp_s``: the base the agent and the simulator log on too) and the
``wall_clock`` timeline (when the message arrived here). The sink is any
``--rerun`` target (``save=FILE``, ``serve``, ``connect``); ``--record FILE`` is
``save=FILE``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import IO, Any

from shared.errors import UserError
from shared.messages import Event, Telemetry
from shared.rerun_target import RerunTarget
from shared.wire import encode_json

APPLICATION_ID = "stairpilot"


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

    def telemetry(self, tel: Telemetry, received_s: float | None = None) -> None:
        pass  # events only

    def event(self, ev: Event, received_s: float | None = None) -> None:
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
    """Telemetry scalars and events of every robot seen, in the shared scheme (see the module doc).

    Telemetry is buffered and sent as columns (one ``send_columns`` per entity
    per batch, not one ``log`` per value), at the latest every BATCH_S of the
    monitor's clock or BATCH_SAMPLES messages; events are logged at once. A robot
    seen for the first time gets its series' styles and the blueprint is sent again
    with a view of it. ``clock``: the monitor's monotonic clock, the one arrival
    times are taken on (mapped to wall time for the ``wall_clock`` timeline).
    """

    BATCH_S = 0.5
    BATCH_SAMPLES = 500

    def __init__(self, target: RerunTarget | str | os.PathLike, recording_id: str | None = None,
                 clock: Callable[[], float] = time.monotonic, warn: Callable[[str], None] | None = None) -> None:
        import rerun as rr  # only when recording: it is a heavy import

        from shared import rerun_log

        if not isinstance(target, RerunTarget):
            target = RerunTarget("save", str(target))
        self._rr, self._log = rr, rerun_log
        self._clock = clock
        self._wall = rerun_log.WallClock(mono=clock)
        self.target = target
        self.path = target.where if target.kind == "save" else target.save
        try:
            recording = rerun_log.open_recording(target, recording_id or f"monitor-{os.getpid()}", warn=warn)
        except UserError as exc:
            raise UserError(str(exc).replace("--rerun save=", "--record ", 1) if target.kind == "save" else str(exc)) \
                from None
        if recording is None:
            raise UserError(f"--rerun {target.kind}: no rerun sink could be opened (see the line above)")
        self.recording = recording
        self.rec = recording.rec
        self.logged = 0
        self.robots: list[str] = []
        self._pending: dict[str, tuple[list[float], list[float], list[float]]] = {}  # entity -> times, walls, values
        self._pending_samples = 0
        self._last_send_s = clock()
        self._closed = False

    def _robot(self, robot_id: str) -> None:
        if robot_id in self.robots:
            return
        self.robots.append(robot_id)
        self._log.log_view_coordinates(self.rec, robot_id)
        self._log.log_series_styles(self.rec, robot_id, self._log.TELEMETRY_SERIES)
        self.rec.send_blueprint(self._log.blueprint(self.robots))

    def _wall_of(self, received_s: float | None) -> float:
        return self._wall(self._clock() if received_s is None else received_s)

    def telemetry(self, tel: Telemetry, received_s: float | None = None) -> None:
        self._robot(tel.robot_id)
        wall = self._wall_of(received_s)
        for leaf, value in self._log.telemetry_scalars(tel).items():
            times, walls, values = self._pending.setdefault(self._log.robot_path(tel.robot_id, leaf), ([], [], []))
            times.append(tel.stamp_s)
            walls.append(wall)
            values.append(value)
        self._pending_samples += 1
        self.logged += 1

    def event(self, ev: Event, received_s: float | None = None) -> None:
        rr, rec, log = self._rr, self.rec, self._log
        self._robot(ev.robot_id)
        log.set_times(rec, robot_time_s=ev.stamp_s, wall_s=self._wall_of(received_s))
        rec.log(log.robot_path(ev.robot_id, log.event_leaf(ev)), rr.TextLog(log.event_text(ev),
                                                                            level=log.EVENT_LEVELS[ev.kind]))
        self.logged += 1

    def _send_pending(self) -> None:
        rr, log = self._rr, self._log
        for entity, (times, walls, values) in self._pending.items():
            self.rec.send_columns(entity, indexes=[rr.TimeColumn(log.ROBOT_TIME, duration=times),
                                                   rr.TimeColumn(log.WALL_CLOCK, timestamp=walls)],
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
            self.recording.close()  # flushed; a file gets its footer; a served web viewer stops
