"""The stairpilot command as a user runs it."""

import subprocess
import sys


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "shared.cli", *args], capture_output=True, text=True, timeout=60
    )


def test_help_lists_subcommands():
    out = run("--help")
    assert out.returncode == 0
    assert "profiles" in out.stdout


def test_unknown_subcommand_is_one_clear_error():
    out = run("fly")
    assert out.returncode == 2
    assert "invalid choice: 'fly'" in out.stderr
    assert "Traceback" not in out.stderr


def test_unknown_robot_profile_names_the_available_ones():
    out = run("profiles", "--robot", "nope")
    assert out.returncode == 2
    assert "no robot profile named 'nope'" in out.stderr
    assert "kenaf" in out.stderr
    assert "Traceback" not in out.stderr


def test_import_top_level_packages():
    out = subprocess.run(
        [sys.executable, "-c", "import console, robot_agent, shared"], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
