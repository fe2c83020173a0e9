"""The mock robot's per-period path as it was written before the speed work (issue 15):
one model function per concern (World.update_servos / advance / body_state, yaw_step,
the per-sample IMU walk, ShockMeter.update, FailureJudge.update with a JudgeInput), run
in turn. tests/test_sim_speed.py holds the fast Simulator, which computes the same in one
function, equal to it bit for bit. A change to the model changes both.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Literal

import numpy as np

from robot_agent.drivers.sim.belts import TRACK_ACCEL_LIMIT_MPS2, ramp
from robot_agent.drivers.sim.failures import DRIVEN_SPEED_MPS, Failure, FailureJudge, JudgeInput
from robot_agent.drivers.sim.faults import Faults
from robot_agent.drivers.sim.sensors import (
    Encoders,
    SensorNoise,
    body_rates,
    elevation_angles,
    noise_scale,
    world_to_body,
)
from robot_agent.drivers.sim.simulator import NORMAL_BLOCK_STEPS, NORMALS_PER_STEP, SETTLE_TIME_S, SLIP_RATIO_WINDOW_S, YAW_NORMAL
from robot_agent.drivers.sim.stairs_body import stair_edges
from robot_agent.drivers.sim.truth import SHOCK_WINDOW_S, FreeFallMeter, ShockMeter, Truth, region_of, steps_passed
from robot_agent.drivers.sim.world import DROP_CLEARANCE_M, BodyState, World, outline_extent
from robot_agent.drivers.sim.yaw import YawState, yaw_step
from shared.messages import ActuatorCommand, SensorFrame
from shared.profiles import RobotProfile, StairProfile
from shared.units import G_MPS2

Placement = Literal["ascend", "descend"]


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class _PerSampleImu:
    """The IMU noise one sample at a time: bias walk, then bias + white noise."""

    def __init__(self, noise: SensorNoise, rng: np.random.Generator) -> None:
        self.noise = noise
        self.accel_bias = [float(b) for b in rng.normal(0.0, 1.0, 3) * noise.accel_bias]
        self.gyro_bias = [float(b) for b in rng.normal(0.0, 1.0, 3) * noise.gyro_bias]

    def measure(self, specific_force, rate, normals):
        n = self.noise
        ab, gb = self.accel_bias, self.gyro_bias
        aw, gw, awalk, gwalk = n.accel_white, n.gyro_white, n.accel_walk, n.gyro_walk
        ab[0] += awalk * normals[6]
        ab[1] += awalk * normals[7]
        ab[2] += awalk * normals[8]
        gb[0] += gwalk * normals[9]
        gb[1] += gwalk * normals[10]
        gb[2] += gwalk * normals[11]
        accel = (
            specific_force[0] + ab[0] + aw * normals[0],
            specific_force[1] + ab[1] + aw * normals[1],
            specific_force[2] + ab[2] + aw * normals[2],
        )
        gyro = (
            rate[0] + gb[0] + gw * normals[3],
            rate[1] + gb[1] + gw * normals[4],
            rate[2] + gb[2] + gw * normals[5],
        )
        return accel, gyro


class ReferenceSimulator:
    """The simulator as it was before the speed work (issue 15), one model function per concern."""

    def __init__(
        self, robot: RobotProfile, stairs: StairProfile, *, seed: int = 0, noise: str = "default"
    ) -> None:
        noise_scale(noise)  # refuse an unknown preset at once
        self.robot, self.stairs = robot, stairs
        self.seed, self.noise = seed, noise
        self.dt = 1.0 / robot.imu.rate
        self.physics_steps = round(robot.sim.physics_rate / robot.imu.rate)
        self.physics_dt = self.dt / self.physics_steps
        self.t = 0.0
        self._world: World | None = None

    # ------------------------------------------------------------ episode

    def reset(
        self,
        seed: int | None = None,
        *,
        placement: Placement = "ascend",
        heading_error_rad: float = 0.0,
        flipper_rad: float | tuple[float, float] | None = None,
        gap_m: float = 0.3,
    ) -> SensorFrame:
        """Start an episode at t = 0 and return its first sensor frame.

        ascend: on the lower floor facing the stairs, the robot's front ``gap_m`` before
        the first riser. descend: on the upper floor facing away from the flight, its
        rear ``gap_m`` before the top edge (it climbs down driving backward).
        flipper_rad: both flippers, or (front, rear); default ``controller.folded_start``;
        clamped to the flipper range. seed None: the constructor's seed.
        Fault injections of a previous episode are cleared.
        """
        r = self.robot
        if placement not in ("ascend", "descend"):
            raise ValueError(f"placement {placement!r} is not known; allowed: 'ascend', 'descend'")
        if not (math.isfinite(gap_m) and gap_m >= 0.0):
            raise ValueError(f"gap_m = {gap_m!r} must be a finite distance ≥ 0 m")
        if not (math.isfinite(heading_error_rad) and abs(heading_error_rad) < math.pi / 2):
            raise ValueError(f"heading_error_rad = {heading_error_rad!r} must be finite, within ±π/2")
        if flipper_rad is None:
            flipper_rad = r.controller.folded_start
        pair = (flipper_rad, flipper_rad) if isinstance(flipper_rad, (int, float)) else tuple(flipper_rad)
        if len(pair) != 2 or not all(math.isfinite(a) for a in pair):
            raise ValueError(f"flipper_rad = {flipper_rad!r} must be one finite angle or (front, rear)")
        lo, hi = r.flippers.angle_min, r.flippers.angle_max
        theta_f, theta_r = _clamp(float(pair[0]), lo, hi), _clamp(float(pair[1]), lo, hi)
        if seed is not None:
            self.seed = seed
        self._rng = np.random.default_rng(self.seed)

        ext = outline_extent(r, theta_f, theta_r)
        if placement == "ascend":
            origin = (-gap_m - ext.front, DROP_CLEARANCE_M - ext.bottom)
        else:
            edge_x, edge_z = stair_edges(self.stairs)[-1]
            origin = (edge_x + gap_m - ext.rear, edge_z + DROP_CLEARANCE_M - ext.bottom)
        world = World(r, self.stairs, origin, 0.0, (theta_f, theta_r))
        lay = world.layout
        if origin[0] + ext.rear < lay.x_min or origin[0] + ext.front > lay.x_max:
            raise ValueError(f"gap_m = {gap_m} puts the robot off the end of the floor")
        for _ in range(round(SETTLE_TIME_S / self.dt)):
            world.update_servos()
            world.advance(self.physics_steps, self.physics_dt)
        self._world = world

        noise = SensorNoise.from_profile(r, self.noise)
        self._imu = _PerSampleImu(noise, self._rng)
        self._enc = Encoders(r, noise, self._rng)
        self._skid = float(self._rng.normal()) * noise.yaw_slip
        self._drift_density = noise.heading_drift
        self._normals: list[list[float]] = []
        self._normal_i = 0

        self._half_free = max(0.0, (self.stairs.width - r.geometry.width) / 2.0)
        self._yaw = YawState(heading_error_rad, 0.0, 0.0, False, 0.0)
        self._v_left = self._v_right = self._belt = self._cmd_speed = 0.0
        self._target = (theta_f, theta_r)
        self.t = 0.0
        self._seq = 0
        self._travel = self._belt_travel = 0.0
        self._ratio_window = max(1, round(SLIP_RATIO_WINDOW_S / self.dt))
        self._ratio_hist: deque[tuple[float, float]] = deque()
        self._ratio_belt = self._ratio_prog = 0.0
        self._judge = FailureJudge(r, self.dt, self._half_free)
        self._faults = Faults(self.dt)

        self._state: BodyState = world.body_state()
        self._v_lat = 0.0
        v = self._state.main_cog_velocity
        self._shock = ShockMeter(round(SHOCK_WINDOW_S / self.dt), self.dt, G_MPS2, (v[0], 0.0, v[1]))
        self._fall = FreeFallMeter(self._state.cog[1])
        self._truth: Truth | None = None
        self._truth_wanted = False
        frame = self._sense((0.0, 0.0, 0.0))
        self._faults.deliver(frame)
        return frame

    # ------------------------------------------------------------ stepping

    def step(self, cmd: ActuatorCommand) -> SensorFrame | None:
        """Apply ``cmd`` (clamped to the profile's limits) for one IMU period; return the
        sensor frame that arrives now (None during a dropout or while a latency fills)."""
        w = self._require_world()
        r, dt = self.robot, self.dt
        self._apply_command(cmd)
        step_ramp = TRACK_ACCEL_LIMIT_MPS2 * dt
        self._v_left = ramp(self._v_left, self._cmd_left, step_ramp)
        self._v_right = ramp(self._v_right, self._cmd_right, step_ramp)
        # Only the component along the fall line climbs (the yaw model carries the rest).
        self._belt = belt = 0.5 * (self._v_left + self._v_right) * math.cos(self._yaw.heading)
        w.conveyor.speed = belt
        w.target_f, w.target_r = self._target
        prev = self._state
        w.update_servos((prev.theta_f, prev.theta_r))
        w.conveyor.touches = 0
        w.advance(self.physics_steps, self.physics_dt, record_contacts=self._truth_wanted)
        self.t += dt
        self._seq += 1
        self._truth = None

        state = self._state = w.body_state()
        cog = state.cog
        normals = self._next_normals()
        old_lateral = self._yaw.lateral
        self._yaw = y = yaw_step(
            self._yaw,
            v_left=self._v_left,
            v_right=self._v_right,
            v_sagittal=state.along,
            drifting=abs(self._cmd_speed) > DRIVEN_SPEED_MPS and region_of(w.layout, cog[0]) == "flight",
            dt=dt,
            tread=r.geometry.tread,
            skid=self._skid,
            drift_density=self._drift_density,
            drift_normal=normals[YAW_NORMAL],
            half_free_width=self._half_free,
        )
        v_lat = (y.lateral - old_lateral) / dt
        self._enc.integrate(self._v_left, self._v_right, dt)

        belt_step, prog_step = belt * dt, state.along * dt
        self._belt_travel += belt_step
        self._travel += prog_step
        self._push_ratio(belt_step, prog_step)
        vc = state.main_cog_velocity
        accel_g = self._shock.update((vc[0], v_lat, vc[1]))
        fall = self._fall.update(w.conveyor.touches > 0, cog[1])
        self._judge.update(
            JudgeInput(self.t, self._cmd_speed, belt_step, prog_step, state.pitch, y.heading, y.lateral, fall, accel_g)
        )

        vo, vo_prev = state.origin_velocity, prev.origin_velocity
        accel_world = ((vo[0] - vo_prev[0]) / dt, (v_lat - self._v_lat) / dt, (vo[1] - vo_prev[1]) / dt)
        self._v_lat = v_lat
        frame = None if self._faults.dropped(self.t) else self._faults.corrupt(self._sense(accel_world, normals))
        return self._faults.deliver(frame)

    def _apply_command(self, cmd: ActuatorCommand) -> None:
        r = self.robot
        vmax = r.tracks.max_speed
        vl = cmd.track_left_mps if math.isfinite(cmd.track_left_mps) else 0.0
        vr = cmd.track_right_mps if math.isfinite(cmd.track_right_mps) else 0.0
        self._cmd_left, self._cmd_right = _clamp(vl, -vmax, vmax), _clamp(vr, -vmax, vmax)
        self._cmd_speed = 0.5 * (self._cmd_left + self._cmd_right)
        lo, hi = r.flippers.angle_min, r.flippers.angle_max
        tf = cmd.flipper_front_rad if math.isfinite(cmd.flipper_front_rad) else self._target[0]
        tr = cmd.flipper_rear_rad if math.isfinite(cmd.flipper_rear_rad) else self._target[1]
        self._target = (_clamp(tf, lo, hi), _clamp(tr, lo, hi))

    def _next_normals(self) -> list[float]:
        if self._normal_i >= len(self._normals):
            self._normals = self._rng.standard_normal((NORMAL_BLOCK_STEPS, NORMALS_PER_STEP)).tolist()
            self._normal_i = 0
        row = self._normals[self._normal_i]
        self._normal_i += 1
        return row

    def _push_ratio(self, belt_step: float, prog_step: float) -> None:
        self._ratio_hist.append((belt_step, prog_step))
        self._ratio_belt += belt_step
        self._ratio_prog += prog_step
        if len(self._ratio_hist) > self._ratio_window:
            b, p = self._ratio_hist.popleft()
            self._ratio_belt -= b
            self._ratio_prog -= p

    def _sense(self, accel_world: tuple[float, float, float], normals: list[float] | None = None) -> SensorFrame:
        """The sensor frame sampled now, from the body's world acceleration at the IMU (m/s²)."""
        if normals is None:
            normals = self._next_normals()
        y, s = self._yaw, self._state
        ax, ay, az = accel_world
        force = world_to_body((ax, ay, az + G_MPS2), y.heading, s.pitch)  # specific force
        rate = body_rates(y.heading, s.pitch_rate, y.yaw_rate)
        accel, gyro = self._imu.measure(force, rate, normals)
        left, right, ff, fr = self._enc.sample(self.t, s.theta_f, s.theta_r)
        return SensorFrame(
            seq=self._seq,
            stamp_s=self.t,
            accel_mps2=accel,
            gyro_radps=gyro,
            track_left_m=left,
            track_right_m=right,
            flipper_front_rad=ff,
            flipper_rear_rad=fr,
        )

    # ------------------------------------------------------------ truth and failures

    def truth(self) -> Truth:
        """Ground truth now (computed once per sensor period, on demand)."""
        if self._truth is None:
            w = self._require_world()
            self._truth_wanted = True  # from now on collect contacts during the physics step
            y, s = self._yaw, self._state
            cog = s.cog
            pitch, roll = elevation_angles(s.pitch, y.heading)
            ratio = 0.0
            if abs(self._ratio_belt) > 1e-6:
                ratio = 1.0 - self._ratio_prog / self._ratio_belt
            self._truth = Truth(
                t_s=self.t,
                x_m=s.origin[0],
                z_m=s.origin[1],
                pitch_rad=pitch,
                roll_rad=roll,
                heading_rad=y.heading,
                lateral_m=y.lateral,
                wall_contact=y.wall_contact,
                cog_x_m=cog[0],
                cog_z_m=cog[1],
                flipper_front_rad=s.theta_f,
                flipper_rear_rad=s.theta_r,
                belt_speed_mps=self._belt,
                contacts=w.conveyor.recorded_points() if w.conveyor.record is not None else w.contacts(),
                travel_m=self._travel,
                belt_travel_m=self._belt_travel,
                slip_ratio=ratio,
                free_fall_m=self._fall.peak,
                accel_filtered_g=self._shock.value,
                accel_peak_g=self._shock.peak,
                steps_passed=steps_passed(w.layout, cog[0]),
                region=region_of(w.layout, cog[0]),
            )
        return self._truth

    def failures(self) -> list[Failure]:
        """Every failure event detected since reset, oldest first."""
        self._require_world()
        return list(self._judge.events)

    # ------------------------------------------------------------ fault injection

    def inject_imu_dropout(self, t_start: float, duration: float) -> None:
        """No sensor frame for samples in [t_start, t_start + duration) s: ``step`` returns None."""
        self._require_world()
        self._faults.add_dropout(t_start, duration)

    def inject_latency(self, seconds: float) -> None:
        """Deliver every frame ``seconds`` after it was sampled (rounded to whole periods)."""
        self._require_world()
        self._faults.set_latency(seconds)

    def inject_imu_nonfinite(self, t: float) -> None:
        """The first frame sampled at or after t (s) carries NaN accelerometer and gyro values."""
        self._require_world()
        self._faults.add_nonfinite(t)

    # ------------------------------------------------------------ internals

    @property
    def world(self) -> World:
        """The pymunk world (for drawing and tests); rebuilt by every reset."""
        return self._require_world()

    def _require_world(self) -> World:
        if self._world is None:
            raise RuntimeError("Simulator.reset() must be called before stepping or reading it")
        return self._world
