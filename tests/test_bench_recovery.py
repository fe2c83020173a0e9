"""``stairpilot bench recovery`` on a few seeds (the full sweep, 20 seeds x 6, is the benchmark)."""

from __future__ import annotations

import pytest

from robot_agent.bench import recovery
from robot_agent.bench.cli import parse_conditions
from shared.errors import UserError
from shared.messages import Direction
from shared.profiles import load_robot

KENAF = load_robot("kenaf")


@pytest.mark.slow
def test_a_few_seeds_each_way_recover_both_ways_and_print_a_table():
    seeds = [0, 1, 2, 3]  # one abort in each descending phase, three of the four ascending ones
    out = recovery.run(KENAF, [("paper-30-200", Direction.ASCEND), ("paper-30-200", Direction.DESCEND)], seeds)
    assert out["misses"] == [] and out["acceptance"]
    up, down = out["rows"]
    assert up["continue"] == up["retreat"] == 4 == down["continue"] == down["retreat"]
    assert set(down["held_in"]) == {"descend_ready", "pitch_up_descend", "normal_climbing_down", "pitch_down_descend"}
    assert set(up["held_in"]) == {"pitch_up_ascend", "normal_climbing_up", "pitch_down_ascend"}
    assert out["table"][2].split()[:4] == ["paper-30-200", "ascend", "4/4", "4/4"]


def test_conditions_parse_with_or_without_a_direction():
    assert parse_conditions("paper-45-200:descend,paper-30-300") == [
        ("paper-45-200", Direction.DESCEND), ("paper-30-300", Direction.ASCEND), ("paper-30-300", Direction.DESCEND)]
    assert len(parse_conditions("all")) == 6
    with pytest.raises(UserError, match="sideways"):
        parse_conditions("paper-30-200:sideways")
