"""A second robot (Quince, profiles/robots/quince.toml) runs the same code: no Kenaf number is
hidden in it, and the laws and the plan follow its own geometry (tapered sub-tracks, r_f < r_m)."""

from __future__ import annotations

import ast
import math
import pathlib

import pytest

from robot_agent.laws.plan import plan
from shared import robot_geometry as rg
from shared.messages import Direction
from shared.profiles import load_robot, load_stairs

ROOT = pathlib.Path(__file__).resolve().parent.parent
KENAF, QUINCE = load_robot("kenaf"), load_robot("quince")

# Kenaf's Table 1 and §6.2 figures, in the code's SI and in the profile's mm/deg/kg
KENAF_NUMBERS = {0.155, 0.47, 0.056, 0.084, 155, 470, 56, 84, 165.2, 22.8, 0.33, 330}


def test_no_kenaf_number_is_written_into_the_code():
    found = []
    for path in [*ROOT.glob("robot_agent/**/*.py"), *ROOT.glob("shared/**/*.py"), *ROOT.glob("console/**/*.py")]:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Constant) and type(node.value) in (int, float)
                    and node.value in KENAF_NUMBERS):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.value!r}")
    assert found == []


def test_the_second_robot_differs_where_it_matters():
    g, k = QUINCE.geometry, KENAF.geometry
    assert g.r_f < g.r_m and k.r_f > k.r_m  # tapered the other way
    t = rg.taper_angles(QUINCE)
    assert t.front < 0 < rg.taper_angles(KENAF).front
    # eq. (5) still puts the flipper's lower belt on the main track's ground line
    belts = rg.lower_belts(QUINCE, t.front, t.rear)
    for (x0, z0), (x1, z1) in (belts.front, belts.rear):
        assert z0 == pytest.approx(-g.r_m, abs=1e-9) and z1 == pytest.approx(-g.r_m, abs=1e-9)


@pytest.mark.parametrize("name", ["paper-30-200", "paper-30-300"])
def test_its_plan_takes_the_papers_30_degree_stairs_both_ways(name):
    for d in Direction:
        p = plan(QUINCE, load_stairs(name), d)
        assert p.feasible, p.reasons
    # its own geometry, not Kenaf's: L = 910 mm allows pitches to 455 mm climbing up
    assert plan(QUINCE, load_stairs("paper-30-200"), Direction.ASCEND).c_l != plan(
        KENAF, load_stairs("paper-30-200"), Direction.ASCEND).c_l


def test_its_profile_limits_the_inclination_to_what_its_model_climbs():
    p = plan(QUINCE, load_stairs("paper-45-200"), Direction.ASCEND)
    assert not p.feasible and p.reasons == ("inclination 45.0° is outside this robot's range 15.0° to 40.0°",)
    assert math.degrees(QUINCE.controller.incline_max) == pytest.approx(40.0)


def test_it_climbs_down_the_papers_stairs_in_the_simulator():
    from robot_agent.mission.lockstep import MissionConfig, run_mission

    r = run_mission(MissionConfig(QUINCE, load_stairs("paper-30-200"), Direction.DESCEND, seed=0))
    assert r.outcome == "completed" and not r.failures, r.reason
    assert r.clearance_mm > 30.0 and r.peak_accel_g < 2.0
