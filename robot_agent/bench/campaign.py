"""The per-mission function of every campaign (``bench missions``, ``bench envelope``).

:func:`mission_summary` is pure and picklable (module level; its argument is a
frozen :class:`~robot_agent.mission.lockstep.MissionConfig` of frozen profiles):
a process pool or a Dask cluster (robot_agent.bench.pool) can map it over a
list of configurations. The same configuration gives the same summary, bit for
bit wherever it ran, except the timing fields (:data:`TIMING_KEYS`).
"""

from __future__ import annotations

import math
import time
from typing import Any

from robot_agent.mission.lockstep import MissionConfig, run_mission

# wall and CPU time of the process that ran it: differ between runs
TIMING_KEYS = ("realtime_factor", "cpu_realtime_factor", "wall_s", "cpu_s")


def mission_summary(cfg: MissionConfig) -> dict[str, Any]:
    """Run one lockstep mission; its result as a small JSON-able dict: the keys of
    ``stairpilot mission --json`` plus ``clearance_mm`` (None where not finite),
    ``cpu_realtime_factor``, ``hold_t_s`` and the mission's own ``wall_s`` and ``cpu_s``
    (what a campaign's floor adds up)."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    r = run_mission(cfg)
    out = r.as_dict()
    out["clearance_mm"] = r.clearance_mm if math.isfinite(r.clearance_mm) else None
    out["cpu_realtime_factor"] = r.cpu_realtime_factor
    out["hold_t_s"] = r.hold_t_s
    out["wall_s"] = time.perf_counter() - wall0
    out["cpu_s"] = time.process_time() - cpu0
    return out


def deterministic(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary without its timing fields: what must not depend on --jobs."""
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}
