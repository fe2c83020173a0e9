"""``stairpilot mission``: one scripted stair mission on the simulated robot, in lockstep.

Exit 0 completed, 1 failed / aborted / timeout, 2 refused or bad arguments (a
one-line reason). ``--json`` prints one JSON object with exactly the keys of
:data:`robot_agent.mission.lockstep.RESULT_KEYS`, followed by those of
:data:`~robot_agent.mission.lockstep.FAULT_KEYS` when ``--inject`` or
``--after-hold`` is given. ``--inject KIND@T[:ARG]`` (repeatable) injects a fault
at simulated time T (robot_agent.mission.faults); ``--after-hold continue|retreat``
recovers from a hold as an operator would (reset, arm that recovery, start).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

from robot_agent.mission.faults import INJECT_FORM, parse_inject
from robot_agent.mission.lockstep import (
    HEADING_SPREAD_DEG,
    MissionConfig,
    MissionResult,
    run_mission,
)
from shared import profiles
from shared.cli_args import number, stairs_from_args, whole
from shared.errors import UserError
from shared.messages import ArmMode, Direction

EXIT_CODES = {"completed": 0, "failed": 1, "aborted": 1, "timeout": 1, "refused": 2}
DEFAULT_TIMEOUT_S = 180.0
# With --inject or --after-hold a hold that is not recovered from is watched this long for
# a failure mode (the acceptance: no failure while held).
HOLD_LINGER_S = 10.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default="kenaf", help="robot profile name or path (default: kenaf)")
    p.add_argument("--stairs", help="stair profile name or path (or give --incline, --pitch, --steps)")
    p.add_argument("--incline", metavar="DEG", help="stair inclination θs in degrees")
    p.add_argument("--pitch", metavar="MM", help="distance between step edges p in millimetres")
    p.add_argument("--steps", metavar="N", help="number of steps n")
    p.add_argument("--direction", required=True, metavar="ascend|descend", help="climb up or down")
    p.add_argument("--seed", default="0", metavar="N", help="seed of the simulator and the start heading (default 0)")
    p.add_argument("--noise", default="default", metavar="|".join(HEADING_SPREAD_DEG),
                   help="sensor noise and start heading spread (default: default)")
    p.add_argument("--no-shock-mitigation", action="store_true",
                   help="keep eq. (5)'s flipper angles through the pitch-down phases (the paper's baseline)")
    sim = p.add_argument_group("the simulated flight, where it differs from the one entered (--stairs or "
                               "--incline/--pitch/--steps)")
    sim.add_argument("--actual-incline", metavar="DEG", help="inclination θs the simulator builds, in degrees")
    sim.add_argument("--actual-pitch", metavar="MM", help="pitch p the simulator builds, in millimetres")
    sim.add_argument("--nosing-friction", metavar="μ", help="friction of the simulated step nosings (default 1.5)")
    sim.add_argument("--tread-friction", metavar="μ", help="friction of the simulated treads and floors (default 0.74)")
    p.add_argument("--slip-detection", action="store_true",
                   help="experimental: the agent pauses, then holds 'slipping', after 1.25 p of belt travel on the "
                        "flight with no step-edge signature (off by default: it false-alarms on shallow, short-pitch "
                        "flights; docs/estimation.md)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--timeout", default=str(DEFAULT_TIMEOUT_S), metavar="S",
                   help=f"simulated seconds before giving up (default {DEFAULT_TIMEOUT_S:g})")
    p.add_argument("--inject", action="append", default=[], metavar="KIND@T[:ARG]",
                   help=f"inject a fault at simulated time T s (repeatable): {INJECT_FORM}; e.g. abort@20, "
                        "sensor_gap@18:0.1, heartbeat_loss@20:2, agent_stall@20:0.1, stuck_imu@20")
    p.add_argument("--after-hold", metavar="continue|retreat",
                   help="after a hold, recover as an operator would: reset, then arm and start continue "
                        "(finish the climb) or retreat (back to the landing it started from)")
    from robot_agent.mission import live as mission_live

    mission_live.add_arguments(p)


def config_from_args(args: argparse.Namespace) -> MissionConfig:
    try:
        direction = Direction(args.direction)
    except ValueError:
        raise UserError(f"--direction must be ascend or descend, got {args.direction!r}") from None
    if args.noise not in HEADING_SPREAD_DEG:
        raise UserError(f"--noise must be one of {', '.join(HEADING_SPREAD_DEG)}, got {args.noise!r}")
    seed = whole("--seed", args.seed, 0)
    timeout = number("--timeout", args.timeout, "seconds")
    if timeout <= 0:
        raise UserError(f"--timeout must be more than 0 s, got {args.timeout!r}")
    faults = []
    for text in getattr(args, "inject", None) or []:
        try:
            faults.append(parse_inject(text))
        except ValueError as exc:
            raise UserError(str(exc)) from None
    after_hold = None
    if getattr(args, "after_hold", None) is not None:
        if args.after_hold not in (ArmMode.CONTINUE.value, ArmMode.RETREAT.value):
            raise UserError(f"--after-hold must be continue or retreat, got {args.after_hold!r}")
        after_hold = ArmMode(args.after_hold)
    robot = profiles.load_robot(args.robot)
    stairs = stairs_from_args(args)
    return MissionConfig(robot, stairs, direction, seed=seed, noise=args.noise,
                         shock_mitigation=not args.no_shock_mitigation, timeout_s=timeout,
                         faults=tuple(faults), after_hold=after_hold,
                         hold_linger_s=HOLD_LINGER_S if faults or after_hold else 0.0,
                         sim_stairs=simulated_stairs(args, stairs),
                         slip_detection=bool(getattr(args, "slip_detection", False)))


# --flag -> (StairProfile field, its unit as typed, the file unit the field takes)
SIMULATED_FLAGS = {
    "--actual-incline": ("incline", "degrees"),
    "--actual-pitch": ("pitch", "millimetres"),
    "--nosing-friction": ("nosing_friction", "μ"),
    "--tread-friction": ("tread_friction", "μ"),
}


def simulated_stairs(args: argparse.Namespace, entered: profiles.StairProfile) -> profiles.StairProfile | None:
    """The flight the simulator builds: the entered one with the --actual-*/--*-friction values
    (None if no such flag is given). Each value is checked against the stair profile's field
    range; a bad one is one line naming the flag."""
    given = {flag: getattr(args, flag[2:].replace("-", "_"), None) for flag in SIMULATED_FLAGS}
    given = {flag: raw for flag, raw in given.items() if raw is not None}
    if not given:
        return None
    values = {"incline": math.degrees(entered.incline), "pitch": entered.pitch * 1000.0,
              "nosing_friction": entered.nosing_friction, "tread_friction": entered.tread_friction}
    for flag, raw in given.items():
        field, unit = SIMULATED_FLAGS[flag]
        value = number(flag, raw, unit)
        lo, hi = _field_range(field)
        if not lo <= value <= hi:
            raise UserError(f"{flag} {raw} is not allowed; expected {lo:g} to {hi:g}"
                            + ("" if unit == "μ" else f" {unit}"))
        values[field] = value
    parts = [f"{flag[2:]} {raw}" for flag, raw in given.items()]
    return profiles.stairs_from_values(
        values["incline"], values["pitch"], entered.steps, width_mm=entered.width * 1000.0, riser=entered.riser,
        tread_friction=values["tread_friction"], nosing_friction=values["nosing_friction"],
        name=f"{entered.name} as built ({', '.join(parts)})")


def _field_range(name: str) -> tuple[float, float]:
    f = next(f for f in dataclasses.fields(profiles.StairProfile) if f.name == name)
    return f.metadata["lo"], f.metadata["hi"]


def format_result(cfg: MissionConfig, r: MissionResult) -> str:
    """A few lines for a person (degrees, millimetres, g)."""
    s = cfg.stairs
    head = (f"{cfg.robot.name} {cfg.direction.value} on {s.name} (θs {math.degrees(s.incline):.0f}°, "
            f"p {s.pitch * 1000:.0f} mm, n {s.steps}), seed {cfg.seed}, noise {cfg.noise}"
            + ("" if cfg.shock_mitigation else ", no shock mitigation"))
    lines = [head]
    if cfg.sim_stairs is not None:
        b = cfg.sim_stairs
        lines.append(f"simulated flight: θs {math.degrees(b.incline):.1f}°, p {b.pitch * 1000:.0f} mm, "
                     f"nosing μ {b.nosing_friction:g}, tread μ {b.tread_friction:g}")
    lines.append(f"{r.outcome.upper()}: {r.reason}")
    if r.outcome == "refused":
        return "\n".join(lines)
    lines.append("phases: " + " → ".join(f"{p['phase']} ({p['t_s']:.1f} s)" for p in r.phases))
    lines += [f"failure: {f['mode']} at {f['t_s']:.2f} s: {f['detail']}" for f in r.failures]
    if r.injected is not None:
        lines += [f"injected: {f['kind']} at {f['t_s']:g} s" + (f" ({f['arg']:g} s)" if f["arg"] is not None else "")
                  for f in r.injected]
        lines += [f"pause: {p['reason']} at {p['t_s']:.2f} s"
                  + (f" for {p['duration_s']:.3f} s" if p["duration_s"] is not None else ", not over") for p in r.pauses or []]
        lines += [f"hold: {h['text']} at {h['t_s']:.2f} s in {h['phase']}" for h in r.holds or []]
    if r.after_hold is not None:
        a = r.after_hold
        lines += [f"  {s['t_s']:.1f} s {s['command']}: {'accepted' if s['accepted'] else 'REFUSED'}: {s['text']}"
                  for s in a["steps"]]
        lines.append(f"after hold ({a['mode']}): ends on the {a['final_place'].replace('_', ' ')} "
                     f"({a['place_clearance_mm']:.0f} mm), {'level' if a['level'] else 'not level'}; "
                     + ("reached the " + a["goal"].replace("_", " ") if a["reached"] else
                        f"did not reach the {a['goal'].replace('_', ' ')}")
                     + (f"; gave up: {a['gave_up']}" if a["gave_up"] else ""))
    lines.append(
        f"duration {r.duration_s:.1f} s simulated ({r.realtime_factor:.0f}x real time); "
        f"peak acceleration {r.peak_accel_g:.2f} g (20 ms mean); free fall {r.max_free_fall_mm:.0f} mm; "
        f"max |roll| {r.max_abs_roll_deg:.1f}°; max |heading error| {r.max_abs_heading_error_deg:.1f}°; "
        f"final pitch {r.final_pitch_deg:.1f}°")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    live_only = [flag for flag, given in (("--ros2", getattr(args, "ros2", False)),
                                          ("--mcap", getattr(args, "mcap", None) is not None)) if given]
    if live_only and not getattr(args, "live", False):
        raise UserError(f"{' and '.join(live_only)} only with --live (a lockstep mission has no zenoh traffic)")
    if getattr(args, "live", False):
        if getattr(args, "after_hold", None):
            raise UserError("--after-hold runs in lockstep only (without --live)")
        lockstep_only = [t for t in getattr(args, "inject", None) or [] if t.partition("@")[0].strip() != "agent_stall"]
        if lockstep_only:
            raise UserError(f"--inject {lockstep_only[0]!r} runs in lockstep only; with --live only "
                            "agent_stall@T:SECONDS (the agent's loop stalls, its watchdog runs on)")
    if getattr(args, "live", False) and getattr(args, "slip_detection", False):
        raise UserError("--slip-detection runs in lockstep only (without --live): the agent node keeps it off")
    if getattr(args, "live", False):
        from robot_agent.mission import live as mission_live

        return mission_live.run(args)
    cfg = config_from_args(args)
    result = run_mission(cfg)
    if args.json:
        print(json.dumps(result.as_dict()))
    else:
        print(format_result(cfg, result))
    return EXIT_CODES[result.outcome]
