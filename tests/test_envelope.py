"""`stairpilot bench envelope` without its campaign: the pool keeps order, verdicts and the
summary follow the acceptance lines, the picture is written, and the physics-only planner is
reachable from the bench only (no command, wire message, console or CLI flag)."""

from __future__ import annotations

import argparse
import ast
import json
import pathlib

import pytest

from robot_agent.bench import envelope as env
from robot_agent.bench.pool import parse_jobs, run_all
from robot_agent.laws.plan import plan, plan_physics_only
from shared.errors import UserError
from shared.messages import Direction
from shared.profiles import load_robot, stairs_from_values

ROOT = pathlib.Path(__file__).resolve().parent.parent
KENAF = load_robot("kenaf")


def square_after_a_while(x: int) -> int:
    import time

    time.sleep(0.01 * (5 - x % 5))  # later items finish first
    return x * x


def test_the_pool_returns_results_in_the_order_of_the_items_whatever_the_jobs():
    items = list(range(10))
    assert run_all(square_after_a_while, items, 2) == run_all(square_after_a_while, items, 1) == [x * x for x in items]


@pytest.mark.parametrize("text", ["0", "-1", "two", "1.5"])
def test_bad_jobs_are_one_line_errors(text):
    with pytest.raises(UserError, match="--jobs"):
        parse_jobs(text)


def test_grid_values_parse_and_refuse():
    assert env.parse_values("--inclines", "20-45:5") == [20, 25, 30, 35, 40, 45]
    assert env.parse_values("--pitches", "150,300-400:50") == [150, 300, 350, 400]
    with pytest.raises(UserError, match="--pitches"):
        env.parse_values("--pitches", "400-300:50")
    assert env.parse_directions("both") == list(Direction)
    with pytest.raises(UserError, match="--directions"):
        env.parse_directions("sideways")


def done(clearance=100.0, peak=0.5, outcome="completed", failures=()):
    return {"outcome": outcome, "reason": outcome, "failures": [{"mode": m, "t_s": 1.0, "detail": ""} for m in failures],
            "peak_accel_g": peak, "clearance_mm": clearance, "max_free_fall_mm": 0.0, "duration_s": 40.0}


def test_verdicts_follow_the_acceptance_lines():
    assert env.verdict(True, [done(), done()]) == "accepted_completed"
    assert env.verdict(True, [done(), done(outcome="failed", failures=("slipping",))]) == "accepted_failed"
    # a refusal is false only if physics completes every seed with at least 30 mm to spare
    assert env.verdict(False, [done(31.0), done(200.0)]) == "refused_physics_completes"
    assert env.verdict(False, [done(31.0), done(29.0)]) == "refused_physics_fails"
    assert env.verdict(False, [done(), done(outcome="aborted")]) == "refused_physics_fails"
    assert env.verdict(False, None) == "refused_unplannable"


def test_the_summary_counts_false_refusals_and_shock_on_accepted_cells():
    cells = [env.Cell(30, 200, Direction.ASCEND), env.Cell(30, 400, Direction.ASCEND),
             env.Cell(45, 200, Direction.DESCEND)]
    records = [env.cell_record(cells[0], [], True, [done(peak=0.6)]),
               env.cell_record(cells[1], ["too long"], False, [done(40.0, peak=0.4)]),
               env.cell_record(cells[2], [], True, [done(peak=1.2)])]
    s = env.summarise(records, baseline={("descend", 45, 200): 3.0, ("ascend", 30, 200): 1.2})
    assert s["false_refusals"] == 1 and s["false_refusal_share"] == pytest.approx(1 / 3, abs=1e-4)
    assert s["accepted_cells_that_fail"] == 0
    assert s["peak_accel_g_max_descend"] == 1.2
    assert s["accepted_cells_over_shock_goal"] == ["descend 45°/200 mm: 1.20 g"]
    assert s["baseline_over_1_5_g_cells"] == 1 and s["shock_reduction_min_where_baseline_over_1_5_g"] == 2.5
    assert s["acceptance"] == {"no_accepted_cell_fails": True, "false_refusals_within_budget": False,
                               "shock_goal_on_accepted_cells": False}


def test_table_and_picture_of_a_result(tmp_path):
    cells = [env.Cell(t, p, d) for d in Direction for t in (30, 45) for p in (200, 400)]
    records = [env.cell_record(c, [] if c.pitch_mm < 400 else ["too long"], c.pitch_mm < 400,
                               [done(peak=0.5 + c.incline_deg / 100)]) for c in cells]
    result = {"robot": "kenaf", "steps": 4, "seeds": [0], "noise": "default", "inclines_deg": [30, 45],
              "pitches_mm": [200, 400], "directions": ["ascend", "descend"], "cells": records,
              "summary": env.summarise(records)}
    text = env.table(result)
    assert "kenaf ascend" in text and "ok 0.80/100" in text and "REF! 0.80/100" in text
    png = tmp_path / "envelope.png"
    env.picture(result, png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    json.dumps(result)  # the JSON the bench writes


# ---------------------------------------------------------------- the physics-only planner


def test_physics_only_plan_equals_the_plan_where_nothing_is_refused_and_keeps_the_reasons_otherwise():
    ok = stairs_from_values(30, 200, 4)
    for d in Direction:
        assert plan_physics_only(KENAF, ok, d) == plan(KENAF, ok, d)
    too_long = stairs_from_values(30, 400, 4)
    refused, unchecked = plan(KENAF, too_long, Direction.ASCEND), plan_physics_only(KENAF, too_long, Direction.ASCEND)
    assert not refused.feasible and unchecked.feasible and unchecked.ascend is not None
    assert [f"not enforced: {r}" for r in refused.reasons] == list(unchecked.notes[:len(refused.reasons)])
    # what cannot be planned at all stays refused
    assert not plan_physics_only(KENAF, stairs_from_values(60, 500, 4), Direction.ASCEND).feasible


ENGINEERING_NAMES = ("plan_physics_only", "plan_checks")
# where the names may appear: the planner, the lockstep runner that takes the flag, the core that
# is handed a planner, and the bench that sets it
ALLOWED = {"robot_agent/laws/plan.py", "robot_agent/mission/lockstep.py", "robot_agent/bench/envelope.py"}


def test_physics_only_mode_is_reachable_from_the_bench_only():
    users = set()
    for path in [*ROOT.glob("robot_agent/**/*.py"), *ROOT.glob("shared/**/*.py"), *ROOT.glob("console/**/*.py")]:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
        names |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
        names |= {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
        names |= {k.arg for n in ast.walk(tree) if isinstance(n, ast.Call) for k in n.keywords if k.arg}
        names |= {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        if names & set(ENGINEERING_NAMES):
            users.add(str(path.relative_to(ROOT)))
    assert users == ALLOWED


def test_no_cli_flag_reaches_the_physics_only_mode():
    from robot_agent.bench import cli as bench_cli
    from robot_agent.mission import cli as mission_cli

    for module in (mission_cli, bench_cli):
        parser = argparse.ArgumentParser()
        module.add_arguments(parser)
        parsers, flags = [parser], set()
        while parsers:  # the bench's targets are sub-parsers, each with its own flags
            p = parsers.pop()
            for a in p._actions:
                flags |= set(a.option_strings)
                if isinstance(a, argparse._SubParsersAction):
                    parsers.extend(a.choices.values())
        assert "--inclines" in flags or module is mission_cli
        assert not any("check" in f or "physics" in f for f in flags), flags
