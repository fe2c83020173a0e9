"""``stairpilot console``: its flags, and bad input as one line with exit 2 (before any TUI starts)."""

from __future__ import annotations

import pytest

from console.cli import default_operator, initial_form
from shared.cli import main
from shared import keys
from shared.security import policy
from shared.zenoh_config import load_config_file, make_config


def test_help_names_the_flags(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["console", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for flag in ("--robot-id", "--operator", "--observer", "--zenoh-port", "--zenoh-config", "--stairs"):
        assert flag in out


@pytest.mark.parametrize("args, words", [
    (["--operator", "bad id!"], "--operator 'bad id!' is not allowed"),
    (["--operator", "me@host"], "--operator 'me@host' is not allowed"),  # no '@' in a key chunk
    (["--robot-id", "a/b"], "--robot-id"),
    (["--stairs", "no-such-stairs"], "no-such-stairs"),
    (["--robot", "no-such-robot"], "no-such-robot"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, args, words):
    assert main(["console", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err


def test_the_default_operator_is_a_valid_key_name_and_an_observer_gets_its_own():
    me, watcher = default_operator(), default_operator(observer=True)
    assert keys.check_name(me) and keys.check_name(watcher) and me != watcher  # it goes into the keys


def test_with_a_certificate_the_default_operator_is_its_name(tmp_path):
    assert main(["keys", "init", str(tmp_path / "k"), "--robot", "r1", "--operator", "alice"]) == 0
    config = load_config_file(tmp_path / "k" / "alice.json5")
    assert default_operator(False, config) == "alice"  # the only name the router lets it use


def test_open_loopback_is_what_the_console_warns_of(tmp_path):
    assert main(["keys", "init", str(tmp_path / "k"), "--robot", "r1", "--operator", "alice"]) == 0
    assert policy.open_loopback(None)  # this machine's loopback defaults
    assert policy.open_loopback(make_config(connect_ports=[7448]))
    assert not policy.open_loopback(load_config_file(tmp_path / "k" / "alice.json5"))  # tls, mTLS


def test_a_stair_profile_fills_the_form_in_degrees_and_millimetres():
    assert initial_form("paper-30-200") == {"incline": "30", "pitch": "200", "steps": "4"}
    assert initial_form(None) is None
