"""The rerun key: open a viewer where there is a display, else say how to connect one. Never blocks.

The agent and the simulator stream to a viewer with ``--rerun connect`` (to
``shared.rerun_target.DEFAULT_VIEWER_URL``, ``rerun+http://127.0.0.1:9876/proxy``,
unless given another address), so the
console's part is to start that viewer — ``rerun`` with no arguments listens
there — or, on a machine without a display (SSH), to tell the operator how
to view the robot elsewhere. :func:`viewer_plan` decides (pure);
:class:`ViewerLauncher` carries it out with a detached ``Popen`` that
returns at once.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from shared.rerun_target import DEFAULT_VIEWER_PORT, DEFAULT_VIEWER_URL, DEFAULT_WEB_PORT


@dataclass(frozen=True)
class ViewerPlan:
    """``spawn`` (with ``argv``) or ``instructions``; ``text`` is what the operator reads."""

    kind: str
    text: str
    argv: tuple[str, ...] = ()


def has_display(env: Mapping[str, str]) -> bool:
    return bool(env.get("DISPLAY", "").strip() or env.get("WAYLAND_DISPLAY", "").strip())


def find_rerun(which: Callable[[str], str | None] = shutil.which) -> str | None:
    """The ``rerun`` executable: beside this interpreter (the venv's) first, else on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.is_file() else which("rerun")


def _how_to_stream(robot_id: str | None) -> str:
    rid = robot_id or "ID"
    return (f"start the agent and the simulator with --rerun connect (e.g. `stairpilot agent --robot-id {rid} "
            f"--rerun connect`, `stairpilot sim --robot-id {rid} --rerun connect`)")


def viewer_plan(env: Mapping[str, str], rerun_exe: str | None, robot_id: str | None) -> ViewerPlan:
    """What the rerun key should do here."""
    if not has_display(env):
        return ViewerPlan("instructions", (
            "no display here (DISPLAY/WAYLAND_DISPLAY unset): for rerun's web viewer start the robot with "
            f"--rerun serve (`stairpilot demo --rerun serve` shows its URL on the status line; ports "
            f"{DEFAULT_WEB_PORT} and {DEFAULT_VIEWER_PORT} on 127.0.0.1, `ssh -L` both to view from elsewhere); "
            "or on a machine with a display run `rerun` "
            f"(it listens on port {DEFAULT_VIEWER_PORT}), forward that port to this one "
            f"(`ssh -R {DEFAULT_VIEWER_PORT}:127.0.0.1:{DEFAULT_VIEWER_PORT} this-host`), then {_how_to_stream(robot_id)}; "
            "or record with `stairpilot monitor --record run.rrd` and open it with `rerun run.rrd`"))
    if rerun_exe is None:
        return ViewerPlan("instructions", "the `rerun` viewer is not installed here (pip package rerun-sdk); "
                          f"install it, run `rerun`, then {_how_to_stream(robot_id)}")
    return ViewerPlan("spawn", f"rerun viewer opened, listening on {DEFAULT_VIEWER_URL}: {_how_to_stream(robot_id)}",
                      (rerun_exe,))


class ViewerLauncher:
    """Starts at most one viewer at a time, detached; the viewer outlives the console."""

    def __init__(self, env: Mapping[str, str] | None = None,
                 popen: Callable[..., subprocess.Popen] = subprocess.Popen) -> None:
        self.env = dict(os.environ if env is None else env)
        self._popen = popen
        self.process: subprocess.Popen | None = None

    def open(self, robot_id: str | None) -> tuple[bool, str]:
        """Carry out the plan: (True if a viewer runs now, what to tell the operator)."""
        if self.process is not None and self.process.poll() is None:
            return True, f"the rerun viewer is already open (pid {self.process.pid}); {_how_to_stream(robot_id)}"
        plan = viewer_plan(self.env, find_rerun(), robot_id)
        if plan.kind != "spawn":
            return False, plan.text
        try:
            self.process = self._popen(list(plan.argv), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                       stderr=subprocess.DEVNULL, start_new_session=True, env=self.env)
        except OSError as exc:
            return False, f"could not start the rerun viewer ({plan.argv[0]}): {exc}"
        return True, f"{plan.text} (pid {self.process.pid})"
