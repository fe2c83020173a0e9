"""shared.logs: one format on stderr, --log-level on every subcommand, one line for a bad level."""

from __future__ import annotations

import logging
import re
import subprocess
import sys

import pytest

from shared import logs
from shared.errors import UserError

LINE = re.compile(r"^\d\d:\d\d:\d\d\.\d{3} (DEBUG|INFO|WARNING|ERROR) stairpilot\.(\w+): (.*)$")


def test_a_node_logs_one_line_in_the_one_format_to_the_stderr_of_the_moment(capsys):
    logs.setup("info")
    logs.node_logger("sim").info("ready: %s", "robot kenaf")
    logs.node_logger("sim").debug("not at info")
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and (m := LINE.match(err[0])) and m.groups() == ("INFO", "sim", "ready: robot kenaf")


def test_the_level_filters_and_a_bad_level_is_one_clear_error(capsys):
    logs.setup("warning")
    logs.node_logger("agent").info("hidden")
    logs.node_logger("agent").warning("shown")
    assert [LINE.match(line).group(3) for line in capsys.readouterr().err.splitlines()] == ["shown"]
    with pytest.raises(UserError, match="--log-level 'loud' is not a level; use one of debug, info, warning, error"):
        logs.setup("loud")
    logs.setup("info")
    assert logging.getLogger("stairpilot").level == logging.INFO


def test_every_subcommand_takes_log_level_and_refuses_a_bad_one_in_one_line():
    out = subprocess.run([sys.executable, "-m", "shared.cli", "plan", "--incline", "30", "--pitch", "200",
                          "--steps", "4", "--log-level", "loud"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "stairpilot plan: error: --log-level 'loud' is not a level; use one of debug, info, warning, error"]
