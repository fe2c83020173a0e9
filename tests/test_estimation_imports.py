"""The agent's estimator starts without scipy: importing filterpy.kalman costs seconds of CPU
(docs/estimation.md, "Cost"), so robot_agent.estimation must load neither at import time nor on
its first frames. Checked in a fresh interpreter, whose sys.modules is this package's alone."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HEAVY = ("scipy", "filterpy")

PROBE = """
import sys
import robot_agent.estimation as est
from shared.messages import SensorFrame
from shared.profiles import load_robot

e = est.Estimator(load_robot("kenaf"))
for k in range(12):  # past the first attitude window: the update has run
    e.update(SensorFrame(seq=k, stamp_s=k * 0.005, accel_mps2=(0.0, 0.0, 9.8), gyro_radps=(0.0, 0.0, 0.0),
                         track_left_m=0.0, track_right_m=0.0, flipper_front_rad=0.0, flipper_rear_rad=0.0))
print(" ".join(sorted({{m.split(".")[0] for m in sys.modules}} & {heavy!r})))
"""


def test_the_estimator_loads_neither_scipy_nor_filterpy():
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", PROBE.format(heavy=set(HEAVY))], cwd=root,
                         capture_output=True, text=True, check=True, timeout=60)
    assert out.stdout.strip() == "", f"loaded on the estimator's path: {out.stdout.strip()}"


START_PATHS = {
    "agent": "import robot_agent.node.agent_node, robot_agent.node.cli",
    "mission runner": "import robot_agent.mission.lockstep, robot_agent.mission.cli",
}


def test_the_agents_and_the_mission_runners_start_paths_load_neither_scipy_nor_filterpy():
    root = Path(__file__).resolve().parents[1]
    for name, imports in START_PATHS.items():
        probe = f"import sys\n{imports}\nprint(' '.join(sorted({{m.split('.')[0] for m in sys.modules}} & {set(HEAVY)!r})))"
        out = subprocess.run([sys.executable, "-c", probe], cwd=root, capture_output=True, text=True,
                             check=True, timeout=120)
        assert out.stdout.strip() == "", f"the {name} loads {out.stdout.strip()}"
