"""The session's journal: every line of the event log, kept in memory and in a JSON-lines file.

Each line is an :class:`Entry` (when, from whom, which category, the text as the
log shows it, and the robot's :class:`~shared.messages.Event` when it is one).
The log's filters are categories (:data:`SHOWN`): "phases and holds" keeps the
lines an operator must not miss from being pushed out by housekeeping.

The file is ``$XDG_STATE_HOME/stairpilot/console/<start>-<pid>.jsonl`` (or
``~/.local/state/stairpilot/...``): one JSON object per line, a ``session``
record first, flushed line by line so a crash keeps what was seen. A file that
cannot be written never stops the console: :attr:`Journal.write_error` says why.
Nothing here knows Textual; the file opens only in :meth:`Journal.open`.
"""

from __future__ import annotations

import enum
import json
import os
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import msgspec

from console import format as fmt
from shared.messages import Event, EventKind

APP_DIR = "stairpilot"
LOG_DIR = "console"
MAX_ENTRIES = 5000  # kept in memory for the log views; the file keeps every one


def state_dir(env: Mapping[str, str] | None = None) -> Path:
    """``$XDG_STATE_HOME/stairpilot``, or ``~/.local/state/stairpilot`` when it is unset or
    relative (the XDG base directory spec says to ignore a relative path)."""
    env = os.environ if env is None else env
    base = env.get("XDG_STATE_HOME", "")
    root = Path(base) if base and os.path.isabs(base) else Path(env.get("HOME") or Path.home()) / ".local" / "state"
    return root / APP_DIR


def log_dir(env: Mapping[str, str] | None = None) -> Path:
    """Where the console's session journals go."""
    return state_dir(env) / LOG_DIR


class Category(str, enum.Enum):
    PHASE = "phase"  # a phase change, a mission summary
    HOLD = "hold"  # a hold, a reset, an abort or a pause, a ground-truth failure
    COMMAND = "command"  # what became of a command: accepted, refused, failed; a refusal event
    NOTE = "note"  # housekeeping: "sent, waiting", control changes, info, the console's own notes


class Shown(str, enum.Enum):
    """The log's filters."""

    KEY = "phases and holds"
    ALL = "everything"


SHOWN: dict[Shown, frozenset[Category]] = {
    Shown.KEY: frozenset({Category.PHASE, Category.HOLD}),
    Shown.ALL: frozenset(Category),
}

EVENT_CATEGORIES = {
    EventKind.PHASE: Category.PHASE,
    EventKind.HOLD: Category.HOLD,
    EventKind.RESET: Category.HOLD,
    EventKind.REFUSAL: Category.COMMAND,
    EventKind.CONTROL: Category.NOTE,
    EventKind.INFO: Category.NOTE,
    EventKind.PAUSE: Category.HOLD,  # an automatic pause and its end: beside the holds, under "phases and holds"
}


def next_filter(shown: Shown) -> Shown:
    members = list(Shown)
    return members[(members.index(shown) + 1) % len(members)]


@dataclass(frozen=True)
class Entry:
    """One line of the log."""

    epoch_s: float  # local wall-clock time it was seen (s since the epoch)
    source: str  # "robot" or "console"
    category: Category
    text: str  # the line as shown, with its local time
    style: str = ""
    event: Event | None = None  # the robot's event, for robot lines
    data: Mapping[str, Any] | None = None  # structured content (a mission summary)

    def shown_in(self, shown: Shown) -> bool:
        return self.category in SHOWN[shown]

    def record(self) -> dict[str, Any]:
        """The JSON object of this line in the file."""
        out: dict[str, Any] = {"record": self.source, "time": iso_time(self.epoch_s), "epoch_s": self.epoch_s,
                               "category": self.category.value, "text": self.text}
        if self.event is not None:
            out["event"] = msgspec.to_builtins(self.event)
        if self.data is not None:
            out["data"] = dict(self.data)
        return out


def iso_time(epoch_s: float) -> str:
    """Local time with its UTC offset, to the millisecond: ``2026-05-04T13:21:46.120+02:00``."""
    local = time.localtime(epoch_s)
    offset = time.strftime("%z", local)
    millis = round((epoch_s % 1.0) * 1000.0) % 1000
    return f"{time.strftime('%Y-%m-%dT%H:%M:%S', local)}.{millis:03d}{offset[:3]}:{offset[3:]}"


def robot_entry(event: Event, received_epoch_s: float) -> Entry:
    return Entry(received_epoch_s, "robot", EVENT_CATEGORIES.get(event.kind, Category.NOTE),
                 fmt.event_line(event, received_epoch_s),
                 event=event)


def console_entry(text: str, epoch_s: float, style: str = "dim", category: Category = Category.NOTE,
                  data: Mapping[str, Any] | None = None) -> Entry:
    return Entry(epoch_s, "console", category, f"{fmt.clock_time(epoch_s)} console    {text}", style, data=data)


def file_name(started_epoch_s: float, pid: int) -> str:
    """``20260504-132143-12345.jsonl``: sorts by start time, unique per process."""
    return f"{time.strftime('%Y%m%d-%H%M%S', time.localtime(started_epoch_s))}-{pid}.jsonl"


class Journal:
    """The session's log lines, newest last; listeners hear of each new one (on the caller's thread)."""

    def __init__(self, max_entries: int = MAX_ENTRIES) -> None:
        self.entries: deque[Entry] = deque(maxlen=max_entries)
        self.path: Path | None = None
        self.write_error = ""
        self._file: IO[str] | None = None
        self._listeners: list[Callable[[Entry], None]] = []

    # ------------------------------------------------------------ the file

    def open(self, directory: Path, session: Mapping[str, Any], started_epoch_s: float,
             pid: int | None = None) -> Path | None:
        """Start the file in ``directory`` (made, private to the user, if missing) with a ``session``
        record; then every entry so far. Returns its path, or None (see :attr:`write_error`)."""
        path = directory / file_name(started_epoch_s, os.getpid() if pid is None else pid)
        try:
            directory.mkdir(parents=True, exist_ok=True, mode=0o700)
            self._file = path.open("a", encoding="utf-8")
        except OSError as exc:
            self.write_error = f"cannot write the session log {path}: {exc.strerror or exc}"
            return None
        self.path = path
        self._write({"record": "session", "time": iso_time(started_epoch_s), "epoch_s": started_epoch_s,
                     **dict(session)})
        for entry in self.entries:
            self._write(entry.record())
        return path

    def _write(self, obj: Mapping[str, Any]) -> None:
        if self._file is None:
            return
        try:
            self._file.write(json.dumps(obj, ensure_ascii=False, allow_nan=False) + "\n")
            self._file.flush()
        except (OSError, ValueError) as exc:
            self.write_error = f"cannot write the session log {self.path}: {exc}"
            self._close_file()

    def _close_file(self) -> None:
        f, self._file = self._file, None
        if f is not None:
            try:
                f.close()
            except OSError:
                pass

    def close(self, ended_epoch_s: float | None = None) -> None:
        """End the file with an ``end`` record."""
        if ended_epoch_s is not None:
            self._write({"record": "end", "time": iso_time(ended_epoch_s), "epoch_s": ended_epoch_s})
        self._close_file()

    # ------------------------------------------------------------ the lines

    def add(self, entry: Entry) -> Entry:
        self.entries.append(entry)
        self._write(entry.record())
        for listener in list(self._listeners):
            listener(entry)
        return entry

    def shown(self, shown: Shown, last: int | None = None) -> list[Entry]:
        """The entries a filter shows, oldest first (the newest ``last`` of them)."""
        picked = [e for e in self.entries if e.shown_in(shown)]
        return picked if last is None else picked[-last:]

    def listen(self, listener: Callable[[Entry], None]) -> None:
        self._listeners.append(listener)

    def unlisten(self, listener: Callable[[Entry], None]) -> None:
        if listener in self._listeners:
            self._listeners.remove(listener)


def read_records(path: Path) -> Iterable[dict[str, Any]]:
    """The objects of a journal file, in order (for tests and tools)."""
    with path.open(encoding="utf-8") as f:
        for line in f:
            if line.strip():
                yield json.loads(line)
