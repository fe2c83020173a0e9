"""``stairpilot bench stress``: live missions on a machine loaded on purpose.

K live missions (``stairpilot mission --live``'s machinery, robot_agent.mission.live:
the simulator and the agent as child processes at their normal priority, the
scripted operator in this process), one after the other, while N busy processes
— pure-Python spin loops started here and stopped by their ids at the end, also
at normal priority — load the CPU. For each mission: its outcome, its automatic
pauses and its latched holds with their reasons; in all: completed missions,
pauses and holds by reason, and the machine (cores, load average before and
after); ``beat ms`` is the longest time between two heartbeats the scripted
operator sent (its own process starved on the loaded machine shows there, and a
``heartbeat_lost`` hold then is the operator's machine, not the robot's). The acceptance (issue 12): ``--busy 4 --missions 10`` on a 2-core
machine: ≥ 9 of the 10 missions completed with no latched hold.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections import Counter
from contextlib import ExitStack
from typing import Any

from shared.errors import UserError

SPIN = "while True:\n    pass\n"  # one busy process: a pure-Python spin loop, one core's worth of demand
MAX_BUSY = 64
MAX_MISSIONS = 1000
ACCEPT_SHARE = 0.9  # ≥ 9 of 10 completed
MISSION_TIMEOUT_S = 180.0


def whole_in(option: str, raw: Any, lo: int, hi: int) -> int:
    """``raw`` as a whole number in [lo, hi], else one line saying what is allowed."""
    try:
        value = int(str(raw), 10)
    except ValueError:
        raise UserError(f"{option} {raw!r} is not allowed; expected a whole number from {lo} to {hi}") from None
    if not lo <= value <= hi:
        raise UserError(f"{option} {raw!r} is not allowed; expected a whole number from {lo} to {hi}")
    return value


def machine() -> dict[str, Any]:
    """What the figures were measured on: cores and the load average now."""
    return {"nproc": os.cpu_count(), "loadavg": [round(x, 2) for x in os.getloadavg()]}


def start_busy(stack: ExitStack, n: int) -> list[Any]:
    """``n`` spin loops as child processes, stopped (by their ids) when ``stack`` closes."""
    from shared.proc import ChildProcess

    return [stack.enter_context(ChildProcess([sys.executable, "-c", SPIN], name=f"busy-{i}")) for i in range(n)]


def one_mission(robot: Any, robot_arg: str, stairs: Any, stairs_arg: str, seed: int) -> dict[str, Any]:
    """One live mission on a port of its own; its outcome, pauses and holds."""
    from robot_agent.mission.live import fault_summary, run_live
    from robot_agent.mission.lockstep import MissionConfig
    from shared.messages import Direction
    from shared.proc import free_port

    args = argparse.Namespace(robot_id=None, zenoh_config=None, zenoh_port=free_port(), rerun="off",
                              robot=robot_arg, stairs=stairs_arg, ros2=False, mcap=None)
    cfg = MissionConfig(robot, stairs, Direction.ASCEND, seed=seed, timeout_s=MISSION_TIMEOUT_S)
    wall0 = time.monotonic()
    try:
        r = run_live(args, cfg)
    except UserError as exc:  # a child that did not start, a link that never came up
        return {"seed": seed, "outcome": "not_run", "reason": str(exc)[:300], "duration_s": None,
                "operator_beat_gap_max_s": None, "pauses": [], "holds": [], "failures": [],
                "wall_s": round(time.monotonic() - wall0, 1)}
    holds, pauses = fault_summary(r.events)
    gap = next((x["operator_beat_gap_max_s"] for x in r.trace if "operator_beat_gap_max_s" in x), None)
    return {"seed": seed, "outcome": r.outcome, "reason": r.reason[:300], "duration_s": r.duration_s,
            "operator_beat_gap_max_s": gap,
            "pauses": [{"reason": p["reason"], "duration_s": p["duration_s"]} for p in pauses],
            "holds": [{"reason": h["reason"], "phase": h["phase"], "text": h["text"][:300]} for h in holds],
            "failures": [f["mode"] for f in r.failures], "wall_s": round(time.monotonic() - wall0, 1)}


def run(robot_arg: str, stairs_arg: str, busy: int, missions: int, say: Any = None) -> dict[str, Any]:
    """The stress run (profiles by name or path); returns the figures, every mission's and the text table."""
    from shared.profiles import load_robot, load_stairs

    robot, stairs = load_robot(robot_arg), load_stairs(stairs_arg)
    say = say or (lambda line: print(line, file=sys.stderr, flush=True))
    before = machine()
    rows: list[dict[str, Any]] = []
    wall0 = time.monotonic()
    with ExitStack() as stack:
        spinners = start_busy(stack, busy)
        say(f"stress: {busy} busy processes (pids {', '.join(str(p.pid) for p in spinners) or 'none'}), "
            f"{missions} live missions on {stairs.name}")
        time.sleep(1.0 if busy else 0.0)  # the load is there before the first mission starts
        for k in range(missions):
            row = one_mission(robot, robot_arg, stairs, stairs_arg, seed=k)
            rows.append(row)
            say(line(k, row))
        during = machine()
    completed = sum(1 for r in rows if r["outcome"] == "completed")
    latched = [r for r in rows if r["holds"]]
    holds = Counter(h["reason"] for r in rows for h in r["holds"])
    pauses = Counter(p["reason"] for r in rows for p in r["pauses"])
    clean = sum(1 for r in rows if r["outcome"] == "completed" and not r["holds"])
    out = {
        "target": "stress", "robot": robot.name, "stairs": stairs.name, "busy": busy, "missions": missions,
        "completed": completed, "completed_without_hold": clean, "missions_with_a_latched_hold": len(latched),
        "holds": dict(holds), "pauses": dict(pauses), "pauses_total": sum(pauses.values()),
        "acceptance": clean >= math.ceil(ACCEPT_SHARE * missions - 1e-9),
        "machine": {"nproc": before["nproc"], "loadavg_before": before["loadavg"],
                    "loadavg_at_end": during["loadavg"]},
        "wall_s": round(time.monotonic() - wall0, 1), "runs": rows,
    }
    out["text"] = "\n".join(table(out))
    return out


def line(k: int, r: dict[str, Any]) -> str:
    pauses = Counter(p["reason"] for p in r["pauses"])
    holds = "; ".join(f"{h['reason']} in {h['phase']}" for h in r["holds"]) or "none"
    dur = f"{r['duration_s']:.1f}" if r["duration_s"] is not None else "-"
    gap = r.get("operator_beat_gap_max_s")
    gap_text = f"{gap * 1e3:.0f}" if gap is not None else "-"
    return (f"{k:>3}  {r['outcome']:<10}{dur:>8}{gap_text:>9}  "
            f"{sum(pauses.values()):>3} ({', '.join(f'{n} {c}' for n, c in pauses.items()) or '-'})  {holds}")


def table(out: dict[str, Any]) -> list[str]:
    """What ``stairpilot bench stress`` prints."""
    m = out["machine"]
    head = f"{'#':>3}  {'outcome':<10}{'time s':>8}{'beat ms':>9}  pauses (by reason)  latched holds"
    lines = [f"bench stress: {out['missions']} live missions on {out['stairs']} ({out['robot']}), "
             f"{out['busy']} busy processes, {m['nproc']} cores, load {m['loadavg_before'][0]:g} before, "
             f"{m['loadavg_at_end'][0]:g} at the end", head, "-" * len(head)]
    lines += [line(k, r) for k, r in enumerate(out["runs"])]
    lines += [f"{k:>3}  {h['text']}" for k, r in enumerate(out["runs"]) for h in r["holds"]]
    holds = ", ".join(f"{n} {c}" for c, n in out["holds"].items()) or "none"
    pauses = ", ".join(f"{n} {c}" for c, n in out["pauses"].items()) or "none"
    lines += ["-" * len(head),
              f"completed {out['completed']}/{out['missions']} ({out['completed_without_hold']} without a hold); "
              f"latched holds: {holds}; pauses: {out['pauses_total']} ({pauses}); "
              f"acceptance (≥ {ACCEPT_SHARE:.0%} of the missions completed with no latched hold): "
              f"{'yes' if out['acceptance'] else 'NO'}"]
    return lines
