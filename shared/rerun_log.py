"""What every rerun logger of stairpilot shares: the sinks (spawn / connect / save) and the stairs drawing.

Opening a sink never blocks the caller for long: no display for ``spawn``, or
nobody listening for ``connect``, is one line through ``warn`` and rerun stays
off. Loggers of the agent, the simulator and the monitor build on this; each
has its own entities and blueprint.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Callable, Mapping
from urllib.parse import urlsplit

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from shared.errors import UserError
from shared.profiles import StairProfile
from shared.rerun_target import DEFAULT_VIEWER_PORT, RerunTarget
from shared.stair_geometry import profile

APPLICATION_ID = "stairpilot"
TIMELINE = "robot_time"  # sensor stamps (s): the simulator's time, the agent's frames
VIEWER_PROBE_TIMEOUT_S = 0.5  # connect_grpc blocks ~5 s when nobody listens: look first
FLUSH_TIMEOUT_S = 2.0
FLOOR_SHOWN_M = 2.0  # floor drawn before and after the flight
LOG = logging.getLogger("stairpilot.rerun")


def _listening(url: str) -> bool:
    parts = urlsplit(url)
    try:
        with socket.create_connection((parts.hostname, parts.port), timeout=VIEWER_PROBE_TIMEOUT_S):
            return True
    except OSError:
        return False


def open_recording(
    target: RerunTarget,
    recording_id: str,
    *,
    blueprint: rrb.Blueprint | None = None,
    env: Mapping[str, str] | None = None,
    warn: Callable[[str], None] | None = None,
) -> rr.RecordingStream | None:
    """A recording stream with its sink attached, or None when rerun is off or cannot be had.

    ``spawn`` without a display (no DISPLAY or WAYLAND_DISPLAY) and ``connect``
    to an address where nobody listens each give one line through ``warn``
    (default: the log) saying how to get a viewer instead, and return None.
    """
    env = os.environ if env is None else env
    warn = warn or LOG.warning
    if target.kind == "off":
        return None
    if target.kind == "spawn" and not (env.get("DISPLAY") or env.get("WAYLAND_DISPLAY")):
        warn("rerun: no display here (DISPLAY and WAYLAND_DISPLAY are unset), so no viewer is spawned; "
             "record with --rerun save=FILE.rrd and open it with `rerun FILE.rrd`, or start "
             f"`rerun --serve-grpc --bind 127.0.0.1` and use --rerun connect=127.0.0.1:{DEFAULT_VIEWER_PORT}")
        return None
    if target.kind == "connect" and not _listening(target.where):
        warn(f"rerun: no viewer listens at {target.where}; start one first (`rerun`, or "
             f"`rerun --serve-grpc --bind 127.0.0.1` on a headless machine) or use --rerun save=FILE.rrd; "
             f"continuing without rerun")
        return None
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    if target.kind == "save":
        try:
            rec.save(target.where, default_blueprint=blueprint)
        except RuntimeError as exc:  # rerun's error for an unwritable path
            raise UserError(f"--rerun save={target.where!r}: cannot write the recording ({exc})") from None
    elif target.kind == "connect":
        rec.connect_grpc(target.where, default_blueprint=blueprint)
    else:
        rec.spawn(connect=True, default_blueprint=blueprint)
    return rec


def close_recording(rec: rr.RecordingStream, target: RerunTarget) -> None:
    """Flush what is logged (bounded wait); a file gets its footer."""
    try:
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        if target.kind == "save":
            rec.disconnect()  # closes the file sink: the footer is written now
    except RuntimeError as exc:  # a viewer that went away: nothing more to do
        LOG.warning("rerun: could not flush the recording: %s", exc)


def stairs_strips(stairs: StairProfile) -> list[np.ndarray]:
    """Line strips (N×3, m, world x/y/z) of the stairs: the profile at each side wall and
    a line across the flight at every corner of it."""
    half = stairs.width / 2.0
    strips: list[np.ndarray] = []
    for chain in profile(stairs, FLOOR_SHOWN_M, FLOOR_SHOWN_M):
        xz = np.asarray(chain, dtype=float)
        for y in (-half, half):
            strips.append(np.column_stack([xz[:, 0], np.full(len(xz), y), xz[:, 1]]))
        for x, z in chain:
            strips.append(np.array([[x, -half, z], [x, half, z]]))
    return strips
