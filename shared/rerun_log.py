"""What every rerun logger of stairpilot shares: the sinks, the one entity-path scheme, the timelines,
the blueprint, and the drawings of the stairs and of the robot's rigid parts.

The agent (robot_agent/node/rerun_log.py), the simulator (robot_agent/drivers/sim/rerun_log.py)
and the monitor (console/monitor/record.py) each make one recording stream in
their ``main`` (:func:`open_recording`) and log into it with the paths and
timelines below, so that their recordings line up in one viewer.

**Timelines**, one meaning each, in every process:

* ``robot_time`` — the robot computer's monotonic clock (s): the agent's tick
  time, which is every telemetry's and event's ``stamp_s``. The simulator logs
  its tick time on the same clock (it runs on the robot computer, beside the
  agent), the monitor the ``stamp_s`` of what it receives. One base for all.
* ``sim_time`` — simulated seconds (the truth's ``t_s``): the simulator only.
* ``wall_clock`` — UTC wall time: the agent and the simulator map their
  ``robot_time`` through one offset taken at start (:class:`WallClock`); the
  monitor logs the wall time at which a message arrived.

**Entity paths**, all under ``robots/<id>/`` (world frame of docs/conventions.md:
x along the flight, uphill; y left; z up; m):

=====================================  ===========================================  ==========
path                                   what                                         who
=====================================  ===========================================  ==========
``robots/<id>``                        view coordinates, right-handed, z up (static)  all
``robots/<id>/stairs``                 the stairs that are there (static)           simulator
``robots/<id>/stairs_set``             the stairs the agent was given (static)      agent
``robots/<id>/truth/body``             Transform3D: the true pose (x, lateral, z;   simulator
                                       pitch about y)
``robots/<id>/estimate/body``          Transform3D: where the agent believes it is  agent
``…/body/main_track``                  the main track's outline (static, body       both
                                       frame)
``…/body/front_flipper``,              Transform3D of the flipper pair about its    both
``…/body/rear_flipper``                axle, its outline static in its own frame
``robots/<id>/truth/contacts``, ``cog``  belt contacts, centre of gravity (Points3D)  simulator
``robots/<id>/truth/{pitch_deg, roll_deg, heading_error_deg, accel_g, free_fall_mm}``  simulator
``robots/<id>/estimate/{pitch_deg, roll_deg, heading_error_deg}``      agent, monitor
``robots/<id>/flippers/{front_deg, front_ref_deg, rear_deg, rear_ref_deg}``  agent, monitor
``robots/<id>/tracks/{left_mm_s, right_mm_s}``                         agent, monitor
``robots/<id>/progress/{distance_m, steps_passed}``                    agent, monitor
``robots/<id>/supervisor/hold`` (1 while held), ``link/sensor_age_ms``  agent, monitor
``robots/<id>/log/phases``             TextLog, one line per phase change           agent, monitor
``robots/<id>/log/events``             TextLog: holds, refusals, resets, control,   agent, monitor
                                       notes
``robots/<id>/log/failures``           TextLog: the simulator's ground-truth judges  simulator
=====================================  ===========================================  ==========

Angles are in degrees and speeds in mm/s because people read recordings: the
unit is in every scalar's name. Opening a sink never blocks the caller for
long: no display for ``spawn``, nobody listening for ``connect``, is one line
through ``warn`` and rerun stays off; a ``serve`` port that is taken is a
UserError (one line, exit 2).
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import socket
import subprocess
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from shared.errors import UserError
from shared.messages import Event, EventKind, SupervisorState, Telemetry
from shared.profiles import RobotProfile, StairProfile
from shared.rerun_target import (
    DEFAULT_VIEWER_PORT,
    LOOPBACK,
    RerunTarget,
    grpc_url,
    serve_ports,
    web_viewer_url,
)
from shared.robot_geometry import Circle, hull_of_circles
from shared.stair_geometry import profile, top_edge

APPLICATION_ID = "stairpilot"
ROBOT_TIME = "robot_time"  # the robot computer's monotonic clock, s (see the module doc)
SIM_TIME = "sim_time"  # simulated seconds (the simulator only)
WALL_CLOCK = "wall_clock"  # UTC wall time
TIMELINE = ROBOT_TIME  # the timeline the viewer opens on
VIEWER_PROBE_TIMEOUT_S = 0.5  # connect_grpc blocks ~5 s when nobody listens: look first
FLUSH_TIMEOUT_S = 2.0
FLOOR_SHOWN_M = 2.0  # floor drawn before and after the flight
SERVER_MEMORY_LIMIT = "512MiB"  # what a served stream keeps for viewers that join late; then the oldest goes
WEB_VIEWER_START_S = 10.0  # the web viewer's HTTP port answers within this (the binary starts in ~0.1 s)
WEB_VIEWER_STOP_S = 3.0
LOG = logging.getLogger("stairpilot.rerun")

# ---------------------------------------------------------------- entity paths

ROBOTS = "robots"
STAIRS = "stairs"
STAIRS_SET = "stairs_set"
TRUTH_BODY = "truth/body"
ESTIMATE_BODY = "estimate/body"
MAIN_TRACK, FRONT_FLIPPER, REAR_FLIPPER = "main_track", "front_flipper", "rear_flipper"  # children of a body
PARTS = (MAIN_TRACK, FRONT_FLIPPER, REAR_FLIPPER)
CONTACTS = "truth/contacts"
COG = "truth/cog"
LOG_PHASES = "log/phases"
LOG_EVENTS = "log/events"
LOG_FAILURES = "log/failures"


def robot_path(robot_id: str, leaf: str = "") -> str:
    """``robots/<id>`` or ``robots/<id>/<leaf>``: the one scheme of every stairpilot recording."""
    return f"{ROBOTS}/{robot_id}" + (f"/{leaf}" if leaf else "")


# ---------------------------------------------------------------- timelines


class WallClock:
    """Maps robot time (this machine's monotonic clock, s) to UTC wall time (s since the epoch)
    with one offset taken when made, so that both timelines keep their spacing."""

    def __init__(self, wall: Callable[[], float] = time.time, mono: Callable[[], float] = time.monotonic) -> None:
        self.offset_s = wall() - mono()

    def __call__(self, robot_time_s: float) -> float:
        return robot_time_s + self.offset_s


def set_times(rec: rr.RecordingStream, *, robot_time_s: float | None = None, wall_s: float | None = None,
              sim_time_s: float | None = None) -> None:
    """Set the timelines given (the others keep their last value on this stream)."""
    if robot_time_s is not None:
        rec.set_time(ROBOT_TIME, duration=robot_time_s)
    if wall_s is not None:
        rec.set_time(WALL_CLOCK, timestamp=wall_s)
    if sim_time_s is not None:
        rec.set_time(SIM_TIME, duration=sim_time_s)


# ---------------------------------------------------------------- what the agent and the monitor log

# scalar leaf -> (legend name, colour); the values come from one Telemetry (telemetry_scalars)
TELEMETRY_SERIES: dict[str, tuple[str, tuple[int, int, int]]] = {
    "estimate/pitch_deg": ("pitch (estimate) °", (40, 140, 230)),
    "estimate/roll_deg": ("roll (estimate) °", (60, 180, 80)),
    "estimate/heading_error_deg": ("heading error (estimate) °", (200, 80, 200)),
    "flippers/front_deg": ("front flipper °", (230, 120, 30)),
    "flippers/front_ref_deg": ("front flipper reference °", (250, 200, 120)),
    "flippers/rear_deg": ("rear flipper °", (30, 120, 200)),
    "flippers/rear_ref_deg": ("rear flipper reference °", (130, 190, 250)),
    "tracks/left_mm_s": ("left track mm/s", (200, 60, 60)),
    "tracks/right_mm_s": ("right track mm/s", (60, 60, 200)),
    "progress/distance_m": ("odometry distance m", (120, 120, 120)),
    "progress/steps_passed": ("steps passed", (90, 90, 90)),
    "supervisor/hold": ("supervisor holds (1)", (220, 30, 30)),
    "link/sensor_age_ms": ("newest sensor frame's age at the tick ms", (150, 150, 60)),
}
# scalar leaf -> (legend name, colour): the simulator's ground truth
TRUTH_SERIES: dict[str, tuple[str, tuple[int, int, int]]] = {
    "truth/pitch_deg": ("pitch (truth) °", (20, 60, 120)),
    "truth/roll_deg": ("roll (truth) °", (20, 100, 40)),
    "truth/heading_error_deg": ("heading error (truth) °", (110, 40, 110)),
    "truth/accel_g": ("acceleration, 20 ms mean (truth) g", (200, 40, 40)),
    "truth/free_fall_mm": ("largest free fall (truth) mm", (120, 60, 0)),
}
# rerun's TextLog levels per event kind: what an operator should look at first
EVENT_LEVELS = {
    EventKind.HOLD: "ERROR",
    EventKind.REFUSAL: "WARN",
    EventKind.PHASE: "INFO",
    EventKind.RESET: "INFO",
    EventKind.CONTROL: "INFO",
    EventKind.INFO: "DEBUG",
}


def telemetry_scalars(tel: Telemetry) -> dict[str, float]:
    """Scalar leaf (below robots/<id>/) -> value of one telemetry sample, in the units the leaf names.
    Heading error only while it is observable (no point rather than a made-up 0)."""
    out = {
        "estimate/pitch_deg": math.degrees(tel.pitch_rad),
        "estimate/roll_deg": math.degrees(tel.roll_rad),
        "flippers/front_deg": math.degrees(tel.flipper_front_rad),
        "flippers/front_ref_deg": math.degrees(tel.flipper_front_ref_rad),
        "flippers/rear_deg": math.degrees(tel.flipper_rear_rad),
        "flippers/rear_ref_deg": math.degrees(tel.flipper_rear_ref_rad),
        "tracks/left_mm_s": tel.track_left_mps * 1000.0,
        "tracks/right_mm_s": tel.track_right_mps * 1000.0,
        "progress/distance_m": tel.distance_m,
        "progress/steps_passed": float(tel.steps_passed),
        "supervisor/hold": 0.0 if tel.supervisor is SupervisorState.OK else 1.0,
        "link/sensor_age_ms": tel.link_age_s * 1000.0,
    }
    if tel.heading_error_rad is not None:
        out["estimate/heading_error_deg"] = math.degrees(tel.heading_error_rad)
    return out


def event_leaf(ev: Event) -> str:
    """Phase changes go to the phase log, everything else to the event log."""
    return LOG_PHASES if ev.kind is EventKind.PHASE else LOG_EVENTS


def event_text(ev: Event) -> str:
    if ev.kind is EventKind.PHASE:
        return ev.text
    code = f" [{ev.code}]" if ev.code else ""
    return f"{ev.kind.value}{code}: {ev.text}"


def log_series_styles(rec: rr.RecordingStream, robot_id: str,
                      series: Mapping[str, tuple[str, tuple[int, int, int]]]) -> int:
    """Once per robot and stream: each series' legend name and colour (static). Returns the calls made."""
    for leaf, (name, colour) in series.items():
        rec.log(robot_path(robot_id, leaf), rr.SeriesLines(names=name, colors=colour), static=True)
    return len(series)


def log_view_coordinates(rec: rr.RecordingStream, robot_id: str) -> None:
    rec.log(robot_path(robot_id), rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)


# ---------------------------------------------------------------- drawings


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


OUTLINE_POINTS_PER_CIRCLE = 12  # rim samples per pulley: a drawing, not a contact model


def part_polygons(robot: RobotProfile, points_per_circle: int = OUTLINE_POINTS_PER_CIRCLE) -> dict[str, np.ndarray]:
    """Each rigid part's closed side outline (N × 2: x, z in m) in its own frame: the main track in
    the body frame (axles at x = ±l_m/2); each flipper pair in a frame at its axle, its tip along +x."""
    g = robot.geometry

    def closed(circles: list[Circle]) -> np.ndarray:
        hull = hull_of_circles(circles, points_per_circle)
        return np.asarray(hull + hull[:1], dtype=float)

    return {
        MAIN_TRACK: closed([Circle((g.l_m / 2, 0.0), g.r_m), Circle((-g.l_m / 2, 0.0), g.r_m)]),
        FRONT_FLIPPER: closed([Circle((0.0, 0.0), g.r_m), Circle((g.l_f, 0.0), g.r_f)]),
        REAR_FLIPPER: closed([Circle((0.0, 0.0), g.r_m), Circle((g.l_r, 0.0), g.r_r)]),
    }


def part_strips(robot: RobotProfile) -> dict[str, list[np.ndarray]]:
    """Each part's outline as line strips (N × 3, m) in its own frame, at both track centrelines
    (y = ±tread/2): what is logged once, statically, under ``…/body/<part>``."""
    half = robot.geometry.tread / 2.0
    return {part: [np.column_stack([xz[:, 0], np.full(len(xz), y), xz[:, 1]]) for y in (-half, half)]
            for part, xz in part_polygons(robot).items()}


@dataclass(frozen=True)
class Placement:
    """A rigid motion in the sagittal plane as rerun gets it: ``translation`` (m), then a rotation
    by ``angle_rad`` in the x-z plane, + = x turning toward z (nose up): about +y by −angle."""

    translation: tuple[float, float, float]
    angle_rad: float

    def transform(self) -> rr.Transform3D:
        return rr.Transform3D(translation=self.translation,
                              rotation=rr.RotationAxisAngle(axis=(0.0, 1.0, 0.0), radians=-self.angle_rad))

    def apply(self, points: np.ndarray) -> np.ndarray:
        """``points`` (N × 3) of the child frame in the parent frame, as the viewer places them."""
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        x, y, z = points[:, 0], points[:, 1], points[:, 2]
        tx, ty, tz = self.translation
        return np.column_stack([tx + c * x - s * z, ty + y, tz + s * x + c * z])


def body_placement(x_m: float, lateral_m: float, z_m: float, pitch_rad: float) -> Placement:
    """The body frame in the world: origin at (x, lateral, z), pitched by θp (nose up +)."""
    return Placement((x_m, lateral_m, z_m), pitch_rad)


def flipper_placements(robot: RobotProfile, front_rad: float, rear_rad: float) -> dict[str, Placement]:
    """Each flipper pair's frame in the body frame: at its axle, turned by its joint angle (0 = straight
    out, + = up: the front by θf, the rear, whose tip points backward, by π − θr)."""
    g = robot.geometry
    return {FRONT_FLIPPER: Placement((g.l_m / 2, 0.0, 0.0), front_rad),
            REAR_FLIPPER: Placement((-g.l_m / 2, 0.0, 0.0), math.pi - rear_rad)}


def log_robot_parts(rec: rr.RecordingStream, body: str, robot: RobotProfile, colour: tuple[int, int, int],
                    radius_m: float, *, static: bool = True) -> int:
    """Once: each part's outline in its own frame under ``body`` (an entity path). Returns the calls.

    ``static=False`` logs them at the current time instead: a pose that begins later (the agent's,
    once it has stairs) must not have its parts drawn at the origin before then, as static data,
    which holds for all times, would be."""
    for part, strips in part_strips(robot).items():
        rec.log(f"{body}/{part}", rr.LineStrips3D(strips, colors=colour, radii=radius_m), static=static)
    return len(PARTS)


def log_robot_pose(rec: rr.RecordingStream, body: str, robot: RobotProfile, placement: Placement,
                   front_rad: float, rear_rad: float) -> int:
    """The robot's pose now: the body's transform and both flipper joints' (3 calls)."""
    rec.log(body, placement.transform())
    for part, p in flipper_placements(robot, front_rad, rear_rad).items():
        rec.log(f"{body}/{part}", p.transform())
    return 3


def robot_world_strips(robot: RobotProfile, placement: Placement, front_rad: float,
                       rear_rad: float) -> dict[str, list[np.ndarray]]:
    """The outlines in the world, composed exactly as the viewer composes the logged transforms
    (for tests and anyone who wants points)."""
    flippers = flipper_placements(robot, front_rad, rear_rad)
    out = {}
    for part, strips in part_strips(robot).items():
        inner = flippers.get(part)
        out[part] = [placement.apply(inner.apply(s) if inner is not None else s) for s in strips]
    return out


# ---------------------------------------------------------------- the blueprint


SIDE_VIEW_DISTANCE_M = 2.0  # the side view's eye at least this far to the right of the flight (−y), m


def side_view_eye(stairs: StairProfile | None) -> rrb.EyeControls3D:
    """An eye on the robot's right looking across the flight's middle (−y toward +y), z up."""
    if stairs is None:
        cx, cz, span = 0.5, 0.3, 2.0
    else:
        top_x, top_z = top_edge(stairs)
        cx, cz, span = top_x / 2.0, top_z / 2.0, top_x + 2.0
    d = max(SIDE_VIEW_DISTANCE_M, 0.9 * span)
    return rrb.EyeControls3D(position=(cx, -d, cz), look_target=(cx, 0.0, cz), eye_up=(0.0, 0.0, 1.0))


def robot_views(robot_id: str, stairs: StairProfile | None = None) -> rrb.Horizontal:
    """The views an engineer wants of one robot: it on the stairs seen from the side (truth and
    estimate), attitude estimate against truth, flipper angles against references, tracks, and
    the phases and events as text logs."""
    root = "/" + robot_path(robot_id)
    return rrb.Horizontal(
        rrb.Vertical(
            rrb.Spatial3DView(
                name=f"{robot_id}: side view (truth orange, estimate blue)", origin=root,
                contents=["+ $origin/stairs", "+ $origin/stairs_set", "+ $origin/truth/body/**",
                          "+ $origin/estimate/body/**", "+ $origin/truth/contacts", "+ $origin/truth/cog"],
                eye_controls=side_view_eye(stairs)),
            rrb.Horizontal(
                rrb.TextLogView(name="phases", origin=root, contents=[f"+ $origin/{LOG_PHASES}"]),
                rrb.TextLogView(name="events and failures", origin=root,
                                contents=[f"+ $origin/{LOG_EVENTS}", f"+ $origin/{LOG_FAILURES}"]),
            ),
            row_shares=[3, 2],
        ),
        rrb.Vertical(
            rrb.TimeSeriesView(name="attitude: estimate against truth", origin=root, contents=[
                "+ $origin/estimate/pitch_deg", "+ $origin/truth/pitch_deg",
                "+ $origin/estimate/roll_deg", "+ $origin/truth/roll_deg",
                "+ $origin/estimate/heading_error_deg", "+ $origin/truth/heading_error_deg"]),
            rrb.TimeSeriesView(name="flipper angles and references", origin=root,
                               contents=["+ $origin/flippers/**"]),
            rrb.TimeSeriesView(name="tracks", origin=root, contents=["+ $origin/tracks/**"]),
            rrb.TimeSeriesView(name="shock (truth)", origin=root,
                               contents=["+ $origin/truth/accel_g", "+ $origin/truth/free_fall_mm"]),
        ),
        column_shares=[3, 2],
        name=robot_id,
    )


def blueprint(robot_ids: str | Sequence[str], stairs: StairProfile | None = None) -> rrb.Blueprint:
    """The default layout (pure): :func:`robot_views` of one robot, or a tab per robot; the time
    panel on ``robot_time``. ``stairs``: where the side view looks (else a 1 m flight's middle)."""
    ids = [robot_ids] if isinstance(robot_ids, str) else list(robot_ids)
    views = [robot_views(rid, stairs) for rid in ids]
    root = views[0] if len(views) == 1 else rrb.Tabs(*views)
    return rrb.Blueprint(root, rrb.TimePanel(timeline=TIMELINE), collapse_panels=False)


# ---------------------------------------------------------------- sinks


def _listening(url: str) -> bool:
    parts = urlsplit(url)
    try:
        with socket.create_connection((parts.hostname, parts.port), timeout=VIEWER_PROBE_TIMEOUT_S):
            return True
    except OSError:
        return False


def _port_taken(port: int) -> bool:
    """True when ``port`` cannot be bound on the loopback interface (someone listens there)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((LOOPBACK, port))
        except OSError:
            return True
    return False


def rerun_executable() -> str | None:
    """The rerun viewer binary of the installed rerun-sdk (not the Python wrapper script: signals
    must reach the process that serves), else ``rerun`` on PATH."""
    try:
        import rerun_cli
    except ImportError:
        rerun_cli = None
    if rerun_cli is not None:
        binary = Path(rerun_cli.__file__).with_name("rerun")
        if binary.is_file():
            return str(binary)
    return shutil.which("rerun")


def _dies_with_parent() -> list[str]:
    """A command prefix that makes the child get SIGTERM when this process dies (even by SIGKILL):
    util-linux ``setpriv --pdeathsig``, where there is one (no preexec_fn: this process has threads)."""
    setpriv = shutil.which("setpriv")
    return [setpriv, "--pdeathsig", "TERM", "--"] if setpriv else []


def _check_writable(path: str) -> None:
    """rerun reports an unwritable file on its own thread, later: look now (creates the file)."""
    try:
        with open(path, "ab"):
            pass
    except OSError as exc:
        raise UserError(f"--rerun save={path!r}: cannot write the recording there "
                        f"({exc.strerror or exc})") from None


class WebViewer:
    """rerun's web viewer (HTML and Wasm) served on 127.0.0.1:``web_port``, pointed at ``grpc``.

    ``rr.serve_web_viewer`` listens on every interface (0.0.0.0, rerun-sdk 0.41 has no bind
    parameter), so the web viewer is served by the wheel's own ``rerun`` binary with
    ``--serve-web --bind 127.0.0.1``: a child of this process (in its process group) that
    dies with it (``setpriv --pdeathsig``) and is stopped by :meth:`close`. It serves files
    only; the data goes from this process's gRPC server to the browser.
    """

    def __init__(self, web_port: int, grpc: str) -> None:
        self.web_port, self.grpc = web_port, grpc
        self.url = web_viewer_url(web_port, grpc)
        self.process: subprocess.Popen | None = None

    def start(self) -> str | None:
        """Start serving; None once the page answers, else why not (one line)."""
        exe = rerun_executable()
        if exe is None:
            return "the rerun binary of rerun-sdk was not found, so no web viewer is served"
        argv = [*_dies_with_parent(), exe, "--serve-web", "--bind", LOOPBACK,
                "--web-viewer-port", str(self.web_port), self.grpc]
        try:
            self.process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                            stderr=subprocess.DEVNULL)
        except OSError as exc:
            return f"could not start the web viewer ({exe}): {exc}"
        deadline = time.monotonic() + WEB_VIEWER_START_S
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                return f"the web viewer exited at once (status {self.process.returncode})"
            if _listening(f"http://{LOOPBACK}:{self.web_port}"):
                return None
            time.sleep(0.05)
        return f"the web viewer did not answer on port {self.web_port} within {WEB_VIEWER_START_S:g} s"

    def close(self) -> None:
        proc, self.process = self.process, None
        if proc is None or proc.poll() is not None:
            return
        proc.terminate()
        try:
            proc.wait(WEB_VIEWER_STOP_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(WEB_VIEWER_STOP_S)


@dataclass
class Recording:
    """One process's recording stream and its sinks. ``grpc_url``: the server it streams to or
    serves (else ""); ``web_url``: the page that shows it in a browser (``serve`` only)."""

    rec: rr.RecordingStream
    target: RerunTarget
    grpc_url: str = ""
    web_url: str = ""
    web: WebViewer | None = None

    def describe(self) -> str:
        """Where the recording goes, in words (for a ready line)."""
        if self.target.kind == "serve":
            where = f"served at {self.grpc_url}" + (f", web viewer {self.web_url}" if self.web_url else "")
        elif self.target.kind == "connect":
            where = f"streamed to {self.grpc_url}"
        elif self.target.kind == "save":
            where = f"saved to {self.target.where}"
        else:
            where = "to a spawned viewer"
        return where + (f", also saved to {self.target.save}" if self.target.save else "")

    def close(self) -> None:
        """Flush what is logged (bounded wait); files get their footer; the web viewer stops."""
        try:
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            if self.target.kind == "save" or self.target.save:
                self.rec.disconnect()  # closes the file sink: the footer is written now
        except RuntimeError as exc:  # a viewer that went away: nothing more to do
            LOG.warning("rerun: could not flush the recording: %s", exc)
        if self.web is not None:
            self.web.close()


def open_recording(
    target: RerunTarget,
    recording_id: str,
    *,
    blueprint: rrb.Blueprint | None = None,
    env: Mapping[str, str] | None = None,
    warn: Callable[[str], None] | None = None,
) -> Recording | None:
    """A recording stream with its sinks attached, or None when rerun is off or cannot be had.

    ``spawn`` without a display (no DISPLAY or WAYLAND_DISPLAY) and ``connect``
    to an address where nobody listens each give one line through ``warn``
    (default: the log) saying how to get a viewer instead, and return None.
    ``serve`` on a port that is taken raises UserError.
    """
    env = os.environ if env is None else env
    warn = warn or LOG.warning
    if target.kind == "off":
        return None
    if target.kind == "spawn" and not (env.get("DISPLAY") or env.get("WAYLAND_DISPLAY")):
        warn("rerun: no display here (DISPLAY and WAYLAND_DISPLAY are unset), so no viewer is spawned; "
             "use --rerun serve (a web viewer on 127.0.0.1) or record with --rerun save=FILE.rrd and open it "
             f"with `rerun FILE.rrd`, or start `rerun --serve-grpc --bind 127.0.0.1` and use "
             f"--rerun connect=127.0.0.1:{DEFAULT_VIEWER_PORT}")
        return None
    if target.kind == "connect" and not _listening(target.where):
        warn(f"rerun: no viewer listens at {target.where}; start one first (`rerun`, or "
             f"`rerun --serve-grpc --bind 127.0.0.1` on a headless machine), use --rerun serve, "
             f"or --rerun save=FILE.rrd; continuing without rerun")
        return None
    if target.kind == "serve":
        grpc_port, web_port = serve_ports(target.where)
        for port in (grpc_port, web_port):
            if _port_taken(port):
                raise UserError(f"--rerun serve: port {port} on {LOOPBACK} is taken (a rerun viewer, or another "
                                f"--rerun serve?); choose free ones with --rerun serve=GRPC_PORT:WEB_PORT")
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    file_sinks = []
    save_path = target.where if target.kind == "save" else target.save
    if save_path:
        _check_writable(save_path)
        file_sinks = [rr.FileSink(save_path)]
    if target.kind == "save":
        rec.set_sinks(*file_sinks, default_blueprint=blueprint)
        return Recording(rec, target)
    if target.kind == "spawn":
        rec.spawn(connect=True, default_blueprint=blueprint)
        return Recording(rec, target)
    if target.kind == "connect":
        rec.set_sinks(rr.GrpcSink(target.where), *file_sinks, default_blueprint=blueprint)
        return Recording(rec, target, grpc_url=target.where)
    # serve: rerun's gRPC server in this process, bound to loopback (rr.serve_grpc binds 0.0.0.0)
    server = rr.GrpcServerSink(bind_ip=LOOPBACK, port=grpc_port, server_memory_limit=SERVER_MEMORY_LIMIT)
    rec.set_sinks(server, *file_sinks, default_blueprint=blueprint)
    url = grpc_url(grpc_port)
    web = WebViewer(web_port, url)
    why_not = web.start()
    if why_not is not None:
        warn(f"rerun: {why_not}; the gRPC server runs at {url} (`rerun --connect {url}`)")
        web.close()
        return Recording(rec, target, grpc_url=url)
    return Recording(rec, target, grpc_url=url, web_url=web.url, web=web)


def close_recording(recording: Recording) -> None:
    """Flush and finish ``recording`` (see :meth:`Recording.close`)."""
    recording.close()
