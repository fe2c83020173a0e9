"""One robot's traffic recorded to a ROS 2 MCAP file as it arrives (``--mcap FILE`` of
``stairpilot monitor`` and ``stairpilot mission --live``).

:class:`McapTap` subscribes a robot's telemetry, events, sensor frames
(``hw/sensors``) and actuator commands (``hw/actuators``); the callbacks only
queue ``(kind, payload bytes, arrival time)``; a writer thread of its own
decodes and writes them through :class:`shared.ros2.mcap_record.McapRecorder`
(topics ``/stairpilot/telemetry``, ``/stairpilot/events``,
``/stairpilot/sensor_frames``, ``/stairpilot/actuator_commands``), log and
publish time = the arrival at this process (ns since the UNIX epoch), so the
file's timeline is the wall clock. Foxglove, ``mcap_ros2.reader`` and
``rerun mcap convert`` open it (docs/ros2.md, "Recordings").

Sensor frames with a NaN reading are recorded as they are (the agent holds on
them; a recording should show why); anything else that does not decode is
counted, not written. Subscribing ``hw/sensors`` means 200 Hz frames come to
this process: record on the robot's machine or through a link that can carry
them (docs/zenoh.md).
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import zenoh

from shared import keys
from shared.errors import UserError
from shared.messages import ActuatorCommand, Event, SensorFrame, Telemetry, WireError
from shared.wire import decode

__all__ = ["McapTap", "KINDS", "check_mcap_path"]

WRITE_PERIOD_S = 0.05  # the writer drains the queue this often
QUEUE_CAPACITY = 400_000  # undrained messages (~16 min of everything at 400/s); then the oldest go
# what is subscribed, in the order the summary lists it: (kind, key of the robot, message type)
KINDS: tuple[tuple[str, Callable[[str], str], type], ...] = (
    ("telemetry", keys.telemetry, Telemetry),
    ("events", keys.events, Event),
    ("sensor_frames", keys.sensors, SensorFrame),
    ("actuator_commands", keys.actuators, ActuatorCommand),
)
_LENIENT_FRAME = msgspec.msgpack.Decoder(SensorFrame)


def check_mcap_path(option: str, path: str | os.PathLike) -> Path:
    """``path`` if it names a writable ``.mcap`` file, else a one-line UserError naming ``option``."""
    p = Path(path)
    if p.suffix != ".mcap":
        raise UserError(f"{option} {str(path)!r} is not allowed; name an MCAP file ending in .mcap")
    try:
        with open(p, "ab"):
            pass
    except OSError as exc:
        raise UserError(f"{option} {str(path)!r}: cannot write there ({exc.strerror or exc})") from None
    return p


def _decoded(kind: str, type_: type, payload: bytes) -> Any:
    try:
        return decode(payload, type_)
    except WireError as exc:
        if type_ is SensorFrame and exc.kind == "nonfinite":
            return _LENIENT_FRAME.decode(payload)  # a NaN reading: recorded as the agent saw it
        raise


class McapTap:
    """Records one robot's telemetry, events, sensor frames and actuator commands to ``path``.

    ``open()`` subscribes and starts the writer; ``close()`` undeclares, writes what is
    left and finishes the file (idempotent). ``received`` and ``written`` count per kind;
    ``undecodable`` and ``overflowed`` count what was not written.
    """

    def __init__(self, session: zenoh.Session, robot_id: str, path: str | os.PathLike,
                 *, clock_ns: Callable[[], int] = time.time_ns) -> None:
        from shared.ros2.mcap_record import McapRecorder

        self.robot_id = keys.check_robot_id(robot_id)
        self.path = check_mcap_path("--mcap", path)
        self._session = session
        self._clock_ns = clock_ns
        self._recorder = McapRecorder(self.path)
        self._lock = threading.Lock()
        self._queue: deque[tuple[int, bytes, int]] = deque(maxlen=QUEUE_CAPACITY)
        self._subs: list[Any] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self.received = {kind: 0 for kind, _k, _t in KINDS}
        self.written = {kind: 0 for kind, _k, _t in KINDS}
        self.undecodable = 0
        self.overflowed = 0
        self._closed = False

    def open(self) -> McapTap:
        if self._subs:
            return self
        self._recorder.start()
        for i, (_kind, key_of, _type) in enumerate(KINDS):
            self._subs.append(self._session.declare_subscriber(key_of(self.robot_id), self._callback(i)))
        self._thread.start()
        return self

    def _callback(self, index: int) -> Callable[[zenoh.Sample], None]:
        kind = KINDS[index][0]

        def on_sample(sample: zenoh.Sample) -> None:  # zenoh thread: copy and queue only
            item = (index, sample.payload.to_bytes(), self._clock_ns())
            with self._lock:
                if len(self._queue) == self._queue.maxlen:
                    self.overflowed += 1
                self._queue.append(item)
                self.received[kind] += 1
        return on_sample

    def _drain(self) -> None:
        with self._lock:
            items = list(self._queue)
            self._queue.clear()
        for index, payload, t_ns in items:
            kind, _key, type_ = KINDS[index]
            try:
                msg = _decoded(kind, type_, payload)
            except WireError:
                self.undecodable += 1
                continue
            self._recorder.write(msg, t_ns)
            self.written[kind] += 1

    def _run(self) -> None:
        while not self._stop.wait(WRITE_PERIOD_S):
            self._drain()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for sub in self._subs:
            try:
                sub.undeclare()
            except zenoh.ZError:
                pass  # the session closed first
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        self._drain()
        self._recorder.close()

    def __enter__(self) -> McapTap:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def summary(self) -> str:
        """One line: what was written where, and what was not."""
        parts = ", ".join(f"{kind.replace('_', ' ')} {n}" for kind, n in self.written.items())
        return (f"{sum(self.written.values())} message(s) recorded to {self.path} ({parts}); "
                f"{self.undecodable} undecodable, {self.overflowed} dropped")
