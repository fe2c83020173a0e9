"""The session journal: where it is kept, what each line records, the log's filters (pure, plain pytest)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from console.journal import (
    Category,
    Journal,
    Shown,
    console_entry,
    file_name,
    iso_time,
    log_dir,
    next_filter,
    read_records,
    robot_entry,
    state_dir,
)
from shared.messages import Event, EventKind, Phase


def event(kind: EventKind, text: str, seq: int = 1) -> Event:
    return Event(robot_id="r1", seq=seq, stamp_s=12.5, kind=kind, phase=Phase.IDLE, text=text)


def test_the_state_directory_follows_xdg_and_falls_back_to_local_state():
    assert state_dir({"XDG_STATE_HOME": "/var/x", "HOME": "/home/u"}) == Path("/var/x/stairpilot")
    assert state_dir({"HOME": "/home/u"}) == Path("/home/u/.local/state/stairpilot")
    # the XDG spec: a relative path is invalid and ignored
    assert state_dir({"XDG_STATE_HOME": "rel/dir", "HOME": "/home/u"}) == Path("/home/u/.local/state/stairpilot")
    assert log_dir({"XDG_STATE_HOME": "/var/x"}) == Path("/var/x/stairpilot/console")


def test_file_names_sort_by_start_and_differ_by_process():
    a, b = file_name(1_700_000_000.0, 11), file_name(1_700_000_000.0, 12)
    assert a.endswith("-11.jsonl") and a != b and a[:15] == b[:15]
    assert iso_time(1_700_000_000.25)[-10:-6] == ".250"


def test_the_filter_keeps_phases_and_holds_from_being_pushed_out_by_housekeeping():
    j = Journal()
    phase = j.add(robot_entry(event(EventKind.PHASE, "idle → armed: armed to ascend"), 1.0))
    j.add(robot_entry(event(EventKind.INFO, "stairs set"), 1.0))
    hold = j.add(robot_entry(event(EventKind.HOLD, "safe hold: abort (operator abort)"), 2.0))
    for k in range(50):
        j.add(console_entry(f"take_control: sent, waiting {k}", 3.0))
    j.add(console_entry("arm: refused", 3.0, category=Category.COMMAND))
    assert j.shown(Shown.KEY) == [phase, hold]
    assert len(j.shown(Shown.ALL)) == 54 and len(j.shown(Shown.ALL, last=5)) == 5
    assert next_filter(Shown.KEY) is Shown.ALL and next_filter(Shown.ALL) is Shown.KEY


def test_every_line_goes_to_the_file_after_a_session_record(tmp_path):
    j = Journal()
    j.add(console_entry("before the file opened", 1.0))
    path = j.open(tmp_path / "deep" / "dir", {"operator": "op-a"}, 1_700_000_000.0, pid=7)
    assert path is not None and path.parent == tmp_path / "deep" / "dir"
    assert os.stat(path.parent).st_mode & 0o777 == 0o700  # the user's own
    j.add(robot_entry(event(EventKind.HOLD, "safe hold: abort (operator abort by op-b)", seq=4), 2.0))
    j.close(3.0)
    records = list(read_records(path))
    assert [r["record"] for r in records] == ["session", "console", "robot", "end"]
    assert records[0]["operator"] == "op-a"
    robot = records[2]
    assert robot["category"] == "hold" and robot["event"]["kind"] == "hold" and robot["event"]["seq"] == 4
    assert "op-b" in robot["text"] and robot["event"]["text"].endswith("by op-b)")
    assert all(json.loads(line) for line in path.read_text().splitlines())  # one object a line


def test_a_file_that_cannot_be_written_never_stops_the_log(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    j = Journal()
    assert j.open(blocker / "sub", {}, 1.0) is None  # a file where the directory should be
    assert "cannot write the session log" in j.write_error
    j.add(console_entry("still logged", 2.0))
    assert [e.text.endswith("still logged") for e in j.entries] == [True]


def test_every_event_kind_has_a_category_so_no_event_can_stop_the_console():
    from console.journal import EVENT_CATEGORIES
    from shared.messages import EventKind

    assert set(EVENT_CATEGORIES) == set(EventKind)  # a new kind (e.g. pause) must be placed, not crash the log


def test_every_event_kind_has_a_colour_in_the_event_log():
    from console.widgets.event_log import KIND_STYLES

    assert set(KIND_STYLES) == set(EventKind)  # a pause event crashed the demo's console with a KeyError
    assert KIND_STYLES[EventKind.PAUSE] != KIND_STYLES[EventKind.HOLD]  # a pause is not shown as a hold
