"""What an agent process really loads: no mock robot, no pymunk, no textual (docs/architecture.md).

tests/test_layers.py reads the imports; this starts fresh interpreters and reads ``sys.modules``,
which also sees what the layers' ``__init__`` modules and the dispatcher's by-name import pull in.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FORBIDDEN = ("pymunk", "textual", "robot_agent.drivers")  # module prefixes, on whole components


def forbidden_in(modules: list[str]) -> list[str]:
    return [name for name in modules if any(name == f or name.startswith(f + ".") for f in FORBIDDEN)]


# On PYTHONPATH, a sitecustomize that writes ``sys.modules`` to a file when the process exits: the
# process itself is then exactly ``python -m shared.cli ...``. (``-X importtime`` would not do: it
# does not log modules imported through importlib, as the dispatcher imports its subcommands.)
SITECUSTOMIZE = """\
import atexit, os, sys
_path = os.environ["STAIRPILOT_TEST_MODULES_OUT"]
atexit.register(lambda: open(_path, "w").write("\\n".join(sorted(sys.modules))))
"""


def modules_of_a_run(tmp_path: Path, *argv: str) -> tuple[subprocess.CompletedProcess, list[str]]:
    """Run ``python argv...`` from the repository; (the result, ``sys.modules`` at its exit, sorted)."""
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(SITECUSTOMIZE)
    out_file = tmp_path / "modules.txt"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(hook), str(REPO)]),
           "STAIRPILOT_TEST_MODULES_OUT": str(out_file)}
    out = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=120, cwd=REPO, env=env)
    assert out_file.exists(), out.stderr[-2000:]
    return out, out_file.read_text().split()


def test_stairpilot_agent_help_loads_no_mock_robot_pymunk_or_textual(tmp_path):
    # `python -m shared.cli` is the `stairpilot` script's entry point
    out, modules = modules_of_a_run(tmp_path, "-m", "shared.cli", "agent", "--help")
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith("usage: stairpilot agent") and "--robot-id" in out.stdout
    assert "sitecustomize" in modules and "robot_agent.node.cli" in modules  # hooked; the subcommand loaded by name
    assert forbidden_in(modules) == []


def test_the_agent_node_modules_load_no_mock_robot_pymunk_or_textual(tmp_path):
    out, modules = modules_of_a_run(tmp_path, "-c", "import robot_agent.node.agent_node, robot_agent.node.cli")
    assert out.returncode == 0, out.stderr[-2000:]
    assert "robot_agent.node.agent_node" in modules and "zenoh" in modules
    assert forbidden_in(modules) == []


def test_the_check_sees_a_forbidden_module_when_one_is_loaded(tmp_path):
    """The same check on a process that does load the mock robot: it is named."""
    _out, modules = modules_of_a_run(tmp_path, "-c", "import robot_agent.drivers.sim")
    found = forbidden_in(modules)
    assert "pymunk" in found and "robot_agent.drivers.sim" in found and "textual" not in found
