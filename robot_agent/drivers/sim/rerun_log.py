"""Rerun logging of the simulated world: the stairs, the true robot, the truth time series.

Paths and timelines are the shared scheme of :mod:`shared.rerun_log` (the agent
logs its estimate beside these, so one viewer compares both):

* ``robots/<id>`` — view coordinates, right-handed, z up (static); the world frame of
  docs/conventions.md with y = left: x uphill, z up;
* ``robots/<id>/stairs`` — the stair profile at both side walls, y = ±width/2, and a
  line across at every corner (static);
* ``robots/<id>/truth/body`` — the true pose as a Transform3D (x, lateral, z; the
  sagittal pitch about y); below it ``main_track`` (its outline, static, in the body
  frame) and ``front_flipper`` / ``rear_flipper`` (each a Transform3D at its axle
  turned by its joint angle, the outline static in its own frame); the outlines are
  drawn at both track centrelines;
* ``robots/<id>/truth/contacts`` — where the belts touch the stairs, y = lateral;
  ``robots/<id>/truth/cog`` — the whole robot's centre of gravity;
* ``robots/<id>/truth/{pitch_deg, roll_deg, heading_error_deg, accel_g (20 ms mean),
  free_fall_mm (largest so far)}`` — Scalars; ``robots/<id>/log/failures`` — a
  TextLog line per failure event.

Every row is on three timelines: ``sim_time`` (the truth's own seconds),
``robot_time`` (this process's monotonic clock when it logs: the node's tick, on
the agent's clock) and ``wall_clock``. The recording stream is made by the
caller (:func:`shared.rerun_log.open_recording`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping

import numpy as np
import rerun as rr

from robot_agent.drivers.sim.failures import Failure
from robot_agent.drivers.sim.truth import Truth
from shared.profiles import RobotProfile, StairProfile
from shared.rerun_log import (
    COG,
    CONTACTS,
    LOG_FAILURES,
    STAIRS,
    TRUTH_BODY,
    TRUTH_SERIES,
    Recording,
    WallClock,
    blueprint,
    body_placement,
    close_recording,
    log_robot_pose,
    log_robot_parts,
    log_series_styles,
    log_view_coordinates,
    open_recording,
    robot_path,
    robot_world_strips,
    set_times,
    stairs_strips,
)
from shared.rerun_target import RerunTarget

__all__ = ["TruthLogger", "close_recording", "open_sim_recording", "truth_scalars", "sagittal_pitch",
           "truth_placement", "robot_strips", "contact_points"]

STAIR_COLOUR = (150, 150, 150)
ROBOT_COLOUR = (230, 160, 30)
CONTACT_COLOUR = (220, 40, 40)
OUTLINE_RADIUS_M = 0.005


def open_sim_recording(target: RerunTarget, recording_id: str, robot_id: str, stairs: StairProfile | None = None,
                       *, env: Mapping[str, str] | None = None,
                       warn: Callable[[str], None] | None = None) -> Recording | None:
    """:func:`shared.rerun_log.open_recording` with the shared blueprint of this robot."""
    return open_recording(target, recording_id, blueprint=blueprint(robot_id, stairs), env=env, warn=warn)


# ---------------------------------------------------------------- geometry (pure)


def sagittal_pitch(truth: Truth) -> float:
    """θp (rad), the body's rotation in the fall-line plane, from the truth's elevation pitch:
    sin(pitch) = sin θp cos ϕ (docs/simulator.md, Sensors)."""
    c = math.cos(truth.heading_rad)
    s = math.sin(truth.pitch_rad) / c if c > 1e-9 else math.copysign(1.0, truth.pitch_rad)
    return math.asin(max(-1.0, min(1.0, s)))


def truth_placement(truth: Truth):
    """The true body frame in the world (a :class:`shared.rerun_log.Placement`)."""
    return body_placement(truth.x_m, truth.lateral_m, truth.z_m, sagittal_pitch(truth))


def robot_strips(robot: RobotProfile, truth: Truth) -> np.ndarray:
    """The outlines the viewer draws from the logged transforms, in the world (6 × N × 3, m: main
    track, front and rear flipper pair, each at the left then the right track centreline; shorter
    outlines padded by repeating their first point, so still closed)."""
    parts = robot_world_strips(robot, truth_placement(truth), truth.flipper_front_rad, truth.flipper_rear_rad)
    strips = [s for part in parts.values() for s in part]
    n = max(len(s) for s in strips)
    return np.stack([np.vstack([s, np.repeat(s[:1], n - len(s), axis=0)]) for s in strips])


def contact_points(truth: Truth) -> np.ndarray:
    """Contacts (K × 3, m) in the world frame, at the robot's lateral offset."""
    pts = np.zeros((len(truth.contacts), 3))
    if truth.contacts:
        xz = np.asarray(truth.contacts, dtype=float)
        pts[:, 0], pts[:, 1], pts[:, 2] = xz[:, 0], truth.lateral_m, xz[:, 1]
    return pts


def truth_scalars(truth: Truth) -> dict[str, float]:
    """Scalar leaf (below robots/<id>/) -> value, in the units the leaf names."""
    return {
        "truth/pitch_deg": math.degrees(truth.pitch_rad),
        "truth/roll_deg": math.degrees(truth.roll_rad),
        "truth/heading_error_deg": math.degrees(truth.heading_rad),
        "truth/accel_g": truth.accel_filtered_g,
        "truth/free_fall_mm": truth.free_fall_m * 1000.0,
    }


# ---------------------------------------------------------------- the logger


class TruthLogger:
    """Logs the simulated world of robot ``robot_id`` into one recording stream (made by the caller).

    ``clock``: robot time (this machine's monotonic clock, s) at each log call; the
    node logs in its tick, so this is the tick's time on the agent's clock.
    """

    def __init__(self, rec: rr.RecordingStream, robot: RobotProfile, stairs: StairProfile, robot_id: str = "sim",
                 *, clock: Callable[[], float] = time.monotonic, wall: WallClock | None = None) -> None:
        self.rec, self.robot, self.stairs, self.robot_id = rec, robot, stairs, robot_id
        self._clock = clock
        self._wall = wall or WallClock()
        self.calls = 0  # log calls made (for the node's statistics)

    def _path(self, leaf: str) -> str:
        return robot_path(self.robot_id, leaf)

    def _at(self, sim_time_s: float) -> None:
        now = self._clock()
        set_times(self.rec, sim_time_s=sim_time_s, robot_time_s=now, wall_s=self._wall(now))

    def log_static(self) -> None:
        """Once: view coordinates, the stairs, the parts' outlines and the series' names and colours."""
        rec = self.rec
        log_view_coordinates(rec, self.robot_id)
        rec.log(self._path(STAIRS), rr.LineStrips3D(stairs_strips(self.stairs), colors=STAIR_COLOUR, radii=0.004),
                static=True)
        rec.log(self._path(CONTACTS), rr.Points3D.from_fields(colors=CONTACT_COLOUR, radii=0.012), static=True)
        self.calls += 3 + log_robot_parts(rec, self._path(TRUTH_BODY), self.robot, ROBOT_COLOUR, OUTLINE_RADIUS_M)
        self.calls += log_series_styles(rec, self.robot_id, TRUTH_SERIES)

    def log_series(self, truth: Truth) -> None:
        """The truth time series at ``truth.t_s`` (5 Scalars)."""
        rec = self.rec
        self._at(truth.t_s)
        for leaf, value in truth_scalars(truth).items():
            rec.log(self._path(leaf), rr.Scalars(value))
        self.calls += len(TRUTH_SERIES)

    def log_robot(self, truth: Truth) -> None:
        """The true pose at ``truth.t_s``: the body's and both flipper joints' transforms."""
        self._at(truth.t_s)
        self.calls += log_robot_pose(self.rec, self._path(TRUTH_BODY), self.robot, truth_placement(truth),
                                     truth.flipper_front_rad, truth.flipper_rear_rad)

    def log_contacts(self, truth: Truth) -> None:
        """Where the belts touch the stairs, and the centre of gravity, at ``truth.t_s``."""
        rec = self.rec
        self._at(truth.t_s)
        rec.log(self._path(CONTACTS), rr.Points3D(contact_points(truth)))
        rec.log(self._path(COG), rr.Points3D(np.array([[truth.cog_x_m, truth.lateral_m, truth.cog_z_m]]),
                                             radii=0.02))
        self.calls += 2

    def log_failure(self, failure: Failure) -> None:
        self._at(failure.t_s)
        self.rec.log(self._path(LOG_FAILURES), rr.TextLog(f"{failure.mode}: {failure.detail}", level="ERROR"))
        self.calls += 1
