"""``stairpilot monitor``: headless remote monitoring over zenoh (docs/monitor.md).

Prints one status line per robot per second and every event as it arrives on
stdout; notes (ready, robots, the closing summary) go to stderr. Optionally
records every event (``--events FILE.jsonl``) and every telemetry message and
event to rerun (``--record FILE.rrd``, or ``--rerun serve`` for rerun's web viewer on
127.0.0.1, ``--rerun connect``...), or one robot's telemetry, events, sensor
frames and actuator commands as a ROS 2 MCAP file (``--mcap FILE.mcap``,
shared.mcap_tap: only then does it subscribe the robot's ``hw/`` keys). Runs
until ``--duration`` has passed, Ctrl-C or SIGTERM; the recordings are flushed
and closed on every one of these.

Exit 0 when it ran, 2 for bad arguments (one line).
"""

from __future__ import annotations

import argparse
import math
import sys
from contextlib import ExitStack, closing
from pathlib import Path

from shared import keys
from shared.errors import UserError
from console.monitor.monitor import run_monitor
from console.monitor.record import JsonlEventLog, RerunLog
from shared.proc import stop_on_signals
from shared.rerun_target import RERUN_CHOICES, RerunTarget, parse_rerun
from shared.logs import node_logger
from shared.mcap_tap import McapTap, check_mcap_path
from shared.zenoh_config import add_zenoh_arguments, session_from_args

LOG = node_logger("monitor")  # "stairpilot.monitor: ready (...)" once subscribed: tests and scripts wait for it


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot-id", metavar="ID", help="monitor only this robot (default: every robot found)")
    p.add_argument("--record", metavar="FILE.rrd", help="record telemetry and events to a rerun file")
    p.add_argument("--rerun", metavar="MODE",
                   help=f"stream telemetry and events to rerun: {RERUN_CHOICES}; --record FILE is save=FILE")
    p.add_argument("--events", metavar="FILE.jsonl", help="record every event, one JSON line each")
    p.add_argument("--mcap", metavar="FILE.mcap",
                   help="record the robot's telemetry, events, sensor frames and actuator commands as ROS 2 MCAP "
                        "(needs --robot-id; subscribes its 200 Hz hw/ keys)")
    p.add_argument("--duration", metavar="S", help="stop after S seconds (default: until Ctrl-C or SIGTERM)")
    add_zenoh_arguments(p)


def _duration(raw: str | None) -> float | None:
    if raw is None:
        return None
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise UserError(f"--duration {raw!r} is not allowed; use a positive number of seconds")
    return value


def rerun_target(record: str | None, rerun: str | None) -> RerunTarget | None:
    """The rerun sink of ``--record FILE`` and ``--rerun MODE`` (one file at most), or None."""
    target = parse_rerun(rerun) if rerun is not None else None
    if target is not None and target.kind == "off":
        target = None
    if record is None:
        return target
    if target is None:
        return RerunTarget("save", record)
    if target.kind not in ("serve", "connect") or target.save:
        raise UserError(f"--record and --rerun {rerun} both name a file or a sink for it; give one "
                        f"(e.g. --rerun {target.kind},save={record})")
    return target._replace(save=record)


def _checked_args(args: argparse.Namespace) -> tuple[str | None, float | None]:
    robot_id = args.robot_id
    if robot_id is not None:
        try:
            keys.check_robot_id(robot_id)
        except keys.BadRobotId as exc:
            raise UserError(f"--robot-id: {exc}") from None
    duration = _duration(args.duration)
    if args.record is not None and Path(args.record).suffix != ".rrd":
        raise UserError(f"--record {args.record!r} is not allowed; name a rerun file ending in .rrd")
    if args.record is not None and args.events is not None \
            and Path(args.record).resolve() == Path(args.events).resolve():
        raise UserError("--record and --events name the same file; give two files")
    if args.mcap is not None:
        if robot_id is None:
            raise UserError("--mcap records one robot's sensor frames and commands; name it with --robot-id")
        others = [Path(f).resolve() for f in (args.record, args.events) if f is not None]
        if Path(args.mcap).resolve() in others:
            raise UserError("--mcap names the same file as --record or --events; give another file")
        check_mcap_path("--mcap", args.mcap)
    return robot_id, duration


def run(args: argparse.Namespace) -> int:
    robot_id, duration = _checked_args(args)
    target = rerun_target(args.record, args.rerun)
    with ExitStack() as stack:
        sinks = []
        if args.events is not None:
            sinks.append(stack.enter_context(closing(JsonlEventLog(args.events))))
        if target is not None:
            rerun_sink = stack.enter_context(closing(RerunLog(target, warn=LOG.warning)))
            sinks.append(rerun_sink)
            LOG.info("rerun: %s", rerun_sink.recording.describe())
        session = stack.enter_context(session_from_args(args))
        tap = stack.enter_context(McapTap(session, robot_id, args.mcap)) if args.mcap is not None else None
        stop = stack.enter_context(stop_on_signals())  # the loop ends within POLL_S, the recordings close
        what = f"robot {robot_id}" if robot_id else "every robot"
        result = run_monitor(
            session, robot_id=robot_id, stop=stop, out=sys.stdout, sinks=sinks, duration_s=duration,
            on_ready=lambda: LOG.info("ready (watching %s)", what),
        )
    for line in result.state.summary_lines():
        LOG.info(line)
    if tap is not None:
        LOG.info(tap.summary())
    if result.tap_overflows:
        LOG.warning("%d message(s) dropped: the loop fell behind", result.tap_overflows)
    for sink in sinks:
        if isinstance(sink, JsonlEventLog):
            LOG.info("%d event(s) written to %s", sink.written, sink.path)
        elif isinstance(sink, RerunLog):
            LOG.info("%d message(s) sent to rerun (%s)", sink.logged, sink.recording.describe())
    return 0

