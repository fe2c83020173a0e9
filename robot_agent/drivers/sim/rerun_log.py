"""Rerun logging of the simulated world: the stairs, the true robot, truth time series.

Entity paths (the agent logs its estimates beside them, under ``agent/...`` and
``world/estimate/...``, so one viewer compares both):

* ``world`` — view coordinates, right-handed, z up (static); the world frame of
  docs/conventions.md with y = left: x uphill, z up;
* ``world/stairs`` — the stair profile at both side walls, y = ±width/2, and a
  line across at every corner (static);
* ``world/truth/robot`` — the three rigid parts' outlines (main track, front and
  rear flipper pair) at both track centrelines, y = lateral ± tread/2;
* ``world/truth/contacts`` — where the belts touch the stairs, y = lateral;
* ``world/truth/cog`` — the whole robot's centre of gravity;
* ``truth/pitch_deg``, ``truth/roll_deg``, ``truth/heading_deg``,
  ``truth/accel_g`` (20 ms mean), ``truth/free_fall_mm`` (largest so far) —
  Scalars; ``truth/failures`` — a TextLog line per failure event.

Timeline ``robot_time``: simulation seconds (the sensor frames' ``stamp_s``).
The sink (spawn / connect / save) is chosen by :func:`shared.rerun_log.open_recording`; it
never blocks the caller for long: no display or no viewer is one line on
stderr and rerun is left off.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from robot_agent.drivers.sim.failures import Failure
from robot_agent.drivers.sim.truth import Truth
from shared.profiles import RobotProfile, StairProfile
from shared.rerun_target import RerunTarget
from shared.rerun_log import APPLICATION_ID, TIMELINE, close_recording, open_recording, stairs_strips
from shared.robot_geometry import Circle, Pose, hull_of_circles

WORLD = "world"
STAIRS = "world/stairs"
ROBOT = "world/truth/robot"
CONTACTS = "world/truth/contacts"
COG = "world/truth/cog"
SERIES = {  # entity -> (name in the legend, value of a Truth in display units)
    "truth/pitch_deg": ("pitch (truth) °", lambda t: math.degrees(t.pitch_rad)),
    "truth/roll_deg": ("roll (truth) °", lambda t: math.degrees(t.roll_rad)),
    "truth/heading_deg": ("heading error (truth) °", lambda t: math.degrees(t.heading_rad)),
    "truth/accel_g": ("acceleration, 20 ms mean (truth) g", lambda t: t.accel_filtered_g),
    "truth/free_fall_mm": ("largest free fall (truth) mm", lambda t: t.free_fall_m * 1000.0),
}
FAILURES = "truth/failures"

OUTLINE_POINTS_PER_CIRCLE = 12  # rim samples per pulley: a drawing, not a contact model
STAIR_COLOUR = (150, 150, 150)
ROBOT_COLOUR = (230, 160, 30)
CONTACT_COLOUR = (220, 40, 40)


# ---------------------------------------------------------------- geometry (pure)


def blueprint() -> rrb.Blueprint:
    """The default layout: the world in 3D beside attitude and shock plots."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="world", origin="/world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="attitude", origin="/",
                                   contents=["/truth/pitch_deg", "/truth/roll_deg", "/truth/heading_deg",
                                             "/agent/**"]),
                rrb.TimeSeriesView(name="shock", origin="/",
                                   contents=["/truth/accel_g", "/truth/free_fall_mm"]),
            ),
            column_shares=[2, 1],
        )
    )


def open_sim_recording(target: RerunTarget, recording_id: str, *, env: Mapping[str, str] | None = None,
                       warn: Callable[[str], None] | None = None) -> rr.RecordingStream | None:
    """:func:`shared.rerun_log.open_recording` with the simulator's blueprint."""
    return open_recording(target, recording_id, blueprint=blueprint(), env=env, warn=warn)


def sagittal_pitch(truth: Truth) -> float:
    """θp (rad), the body's rotation in the fall-line plane, from the truth's elevation pitch:
    sin(pitch) = sin θp cos ϕ (docs/simulator.md, Sensors)."""
    c = math.cos(truth.heading_rad)
    s = math.sin(truth.pitch_rad) / c if c > 1e-9 else math.copysign(1.0, truth.pitch_rad)
    return math.asin(max(-1.0, min(1.0, s)))


class RobotOutline:
    """The three rigid parts' side outlines, built once in each part's own frame, placed per step.

    Each part is rigid: the main track in the body frame; each flipper pair in
    a frame at its pivot (x toward its tip). Rotating those fixed polygons is
    what :func:`shared.robot_geometry.part_outlines` computes from scratch for
    every pose, at a tenth of the cost (no hulls per step).
    """

    def __init__(self, robot: RobotProfile, points_per_circle: int = OUTLINE_POINTS_PER_CIRCLE) -> None:
        g = robot.geometry
        self.robot = robot

        def closed(circles: list[Circle]) -> np.ndarray:
            hull = hull_of_circles(circles, points_per_circle)
            return np.asarray(hull + hull[:1], dtype=float)

        self._main = closed([Circle((g.l_m / 2, 0.0), g.r_m), Circle((-g.l_m / 2, 0.0), g.r_m)])
        self._front = closed([Circle((0.0, 0.0), g.r_m), Circle((g.l_f, 0.0), g.r_f)])
        self._rear = closed([Circle((0.0, 0.0), g.r_m), Circle((g.l_r, 0.0), g.r_r)])
        self._n = max(len(self._main), len(self._front), len(self._rear))

    @staticmethod
    def _placed(poly: np.ndarray, angle: float, origin: tuple[float, float]) -> np.ndarray:
        c, s = math.cos(angle), math.sin(angle)
        return np.column_stack([origin[0] + c * poly[:, 0] - s * poly[:, 1],
                                origin[1] + s * poly[:, 0] + c * poly[:, 1]])

    def parts_world(self, truth: Truth) -> list[np.ndarray]:
        """Closed outlines (N × 2, world x, z in m) of main track, front and rear flipper pair."""
        g = self.robot.geometry
        pose = Pose(truth.x_m, truth.z_m, sagittal_pitch(truth))
        body = [
            self._main,
            # front: tip at F + l_f (cos θf, sin θf): the flipper frame turned by θf about F
            self._placed(self._front, truth.flipper_front_rad, (g.l_m / 2, 0.0)),
            # rear: tip at R + l_r (−cos θr, sin θr) = R + l_r (cos(π − θr), sin(π − θr))
            self._placed(self._rear, math.pi - truth.flipper_rear_rad, (-g.l_m / 2, 0.0)),
        ]
        return [self._placed(p, pose.pitch, (pose.x, pose.z)) for p in body]

    def strips(self, truth: Truth) -> np.ndarray:
        """The outlines at the left and right track centrelines (6 × N × 3, world, m); shorter
        polygons are padded by repeating their first point (still closed)."""
        half = self.robot.geometry.tread / 2.0
        out = np.empty((6, self._n, 3))
        for i, xz in enumerate(self.parts_world(truth)):
            if len(xz) < self._n:
                xz = np.vstack([xz, np.repeat(xz[:1], self._n - len(xz), axis=0)])
            for j, y in enumerate((truth.lateral_m - half, truth.lateral_m + half)):
                out[2 * i + j, :, 0], out[2 * i + j, :, 1], out[2 * i + j, :, 2] = xz[:, 0], y, xz[:, 1]
        return out


def robot_strips(robot: RobotProfile, truth: Truth) -> np.ndarray:
    """Closed outlines (6 × N × 3, m) of the main track and both flipper pairs, at the left
    and right track centrelines, in the world frame (see :class:`RobotOutline`)."""
    return RobotOutline(robot).strips(truth)


def contact_points(truth: Truth) -> np.ndarray:
    """Contacts (K × 3, m) in the world frame, at the robot's lateral offset."""
    pts = np.zeros((len(truth.contacts), 3))
    if truth.contacts:
        xz = np.asarray(truth.contacts, dtype=float)
        pts[:, 0], pts[:, 1], pts[:, 2] = xz[:, 0], truth.lateral_m, xz[:, 1]
    return pts


# ---------------------------------------------------------------- the logger


class TruthLogger:
    """Logs the simulated world into one recording stream (made by the caller)."""

    def __init__(self, rec: rr.RecordingStream, robot: RobotProfile, stairs: StairProfile) -> None:
        self.rec, self.robot, self.stairs = rec, robot, stairs
        self.outline = RobotOutline(robot)
        self.calls = 0  # log calls made (for the node's statistics)

    def log_static(self) -> None:
        """Once: view coordinates, the stairs, series names and colours."""
        rec = self.rec
        rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log(STAIRS, rr.LineStrips3D(stairs_strips(self.stairs), colors=STAIR_COLOUR, radii=0.004),
                static=True)
        rec.log(ROBOT, rr.LineStrips3D.from_fields(colors=ROBOT_COLOUR, radii=0.005), static=True)
        rec.log(CONTACTS, rr.Points3D.from_fields(colors=CONTACT_COLOUR, radii=0.012), static=True)
        for entity, (name, _value) in SERIES.items():
            rec.log(entity, rr.SeriesLines(names=name), static=True)
        self.calls += 4 + len(SERIES)

    def log_series(self, truth: Truth) -> None:
        """The truth time series at ``truth.t_s`` (5 Scalars)."""
        rec = self.rec
        rec.set_time(TIMELINE, duration=truth.t_s)
        for entity, (_name, value) in SERIES.items():
            rec.log(entity, rr.Scalars(value(truth)))
        self.calls += len(SERIES)

    def log_robot(self, truth: Truth) -> None:
        """The true robot outline at ``truth.t_s``."""
        self.rec.set_time(TIMELINE, duration=truth.t_s)
        self.rec.log(ROBOT, rr.LineStrips3D(self.outline.strips(truth)))
        self.calls += 1

    def log_contacts(self, truth: Truth) -> None:
        """Where the belts touch the stairs, and the centre of gravity, at ``truth.t_s``."""
        rec = self.rec
        rec.set_time(TIMELINE, duration=truth.t_s)
        rec.log(CONTACTS, rr.Points3D(contact_points(truth)))
        rec.log(COG, rr.Points3D(np.array([[truth.cog_x_m, truth.lateral_m, truth.cog_z_m]]), radii=0.02))
        self.calls += 2

    def log_failure(self, failure: Failure) -> None:
        self.rec.set_time(TIMELINE, duration=failure.t_s)
        self.rec.log(FAILURES, rr.TextLog(f"{failure.mode}: {failure.detail}", level="ERROR"))
        self.calls += 1
