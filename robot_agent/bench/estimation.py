"""What the estimator costs: per frame with exact and with jittered stamps, and at import.

A benchmark, not a test (timings live here, never in tests). ``run(...)``
returns a JSON-able dict; ``python -m robot_agent.bench.estimation`` prints it.

Replay: one lockstep mission (the simulator, the scripted operator of
robot_agent.mission and the agent core, as ``stairpilot mission`` runs it) is
recorded tick by tick, (frame, operator inputs, t). The same ticks are then
replayed through fresh objects twice over: with the frames' stamps as
recorded ("exact": the simulator's k·dt) and with each stamp moved by a
seeded uniform draw within ±``jitter_us`` (what a driver stamping frames with
its own clock delivers; the tick times t stay as recorded). Two figures per
variant: ``Estimator.update`` per frame, and ``AgentCore.step`` per tick (the
core replay of issue 15, which includes the estimator). Both variants are
copies of the recording made the same way, each fed to its own fresh object;
the two take turns every ``chunk`` ticks (each going first in turn), so a
slow spell of a shared machine hits both alike. ``repeats`` such replays; the
figures are medians of the per-replay means (µs per frame or tick), wall
clock and process CPU.

Import: ``python -X importtime -c "import MODULE"`` in a child process,
``repeats`` times per module; its CPU (user + system, from the children's
rusage) as a median, and whether scipy or filterpy appear in the importtime
list. ``pythonpath`` puts another checkout first on the child's path and
runs it there (to measure an older tree against this one in the same run).
"""

from __future__ import annotations

import gc
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import Any

DEFAULT_MODULES = ("robot_agent.estimation", "robot_agent.mission.lockstep", "robot_agent.node.agent_node")
HEAVY_MODULES = ("scipy", "filterpy")  # what must not be on the agent's start path
DEFAULT_JITTER_US = 50.0
DEFAULT_REPEATS = 7
DEFAULT_CHUNK = 200  # ticks per turn when the variants take turns (~5 ms of core ticks)
MISSION_TIMEOUT_S = 90.0  # simulated; paper-30-200 completes in well under this

Tick = tuple[Any, Any, float]  # (SensorFrame | None, OperatorInputs, t_s)


def record_mission(robot_name: str, stairs_name: str, seed: int, noise: str,
                   timeout_s: float = MISSION_TIMEOUT_S) -> tuple[list[Tick], str]:
    """The ticks of one lockstep ascent (frame, inputs, t) and the phase it ended in."""
    from robot_agent.core.agent_core import AgentCore
    from robot_agent.mission.lockstep import OPERATOR_ID, ROBOT_ID, ScriptedOperator, default_script
    from robot_agent.drivers.sim import Simulator
    from shared.messages import Direction, Phase
    from shared.profiles import load_robot, load_stairs

    robot, stairs = load_robot(robot_name), load_stairs(stairs_name)
    sim = Simulator(robot, stairs, seed=seed, noise=noise)
    frame = sim.reset(seed, placement="ascend", heading_error_rad=0.0, flipper_rad=robot.controller.folded_start)
    op = ScriptedOperator(default_script(stairs, Direction.ASCEND), (), OPERATOR_ID, ROBOT_ID)
    core = AgentCore(robot, robot_id=ROBOT_ID)
    ticks: list[Tick] = []
    t = 0.0
    while True:
        inputs = op.inputs(t)
        ticks.append((frame, inputs, t))
        cmd = core.step(frame, inputs, t)
        if core.phase in (Phase.COMPLETED, Phase.SAFE_HOLD) or t >= timeout_s:
            return ticks, core.phase.value
        frame = sim.step(cmd)
        t = sim.t


def jitter_stamps(ticks: Sequence[Tick], jitter_us: float, seed: int) -> list[Tick]:
    """The same ticks with each frame's stamp moved by a uniform draw within ±jitter_us."""
    import numpy as np
    from msgspec.structs import replace

    rng = np.random.default_rng((seed, 0x4A17))
    offsets = rng.uniform(-jitter_us * 1e-6, jitter_us * 1e-6, len(ticks))
    return [(None if f is None else replace(f, stamp_s=f.stamp_s + float(d)), inputs, t)
            for (f, inputs, t), d in zip(ticks, offsets)]


def _interleaved(steppers: dict[str, Any], inputs: dict[str, Sequence[Any]], chunk: int) -> dict[str, tuple[float, float]]:
    """Feed each variant's inputs to its own stepper, ``chunk`` items at a time, the variants
    taking turns (and turns about who goes first), so both see the same spells of a shared
    machine. Returns per variant (wall µs, CPU µs) per item."""
    perf, cpu = time.perf_counter, time.process_time
    spent = {v: [0.0, 0.0] for v in steppers}
    names = list(steppers)
    n = min(len(xs) for xs in inputs.values())
    for j, start in enumerate(range(0, n, chunk)):
        for v in names if j % 2 == 0 else names[::-1]:
            step, seg = steppers[v], inputs[v][start:start + chunk]
            w0, c0 = perf(), cpu()
            for x in seg:
                step(*x)
            spent[v][0] += perf() - w0
            spent[v][1] += cpu() - c0
    return {v: (w / n * 1e6, c / n * 1e6) for v, (w, c) in spent.items()}


def replay_cost(robot_name: str = "kenaf", stairs_name: str = "paper-30-200", *, seed: int = 0,
                noise: str = "default", jitter_us: float = DEFAULT_JITTER_US,
                repeats: int = DEFAULT_REPEATS, chunk: int = DEFAULT_CHUNK) -> dict[str, Any]:
    """Per-frame estimator and per-tick core cost (µs), exact vs jittered stamps (module docstring)."""
    from robot_agent.core.agent_core import AgentCore
    from robot_agent.estimation import Estimator
    from robot_agent.mission.lockstep import ROBOT_ID
    from shared.profiles import load_robot

    robot = load_robot(robot_name)
    recorded, ended = record_mission(robot_name, stairs_name, seed, noise)
    # both variants are copies made the same way (so memory layout is no difference between them)
    variants = {"exact": jitter_stamps(recorded, 0.0, seed), "jittered": jitter_stamps(recorded, jitter_us, seed)}
    frames = {v: [(f,) for f, _, _ in ticks if f is not None] for v, ticks in variants.items()}
    keys = ("estimator_us", "estimator_cpu_us", "core_us", "core_cpu_us")
    samples: dict[str, dict[str, list[float]]] = {v: {k: [] for k in keys} for v in variants}
    for _ in range(max(1, repeats)):
        gc.collect()
        est = _interleaved({v: Estimator(robot).update for v in variants}, frames, chunk)
        gc.collect()
        core = _interleaved({v: AgentCore(robot, robot_id=ROBOT_ID).step for v in variants}, variants, chunk)
        for v in variants:
            for k, x in zip(keys, est[v] + core[v]):
                samples[v][k].append(x)
    med = {v: {k: statistics.median(xs) for k, xs in s.items()} for v, s in samples.items()}
    out: dict[str, Any] = {
        "robot": robot_name, "stairs": stairs_name, "seed": seed, "noise": noise,
        "mission_ended": ended, "ticks": len(recorded), "jitter_us": jitter_us, "repeats": max(1, repeats),
        "chunk": chunk,
    }
    for v in variants:
        for k, x in med[v].items():
            out[f"{k}_{v}"] = round(x, 2)
    for k in keys:
        out[k.replace("_us", "_ratio")] = round(med["jittered"][k] / med["exact"][k], 3)
    out["core_ratio_runs"] = [round(j / e, 3) for j, e in zip(samples["jittered"]["core_us"],
                                                               samples["exact"]["core_us"])]
    return out


def import_cost(module: str, *, repeats: int = DEFAULT_REPEATS, pythonpath: str | None = None) -> dict[str, Any]:
    """CPU (s) of ``python -X importtime -c "import module"`` in a child, median of repeats, and
    which of HEAVY_MODULES its importtime list shows."""
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    cpus: list[float] = []
    heavy: set[str] = set()
    for _ in range(max(1, repeats)):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        # `-c` puts the working directory first on the path: the other checkout's, if given
        proc = subprocess.run([sys.executable, "-X", "importtime", "-c", f"import {module}"],
                              env=env, cwd=pythonpath or None, capture_output=True, text=True, check=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
        for line in proc.stderr.splitlines():
            name = line.rpartition("|")[2].strip()
            top = name.split(".", 1)[0]
            if top in HEAVY_MODULES:
                heavy.add(top)
    return {"module": module, "cpu_s": round(statistics.median(cpus), 3),
            "cpu_runs_s": [round(c, 3) for c in cpus], "heavy_imports": sorted(heavy)}


def run(*, robot: str = "kenaf", stairs: str = "paper-30-200", seed: int = 0, noise: str = "default",
        jitter_us: float = DEFAULT_JITTER_US, repeats: int = DEFAULT_REPEATS,
        modules: Sequence[str] = DEFAULT_MODULES, pythonpath: str | None = None,
        replay: bool = True) -> dict[str, Any]:
    """Both measurements (module docstring) as one dict."""
    out: dict[str, Any] = {"target": "estimation", "python": sys.version.split()[0]}
    if replay:
        out["replay"] = replay_cost(robot, stairs, seed=seed, noise=noise, jitter_us=jitter_us, repeats=repeats)
    out["imports"] = [import_cost(m, repeats=repeats, pythonpath=pythonpath) for m in modules]
    return out


if __name__ == "__main__":
    import argparse

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=DEFAULT_REPEATS)
    p.add_argument("--jitter-us", type=float, default=DEFAULT_JITTER_US)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--pythonpath", default=None, help="another checkout to import from (first on the path)")
    p.add_argument("--no-replay", action="store_true", help="import cost only")
    a = p.parse_args()
    print(json.dumps(run(repeats=a.repeats, jitter_us=a.jitter_us, seed=a.seed, pythonpath=a.pythonpath,
                         replay=not a.no_replay), indent=2))
