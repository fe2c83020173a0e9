"""The rerun key: spawn a viewer only where a display exists, else tell how to connect; never wait."""

from __future__ import annotations

from console.viewer import ViewerLauncher, has_display, viewer_plan


def test_without_a_display_the_operator_is_told_how_to_connect():
    plan = viewer_plan({}, "/usr/bin/rerun", "kenaf-1")
    assert plan.kind == "instructions" and not plan.argv
    assert "--rerun connect" in plan.text and "kenaf-1" in plan.text and "9876" in plan.text


def test_with_a_display_the_viewer_is_spawned():
    plan = viewer_plan({"WAYLAND_DISPLAY": "wayland-0"}, "/opt/rerun", "r1")
    assert plan.kind == "spawn" and plan.argv == ("/opt/rerun",)
    assert has_display({"DISPLAY": ":0"}) and not has_display({"DISPLAY": "  "})


def test_with_a_display_but_no_viewer_it_says_what_to_install():
    assert "rerun-sdk" in viewer_plan({"DISPLAY": ":0"}, None, "r1").text


class FakeProcess:
    pid = 4242

    def __init__(self) -> None:
        self.running = True

    def poll(self):
        return None if self.running else 0


def test_the_launcher_starts_detached_and_only_once_while_it_runs(monkeypatch):
    calls = []
    proc = FakeProcess()

    def popen(argv, **kw):
        calls.append((argv, kw))
        return proc

    monkeypatch.setattr("console.viewer.find_rerun", lambda: "/opt/rerun")
    launcher = ViewerLauncher(env={"DISPLAY": ":0"}, popen=popen)
    ok, text = launcher.open("r1")
    assert ok and "4242" in text
    argv, kw = calls[0]
    assert argv == ["/opt/rerun"] and kw["start_new_session"] and "stdin" in kw  # detached, no terminal
    ok, text = launcher.open("r1")
    assert ok and "already open" in text and len(calls) == 1
    proc.running = False
    launcher.open("r1")
    assert len(calls) == 2


def test_a_failed_start_is_one_message(monkeypatch):
    def popen(argv, **kw):
        raise PermissionError("denied")

    monkeypatch.setattr("console.viewer.find_rerun", lambda: "/opt/rerun")
    ok, text = ViewerLauncher(env={"DISPLAY": ":0"}, popen=popen).open("r1")
    assert not ok and "could not start" in text and "denied" in text
