"""Rerun logging of what the agent believes, beside the simulator's truth (robot_agent.drivers.sim.rerun_log).

Entity paths, on the ``robot_time`` timeline (sensor stamps, s — the simulator
logs truth on the same timeline, so both line up in one viewer):

* ``agent/pitch_deg``, ``agent/roll_deg``, ``agent/heading_error_deg`` — the estimate;
* ``agent/flipper_front_deg`` vs ``agent/flipper_front_ref_deg``, rear likewise —
  measured flipper angles against the laws' references;
* ``agent/track_left_mm_s``, ``agent/track_right_mm_s`` — commanded belt speeds;
* ``agent/distance_m`` — odometry; ``agent/phase_index`` — the phase as a number
  (its index in ``shared.messages.Phase``), ``agent/phase_log`` — a TextLog line
  per phase change, ``agent/events`` — every other event (holds, refusals, ...);
* ``world/estimate/robot`` — the robot's outline where the agent believes it is
  (:class:`PoseTracker`), ``world/stairs`` — the stairs, static, once they are set.

Logging never blocks the control loop: the node offers records to a bounded
queue (a full queue drops the record and counts it) and one thread here makes
the rerun calls, at most ``max_rate_hz`` telemetry records a second on average.
"""

from __future__ import annotations

import math
import queue
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from shared.rerun_target import RerunTarget
from shared.rerun_log import close_recording, open_recording, stairs_strips
from shared.messages import Direction, Event, EventKind, Phase, Telemetry
from shared.profiles import RobotProfile, StairProfile
from shared.robot_geometry import Pose, outline, part_outlines
from shared.stair_geometry import ground_height, top_edge

TIMELINE = "robot_time"
STAIRS = "world/stairs"
ROBOT = "world/estimate/robot"
PHASE_LOG = "agent/phase_log"
EVENTS = "agent/events"
PHASE_INDEX = "agent/phase_index"
PHASES = list(Phase)
QUEUE_LENGTH = 128  # records (~2.5 s at 50 Hz) before the newest are dropped
MAX_RATE_HZ = 50.0
RATE_BURST = 2.0  # telemetry records that may come at once (a late tick and the next on time)
OUTLINE_EVERY = 2  # the outline (the costliest call) at half the telemetry rate
OUTLINE_POINTS_PER_CIRCLE = 12
# Where the agent assumes a climb starts (display only; the laws do not use it):
# the simulator's default placement, frontmost point this far before the first
# riser (ascend) or rearmost point this far beyond the top edge (descend).
START_GAP_M = 0.3
ESTIMATE_COLOUR = (40, 140, 230)
CLOSE_TIMEOUT_S = 5.0


def _deg(rad: float) -> float:
    return math.degrees(rad)


# entity -> (legend name, colour, value of a Telemetry in display units, or None for none)
SERIES: dict[str, tuple[str, tuple[int, int, int], Callable[[Telemetry], float | None]]] = {
    "agent/pitch_deg": ("pitch (estimate) °", (40, 140, 230), lambda t: _deg(t.pitch_rad)),
    "agent/roll_deg": ("roll (estimate) °", (60, 180, 80), lambda t: _deg(t.roll_rad)),
    "agent/heading_error_deg": ("heading error (estimate) °", (200, 80, 200),
                                lambda t: None if t.heading_error_rad is None else _deg(t.heading_error_rad)),
    "agent/flipper_front_deg": ("front flipper °", (230, 120, 30), lambda t: _deg(t.flipper_front_rad)),
    "agent/flipper_front_ref_deg": ("front flipper reference °", (250, 200, 120),
                                    lambda t: _deg(t.flipper_front_ref_rad)),
    "agent/flipper_rear_deg": ("rear flipper °", (30, 120, 200), lambda t: _deg(t.flipper_rear_rad)),
    "agent/flipper_rear_ref_deg": ("rear flipper reference °", (130, 190, 250),
                                   lambda t: _deg(t.flipper_rear_ref_rad)),
    "agent/track_left_mm_s": ("left track mm/s", (200, 60, 60), lambda t: t.track_left_mps * 1000.0),
    "agent/track_right_mm_s": ("right track mm/s", (60, 60, 200), lambda t: t.track_right_mps * 1000.0),
    "agent/distance_m": ("odometry distance m", (120, 120, 120), lambda t: t.distance_m),
    PHASE_INDEX: ("phase (index in Phase)", (0, 0, 0), lambda t: float(PHASES.index(t.phase))),
}


def series_values(tel: Telemetry) -> dict[str, float]:
    """The time-series values of one telemetry sample (degrees, mm/s, m), by entity."""
    out = {}
    for entity, (_name, _colour, value) in SERIES.items():
        v = value(tel)
        if v is not None:
            out[entity] = v
    return out


def blueprint() -> rrb.Blueprint:
    """The layout for the agent and the simulator together: the world in 3D; attitude
    (estimate and truth), flippers against their references, tracks, phase and events."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="world: estimate (blue) and truth", origin="/world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="attitude", origin="/", contents=[
                    "/agent/pitch_deg", "/agent/roll_deg", "/agent/heading_error_deg",
                    "/truth/pitch_deg", "/truth/roll_deg", "/truth/heading_deg"]),
                rrb.TimeSeriesView(name="flippers vs references", origin="/", contents=[
                    "/agent/flipper_front_deg", "/agent/flipper_front_ref_deg",
                    "/agent/flipper_rear_deg", "/agent/flipper_rear_ref_deg"]),
                rrb.TimeSeriesView(name="tracks", origin="/", contents=[
                    "/agent/track_left_mm_s", "/agent/track_right_mm_s"]),
                rrb.TimeSeriesView(name="phase", origin="/", contents=[f"/{PHASE_INDEX}"]),
                rrb.TextLogView(name="phases and events", origin="/", contents=[
                    f"/{PHASE_LOG}", f"/{EVENTS}", "/truth/failures"]),
            ),
            column_shares=[3, 2],
        )
    )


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


def robot_strips(robot: RobotProfile, pose: Pose, theta_f: float, theta_r: float) -> list[np.ndarray]:
    """Closed outlines (N×3, m) of the three rigid parts at both track centrelines (y = ±tread/2)."""
    half = robot.geometry.tread / 2.0
    strips = []
    for part in part_outlines(robot, theta_f, theta_r, pose, OUTLINE_POINTS_PER_CIRCLE):
        xz = np.asarray(part + part[:1], dtype=float)
        for y in (-half, half):
            strips.append(np.column_stack([xz[:, 0], np.full(len(xz), y), xz[:, 1]]))
    return strips


def event_level(ev: Event) -> str:
    if ev.kind is EventKind.HOLD:
        return "ERROR"
    if ev.kind is EventKind.REFUSAL:
        return "WARN"
    return "INFO"


class AgentLogger:
    """The rerun edge of the agent node: ``offer_*`` from the loop (never blocks), a thread logs."""

    def __init__(self, rec: rr.RecordingStream, robot: RobotProfile, *, target: RerunTarget | None = None,
                 queue_length: int = QUEUE_LENGTH, max_rate_hz: float = MAX_RATE_HZ,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.rec, self.robot, self.target = rec, robot, target
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_length)
        self._rate_hz = max_rate_hz
        self._clock = clock
        self._tokens, self._last_s = RATE_BURST, clock()
        self.dropped = 0  # records offered while the queue was full
        self.calls = 0  # rerun log calls made
        self.errors = 0
        self._pose = PoseTracker(robot)
        self._stairs_logged: StairProfile | None = None
        self._telemetry_logged = 0
        self._thread = threading.Thread(target=self._run, name="agent-rerun", daemon=True)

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
        """Queue one telemetry sample (s on the robot_time timeline); False if dropped or too soon."""
        now = self._clock()  # a token bucket: ≤ max_rate_hz on average, a late tick's jitter passes
        self._tokens = min(RATE_BURST, self._tokens + (now - self._last_s) * self._rate_hz)
        self._last_s = now
        if self._tokens < 1.0:
            return False
        self._tokens -= 1.0
        return self._offer(("telemetry", robot_time_s, tel, stairs))

    def offer_events(self, robot_time_s: float, events: list[Event]) -> bool:
        return self._offer(("events", robot_time_s, events))

    def close(self) -> None:
        """Log what is queued, stop the thread, flush the recording (bounded waits)."""
        if self._thread.is_alive():
            try:
                self._queue.put(None, timeout=CLOSE_TIMEOUT_S)
            except queue.Full:
                pass
            self._thread.join(CLOSE_TIMEOUT_S)
        if self.target is not None:
            close_recording(self.rec, self.target)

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
        for entity, (name, colour, _value) in SERIES.items():
            rec.log(entity, rr.SeriesLines(names=name, colors=colour), static=True)
        rec.log(ROBOT, rr.LineStrips3D.from_fields(colors=ESTIMATE_COLOUR, radii=0.004), static=True)
        self.calls += len(SERIES) + 1

    def _log_telemetry(self, robot_time_s: float, tel: Telemetry, stairs: StairProfile | None) -> None:
        rec = self.rec
        rec.set_time(TIMELINE, duration=robot_time_s)
        for entity, value in series_values(tel).items():
            rec.log(entity, rr.Scalars(value))
        self.calls += len(SERIES)
        if stairs is None:
            return
        if stairs != self._stairs_logged:
            rec.log(STAIRS, rr.LineStrips3D(stairs_strips(stairs), colors=(150, 150, 150), radii=0.004),
                    static=True)
            self._stairs_logged = stairs
            self.calls += 1
        pose = self._pose.update(tel, stairs)
        self._telemetry_logged += 1
        if self._telemetry_logged % OUTLINE_EVERY == 0:
            rec.log(ROBOT, rr.LineStrips3D(robot_strips(self.robot, pose, tel.flipper_front_rad,
                                                        tel.flipper_rear_rad)))
            self.calls += 1

    def _log_events(self, robot_time_s: float, events: list[Event]) -> None:
        rec = self.rec
        rec.set_time(TIMELINE, duration=robot_time_s)
        for ev in events:
            if ev.kind is EventKind.PHASE:
                rec.log(PHASE_LOG, rr.TextLog(ev.text, level="INFO"))
            else:
                code = f" [{ev.code}]" if ev.code else ""
                rec.log(EVENTS, rr.TextLog(f"{ev.kind.value}{code}: {ev.text}", level=event_level(ev)))
            self.calls += 1


def open_logger(target: RerunTarget, recording_id: str, robot: RobotProfile, *,
                warn: Callable[[str], None] | None = None) -> AgentLogger | None:
    """A started logger on a new recording (the sink as ``--rerun`` says), or None when rerun
    is off or unavailable (no display, no viewer: one line through ``warn``, never a wait)."""
    # the agent's layout covers the simulator's entities too
    rec = open_recording(target, recording_id, blueprint=blueprint(), warn=warn)
    if rec is None:
        return None
    rec.send_blueprint(blueprint())
    return AgentLogger(rec, robot, target=target).start()
