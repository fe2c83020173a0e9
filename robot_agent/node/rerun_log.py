"""Rerun logging of what the agent believes, beside the simulator's truth (robot_agent.drivers.sim.rerun_log).

Paths and timelines are the shared scheme of :mod:`shared.rerun_log`, under
``robots/<id>/``: the estimate (``estimate/pitch_deg``, ``roll_deg``,
``heading_error_deg``), flipper angles against the laws' references
(``flippers/…``), commanded belt speeds (``tracks/…``), odometry and steps
(``progress/…``), the supervisor (``supervisor/hold``), the link
(``link/sensor_age_ms``); ``log/phases`` (a TextLog line per phase change) and
``log/events`` (holds, refusals, resets, control, notes); ``stairs_set`` (the
stairs the agent was given, static once set) and ``estimate/body`` — where the
agent believes the robot is, as a transform with the parts below it
(:class:`PoseTracker`; display only: the laws use none of it).

Timelines: ``robot_time`` is the agent's clock (the tick time: telemetry's and
events' ``stamp_s``), ``wall_clock`` its wall-time image (one offset taken at
start). Logging never blocks the control loop: the node offers records to a
bounded queue (a full queue drops the record and counts it) and one thread here
makes the rerun calls, at most ``max_rate_hz`` telemetry records a second on average.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import rerun as rr
import rerun.blueprint as rrb

from shared.rerun_target import RerunTarget
from shared.rerun_log import (
    ESTIMATE_BODY,
    EVENT_LEVELS,
    STAIRS_SET,
    TELEMETRY_SERIES,
    Recording,
    WallClock,
    blueprint as shared_blueprint,
    body_placement,
    close_recording,
    event_leaf,
    event_text,
    log_robot_pose,
    log_robot_parts,
    log_series_styles,
    log_view_coordinates,
    open_recording,
    robot_path,
    set_times,
    stairs_strips,
    telemetry_scalars,
)
from shared.messages import Direction, Event, Phase, Telemetry
from shared.profiles import RobotProfile, StairProfile
from shared.robot_geometry import Pose, outline, part_outlines
from shared.stair_geometry import ground_height, top_edge

LOG = logging.getLogger("stairpilot.rerun")
QUEUE_LENGTH = 128  # records (~2.5 s at 50 Hz) before the newest are dropped
MAX_RATE_HZ = 50.0
RATE_BURST = 2.0  # telemetry records that may come at once (a late tick and the next on time)
POSE_EVERY = 2  # the pose at half the telemetry rate (25 Hz, as the simulator's truth)
OUTLINE_POINTS_PER_CIRCLE = 12
# Where the agent assumes a climb starts (display only; the laws do not use it):
# the simulator's default placement, frontmost point this far before the first
# riser (ascend) or rearmost point this far beyond the top edge (descend).
START_GAP_M = 0.3
ESTIMATE_COLOUR = (40, 140, 230)
STAIRS_SET_COLOUR = (90, 160, 230)
CLOSE_TIMEOUT_S = 5.0


def series_values(tel: Telemetry) -> dict[str, float]:
    """The time-series values of one telemetry sample (degrees, mm/s, m), by leaf below robots/<id>/."""
    return telemetry_scalars(tel)


def blueprint(robot_id: str, stairs: StairProfile | None = None) -> rrb.Blueprint:
    """The layout for the agent and the simulator together (:func:`shared.rerun_log.blueprint`)."""
    return shared_blueprint(robot_id, stairs)


class PoseTracker:
    """Where the agent believes the robot is on the stairs (m, rad): display only.

    x: the body origin, dead-reckoned from odometry increments along the
    estimated pitch (dx = Δd cos θp) from an assumed start placement
    (START_GAP_M, re-anchored while armed); pitch: the estimate; z: the height
    at which the estimated outline rests on the known stairs.
    """

    def __init__(self, robot: RobotProfile, start_gap_m: float = START_GAP_M) -> None:
        self.robot, self.start_gap_m = robot, start_gap_m
        self.x = 0.0
        self._distance: float | None = None
        self._anchor: tuple[Any, ...] | None = None

    def start_x(self, stairs: StairProfile, direction: Direction | None, theta_f: float, theta_r: float) -> float:
        """Body origin x (m) of the start placement: facing the stairs with the frontmost
        point START_GAP_M before the first riser, or, descending, on the upper floor with
        the rearmost point START_GAP_M beyond the top edge."""
        xs = [p[0] for p in outline(self.robot, theta_f, theta_r, OUTLINE_POINTS_PER_CIRCLE)]
        if direction is Direction.DESCEND:
            return top_edge(stairs)[0] + self.start_gap_m - min(xs)
        return -self.start_gap_m - max(xs)

    def update(self, tel: Telemetry, stairs: StairProfile) -> Pose:
        key = (stairs, tel.direction)
        if self._anchor != key or tel.phase is Phase.ARMED or self._distance is None:
            self._anchor = key
            self.x = self.start_x(stairs, tel.direction, tel.flipper_front_rad, tel.flipper_rear_rad)
        else:
            self.x += (tel.distance_m - self._distance) * math.cos(tel.pitch_rad)
        self._distance = tel.distance_m
        return Pose(self.x, self.rest_height(stairs, tel), tel.pitch_rad)

    def rest_height(self, stairs: StairProfile, tel: Telemetry) -> float:
        """Body origin z (m) at which no point of the outline is below the stairs and one touches."""
        parts = part_outlines(self.robot, tel.flipper_front_rad, tel.flipper_rear_rad, Pose(self.x, 0.0, tel.pitch_rad),
                              OUTLINE_POINTS_PER_CIRCLE)
        return max(ground_height(stairs, px) - pz for part in parts for px, pz in part)


def estimate_placement(pose: Pose):
    """The believed body frame in the world (a :class:`shared.rerun_log.Placement`; y = 0: the agent
    has no lateral estimate)."""
    return body_placement(pose.x, 0.0, pose.z, pose.pitch)


class AgentLogger:
    """The rerun edge of the agent node: ``offer_*`` from the loop (never blocks), a thread logs.

    ``recording``: the sinks to close at the end (None: the caller closes ``rec``).
    """

    def __init__(self, rec: rr.RecordingStream, robot: RobotProfile, robot_id: str = "robot", *,
                 recording: Recording | None = None, queue_length: int = QUEUE_LENGTH,
                 max_rate_hz: float = MAX_RATE_HZ, clock: Callable[[], float] = time.monotonic,
                 wall: WallClock | None = None) -> None:
        self.rec, self.robot, self.robot_id, self.recording = rec, robot, robot_id, recording
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_length)
        self._rate_hz = max_rate_hz
        self._clock = clock
        self._wall = wall or WallClock()
        self._tokens, self._last_s = RATE_BURST, clock()
        self.dropped = 0  # records offered while the queue was full
        self.calls = 0  # rerun log calls made
        self.errors = 0
        self._pose = PoseTracker(robot)
        self._stairs_logged: StairProfile | None = None
        self._telemetry_logged = 0
        self._parts_logged = False
        self._thread = threading.Thread(target=self._run, name="agent-rerun", daemon=True)

    def _path(self, leaf: str) -> str:
        return robot_path(self.robot_id, leaf)

    def start(self) -> AgentLogger:
        self._log_static()
        self._thread.start()
        return self

    def _offer(self, item: tuple[Any, ...]) -> bool:
        try:
            self._queue.put_nowait(item)
            return True
        except queue.Full:
            self.dropped += 1
            return False

    def offer_telemetry(self, robot_time_s: float, tel: Telemetry, stairs: StairProfile | None) -> bool:
        """Queue one telemetry sample at ``robot_time_s`` (the agent's clock, s: the tick's time, which
        is ``tel.stamp_s``); False if dropped or too soon."""
        now = self._clock()  # a token bucket: ≤ max_rate_hz on average, a late tick's jitter passes
        self._tokens = min(RATE_BURST, self._tokens + (now - self._last_s) * self._rate_hz)
        self._last_s = now
        if self._tokens < 1.0:
            return False
        self._tokens -= 1.0
        return self._offer(("telemetry", robot_time_s, tel, stairs))

    def offer_events(self, robot_time_s: float, events: list[Event]) -> bool:
        """Queue a tick's events (each is logged at its own ``stamp_s``, the agent's clock)."""
        return self._offer(("events", robot_time_s, events))

    def close(self) -> None:
        """Log what is queued, stop the thread, flush the recording (bounded waits)."""
        if self._thread.is_alive():
            try:
                self._queue.put(None, timeout=CLOSE_TIMEOUT_S)
            except queue.Full:
                pass
            self._thread.join(CLOSE_TIMEOUT_S)
        if self.recording is not None:
            close_recording(self.recording)

    # ------------------------------------------------------------ the logging thread

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            try:
                if item[0] == "telemetry":
                    self._log_telemetry(*item[1:])
                else:
                    self._log_events(*item[1:])
            except Exception as exc:  # noqa: BLE001 - a viewer gone, a bad value: never kill the agent for a plot
                self.errors += 1
                if self.errors == 1:
                    LOG.warning("rerun: logging failed (%s); continuing", exc)

    def _log_static(self) -> None:
        rec = self.rec
        log_view_coordinates(rec, self.robot_id)
        self.calls += 1 + log_series_styles(rec, self.robot_id, TELEMETRY_SERIES)

    def _at(self, robot_time_s: float) -> None:
        set_times(self.rec, robot_time_s=robot_time_s, wall_s=self._wall(robot_time_s))

    def _log_telemetry(self, robot_time_s: float, tel: Telemetry, stairs: StairProfile | None) -> None:
        rec = self.rec
        self._at(robot_time_s)
        values = series_values(tel)
        for leaf, value in values.items():
            rec.log(self._path(leaf), rr.Scalars(value))
        self.calls += len(values)
        if stairs is None:
            return
        if stairs != self._stairs_logged:
            rec.log(self._path(STAIRS_SET), rr.LineStrips3D(stairs_strips(stairs), colors=STAIRS_SET_COLOUR,
                                                             radii=0.002), static=True)
            self._stairs_logged = stairs
            self.calls += 1
        pose = self._pose.update(tel, stairs)
        self._telemetry_logged += 1
        if self._telemetry_logged % POSE_EVERY == 0:
            if not self._parts_logged:  # at the first pose, not static: before it they would sit at the origin
                self.calls += log_robot_parts(rec, self._path(ESTIMATE_BODY), self.robot, ESTIMATE_COLOUR, 0.004,
                                              static=False)
                self._parts_logged = True
            self.calls += log_robot_pose(rec, self._path(ESTIMATE_BODY), self.robot, estimate_placement(pose),
                                         tel.flipper_front_rad, tel.flipper_rear_rad)

    def _log_events(self, _robot_time_s: float, events: list[Event]) -> None:
        rec = self.rec
        for ev in events:
            self._at(ev.stamp_s)
            rec.log(self._path(event_leaf(ev)), rr.TextLog(event_text(ev), level=EVENT_LEVELS[ev.kind]))
            self.calls += 1


def open_logger(target: RerunTarget, recording_id: str, robot: RobotProfile, robot_id: str | None = None, *,
                warn: Callable[[str], None] | None = None) -> AgentLogger | None:
    """A started logger on a new recording (the sink as ``--rerun`` says), or None when rerun
    is off or unavailable (no display, no viewer: one line through ``warn``, never a wait)."""
    robot_id = robot_id or robot.name
    bp = blueprint(robot_id)  # the shared layout covers the simulator's entities too
    recording = open_recording(target, recording_id, blueprint=bp, warn=warn)
    if recording is None:
        return None
    recording.rec.send_blueprint(bp)
    return AgentLogger(recording.rec, robot, robot_id, recording=recording).start()
