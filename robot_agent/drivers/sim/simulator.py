"""Lockstep simulator API: no zenoh, no wall clock (architecture.md, "The mock robot").

    sim = Simulator(robot, stairs, seed=0, noise="default")
    frame = sim.reset(0, placement="ascend")
    while ...:
        frame = sim.step(command)        # one IMU period; None if no frame arrived
        truth, failures = sim.truth(), sim.failures()

One physics world per reset (rebuilt, so a seed reproduces a run bit for bit),
several physics steps per sensor period, all randomness from one
``numpy.random.Generator`` seeded at reset. Commands are clamped to the
profile's limits here; anything more is the agent node's business. Truth and
failure bookkeeping run once per sensor period, never per physics step.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Literal

import numpy as np

from robot_agent.drivers.sim.belts import TRACK_ACCEL_LIMIT_MPS2, _cp
from robot_agent.drivers.sim.failures import DRIVEN_SPEED_MPS, Failure, FailureJudge
from robot_agent.drivers.sim.faults import Faults
from robot_agent.drivers.sim.sensors import Encoders, Imu, SensorNoise, elevation_angles, noise_scale
from robot_agent.drivers.sim.stairs_body import stair_edges
from robot_agent.drivers.sim.truth import SHOCK_WINDOW_S, EdgeCounter, FreeFallMeter, ShockMeter, Truth, region_of
from robot_agent.drivers.sim.world import DROP_CLEARANCE_M, World, outline_extent
from robot_agent.drivers.sim.yaw import Yaw
from shared.messages import ActuatorCommand, SensorFrame
from shared.profiles import RobotProfile, StairProfile
from shared.units import G_MPS2

Placement = Literal["ascend", "descend"]
SETTLE_TIME_S = 0.5  # before t = 0: drop the DROP_CLEARANCE_M and come to rest
SLIP_RATIO_WINDOW_S = 0.5  # Truth.slip_ratio is judged over this much recent travel
NORMALS_PER_STEP = 13  # IMU: white ×6, bias walk ×6; yaw drift ×1
YAW_NORMAL = 12
NORMAL_BLOCK_STEPS = 512  # draw the per-step normals in blocks: one generator call per block


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class _Split:
    """A sensor period in two or more parts (Simulator.command_now): what ran so far."""

    def __init__(self, command: ActuatorCommand) -> None:
        self.command = command  # the command for the rest of the period
        self.steps_done = 0  # physics steps already run
        self.belt_m = self.left_m = self.right_m = 0.0  # belt travel of those steps (m)


def _frame(seq: int, t: float, ax: float, ay: float, az: float, ch: float, sh: float, cp: float, sp: float,
           omega: float, yaw_rate: float, row: list[float], encoders: tuple[float, float, float, float]) -> SensorFrame:
    """The sensor frame at time t (s) from the world acceleration at the IMU (m/s²), cos/sin of
    the heading ϕ and of the pitch θp, the pitch rate and yaw rate (rad/s), one noise row
    (Imu.noise_rows) and the encoder reading."""
    # specific force in the body frame: Rᵀ (a − g) for R = Ry(−θp) · Rz(ϕ) (sensors.world_to_body)
    v2 = az + G_MPS2
    x1 = cp * ax + sp * v2
    z1 = -sp * ax + cp * v2
    left, right, ff, fr = encoders
    return SensorFrame(
        seq=seq,
        stamp_s=t,
        accel_mps2=(ch * x1 + sh * ay + row[0] + row[6], -sh * x1 + ch * ay + row[1] + row[7], z1 + row[2] + row[8]),
        # body rates of R for dθp/dt and dϕ/dt (sensors.body_rates), plus bias and white noise
        gyro_radps=(-omega * sh + row[3] + row[9], -omega * ch + row[4] + row[10], yaw_rate + row[5] + row[11]),
        track_left_m=left,
        track_right_m=right,
        flipper_front_rad=ff,
        flipper_rear_rad=fr,
    )


class Simulator:
    """Kenaf-like robot on a known flight of stairs, stepped one IMU period (``dt``) at a time."""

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
        self._vmax = robot.tracks.max_speed
        self._flipper_lo, self._flipper_hi = robot.flippers.angle_min, robot.flippers.angle_max
        self._step_ramp = TRACK_ACCEL_LIMIT_MPS2 * self.dt  # belt speed change per period at most
        self._servo_gain, self._servo_max_rate = robot.sim.flipper_servo_gain, robot.flippers.max_rate
        # What the physics was given in the last period: belt speed (m/s) and the flipper
        # servos' joint rates (rad/s, front, rear); replaying these alone reproduces the
        # physics bit for bit (the bare-physics floor of ``stairpilot bench sim``).
        self.physics_inputs: tuple[float, float, float] = (0.0, 0.0, 0.0)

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
        self._imu = Imu(noise, self._rng)
        self._enc = Encoders(r, noise, self._rng)
        skid = float(self._rng.normal()) * noise.yaw_slip
        self._rows: list[list[float]] = []  # per-sample noise terms (Imu.noise_rows) + the yaw draw
        self._row_i = 0
        self._block: np.ndarray | None = None  # the draws behind _rows (a dropout recomputes from them)

        self._half_free = max(0.0, (self.stairs.width - r.geometry.width) / 2.0)
        self._yaw = Yaw(heading_error_rad, self.dt, r.geometry.tread, skid, noise.heading_drift, self._half_free)
        self._cos_heading = math.cos(heading_error_rad)
        self._v_left = self._v_right = self._belt = self._cmd_speed = 0.0
        self._v_base = (0.0, 0.0)  # belt speeds at the start of the period (the ramp's base)
        self._rates = (0.0, 0.0)  # flipper servo joint rates of this period (rad/s)
        self._split: _Split | None = None  # a period a command_now divided
        self._last_command = ActuatorCommand(seq=0, stamp_s=0.0, track_left_mps=0.0, track_right_mps=0.0,
                                             flipper_front_rad=theta_f, flipper_rear_rad=theta_r)
        self._target_f, self._target_r = theta_f, theta_r
        self.t = 0.0
        self._seq = 0
        self._travel = self._belt_travel = 0.0
        self._ratio_window = max(1, round(SLIP_RATIO_WINDOW_S / self.dt))
        self._ratio_hist: deque[tuple[float, float]] = deque()
        self._ratio_belt = self._ratio_prog = 0.0
        self._judge = FailureJudge(r, self.dt, self._half_free)
        self._faults = Faults(self.dt)
        self._edges = EdgeCounter(world.layout)
        self._last_edge_x = world.layout.edges[-1][0]
        self._raw = world.raw
        self._conveyor = world.conveyor
        self._cog_local = (r.centroids.x_m, r.centroids.y_m)

        st = world.body_state()
        self._pitch, self._omega = st.pitch, st.pitch_rate
        (self._ox, self._oz), (self._vox, self._voz) = st.origin, st.origin_velocity
        self._theta_f, self._theta_r = st.theta_f, st.theta_r
        self._cog_x, self._cog_z = st.cog
        self._v_lat = 0.0
        v = st.main_cog_velocity
        self._shock = ShockMeter(round(SHOCK_WINDOW_S / self.dt), self.dt, G_MPS2, (v[0], 0.0, v[1]))
        self._fall = FreeFallMeter(self._cog_z)
        self._truth: Truth | None = None
        self._truth_wanted = False
        frame = self._sense(0.0, 0.0, 0.0, self._next_row())
        self._faults.deliver(frame)
        return frame

    # ------------------------------------------------------------ stepping

    def step(self, cmd: ActuatorCommand) -> SensorFrame | None:
        """Apply ``cmd`` (clamped to the profile's limits) for one IMU period; return the
        sensor frame that arrives now (None during a dropout or while a latency fills).

        Everything below runs once per period from one read of pymunk's state (the
        physics steps in between are pymunk's alone), as plain float arithmetic in one
        function: its cost is what the simulator adds to the physics floor
        (``stairpilot bench sim``). The models it inlines — :meth:`World.body_state`; in
        :meth:`_take_command` the belt ramp and World's servo law — are the same
        expressions, in the same order, as their own functions (tests/test_sim_speed.py
        checks bit equality).
        """
        w = self._world
        if w is None:
            raise RuntimeError("Simulator.reset() must be called before stepping or reading it")
        dt = self.dt
        split = self._split
        if split is None:  # the usual period: this command from its start
            self._v_base = (self._v_left, self._v_right)
            self._take_command(cmd)
            done = 0
        elif split.steps_done == 0:  # a command came before the first physics step: as usual
            self._split = split = None
            self._take_command(cmd)
            done = 0
        else:  # a command arrived during the period (command_now): the rest of it under the newest
            if cmd is not split.command:
                self._take_command(cmd)
            done = split.steps_done
        cmd_speed, v_left, v_right, belt = self._cmd_speed, self._v_left, self._v_right, self._belt
        rate_f, rate_r = self._rates
        conveyor = self._conveyor
        if split is None:
            conveyor.touches = 0
        conveyor.record = None
        raw = self._raw
        if raw is not None:
            _cp.cpSimpleMotorSetRate(raw.front_motor, -rate_f)
            _cp.cpSimpleMotorSetRate(raw.rear_motor, rate_r)
            # pymunk's Space.step adds only its lock around cpSpaceStep (deferring shapes added or
            # removed during a step: the callbacks add and remove nothing).
            space_step, space, pdt = _cp.cpSpaceStep, raw.space_ptr, self.physics_dt
            for _ in range(self.physics_steps - 1 - done):
                space_step(space, pdt)
            if self._truth_wanted:
                conveyor.record = []
            space_step(space, pdt)
            # The state, read once (World.body_state, without its Vec2d and NamedTuple).
            main = raw.main
            pitch = _cp.cpBodyGetAngle(main)
            omega = _cp.cpBodyGetAngularVelocity(main)
            vel = _cp.cpBodyGetVelocity(main)  # of the main body's centre of gravity
            pos = _cp.cpBodyGetPosition(main)  # of its origin
            theta_f = _cp.cpBodyGetAngle(raw.front) - pitch
            theta_r = math.pi - (_cp.cpBodyGetAngle(raw.rear) - pitch)
            vx, vz, ox, oz = vel.x, vel.y, pos.x, pos.y
            c, s = math.cos(pitch), math.sin(pitch)
            cx, cz = self._cog_local
            rx, rz = -(c * cx - s * cz), -(s * cx + c * cz)  # origin − CoG, world frame
            vox, voz = vx - omega * rz, vz + omega * rx
            bx, bz, wf, pfx, lfx, lfz, wr, prx, lrx, lrz = w.cog_terms  # whole-robot CoG, body frame
            ca, sa = math.cos(theta_f), math.sin(theta_f)
            bx += wf * (pfx + ca * lfx - sa * lfz)
            bz += wf * (ca * lfz + sa * lfx)
            ca, sa = -math.cos(theta_r), math.sin(theta_r)  # the rear frame is turned by π − θr
            bx += wr * (prx + ca * lrx - sa * lrz)
            bz += wr * (ca * lrz + sa * lrx)
            cog_x, cog_z = ox + c * bx - s * bz, oz + s * bx + c * bz
            along = vox * c + voz * s
        else:  # pragma: no cover - pymunk without its cffi internals: the same through its API
            w.update_servos((self._theta_f, self._theta_r))
            w.advance(self.physics_steps - done, self.physics_dt, record_contacts=self._truth_wanted)
            st = w.body_state()
            pitch, omega, (ox, oz), (vox, voz), along = st.pitch, st.pitch_rate, st.origin, st.origin_velocity, st.along
            (vx, vz), theta_f, theta_r, (cog_x, cog_z) = st.main_cog_velocity, st.theta_f, st.theta_r, st.cog
        t = self.t = self.t + dt
        self._seq += 1
        self._truth = None
        rows, i = self._rows, self._row_i
        if i < len(rows):
            row = rows[i]
            self._row_i = i + 1
        else:
            row = self._next_row()

        if split is not None:  # the period's belt travel and mean speeds, part by part
            self._split = None
            rest = (self.physics_steps - done) * self.physics_dt
            belt_step = split.belt_m + belt * rest
            left_step, right_step = split.left_m + v_left * rest, split.right_m + v_right * rest
            v_left, v_right = left_step / dt, right_step / dt
        yaw = self._yaw
        old_lateral = yaw.lateral
        drifting = (cmd_speed > DRIVEN_SPEED_MPS or cmd_speed < -DRIVEN_SPEED_MPS) and not (
            cog_x < 0.0 or cog_x > self._last_edge_x)  # driven, with the CoG over the flight
        yaw.step(v_left, v_right, along, drifting, row[YAW_NORMAL])
        lateral = yaw.lateral
        v_lat = (lateral - old_lateral) / dt
        enc = self._enc
        if split is None:
            enc.belt_left += v_left * dt  # Encoders.integrate
            enc.belt_right += v_right * dt
            belt_step = belt * dt
        else:
            enc.belt_left += left_step
            enc.belt_right += right_step
        prog_step = along * dt
        self._belt_travel += belt_step
        self._travel += prog_step
        hist = self._ratio_hist
        hist.append((belt_step, prog_step))
        self._ratio_belt += belt_step
        self._ratio_prog += prog_step
        if len(hist) > self._ratio_window:
            b, p = hist.popleft()
            self._ratio_belt -= b
            self._ratio_prog -= p
        accel_g = self._shock.update_xyz(vx, v_lat, vz)
        fall = self._fall.update(conveyor.touches > 0, cog_z)
        self._judge.judge(t, cmd_speed, belt_step, prog_step, pitch, yaw.heading, lateral, fall, accel_g)

        ax, ay, az = (vox - self._vox) / dt, (v_lat - self._v_lat) / dt, (voz - self._voz) / dt
        self._v_lat = v_lat
        self._pitch, self._omega, self._ox, self._oz, self._vox, self._voz = pitch, omega, ox, oz, vox, voz
        self._theta_f, self._theta_r, self._cog_x, self._cog_z = theta_f, theta_r, cog_x, cog_z
        heading = yaw.heading
        ch = self._cos_heading = math.cos(heading)
        faults = self._faults
        if faults.passthrough:
            return faults.pass_through(_frame(self._seq, t, ax, ay, az, ch, math.sin(heading), c, s, omega,
                                              yaw.yaw_rate, row, self._enc.sample(t, theta_f, theta_r)))
        if faults.dropped(t):
            self._skip_row()
            return faults.deliver(None)
        return faults.deliver(faults.corrupt(self._sense(ax, ay, az, row)))

    def _take_command(self, cmd: ActuatorCommand) -> None:
        """The command, clamped (a non-finite speed counts as 0, a non-finite target keeps the last),
        as this period's belt speeds (rate-limited from the last period's), belt speed along the
        fall line and flipper servo rates (World.update_servos' P law on the angles measured at
        the end of the last period)."""
        isfinite = math.isfinite
        vmax = self._vmax
        vl, vr = cmd.track_left_mps, cmd.track_right_mps
        if not isfinite(vl):
            vl = 0.0
        if not isfinite(vr):
            vr = 0.0
        vl = -vmax if vl < -vmax else vmax if vl > vmax else vl
        vr = -vmax if vr < -vmax else vmax if vr > vmax else vr
        self._cmd_speed = 0.5 * (vl + vr)
        lo, hi = self._flipper_lo, self._flipper_hi
        tf, tr = cmd.flipper_front_rad, cmd.flipper_rear_rad
        if not isfinite(tf):
            tf = self._target_f
        if not isfinite(tr):
            tr = self._target_r
        tf = lo if tf < lo else hi if tf > hi else tf
        tr = lo if tr < lo else hi if tr > hi else tr
        self._target_f, self._target_r = tf, tr
        # Belts: rate-limited toward the command (belts.ramp); only the fall-line part climbs.
        step_ramp = self._step_ramp
        v, u = self._v_base
        v_left = self._v_left = v + step_ramp if vl > v + step_ramp else v - step_ramp if vl < v - step_ramp else vl
        v_right = self._v_right = u + step_ramp if vr > u + step_ramp else u - step_ramp if vr < u - step_ramp else vr
        belt = self._belt = 0.5 * (v_left + v_right) * self._cos_heading
        w = self._world
        assert w is not None
        self._conveyor.speed = belt
        w.target_f, w.target_r = tf, tr
        lim, gain = self._servo_max_rate, self._servo_gain
        rates = self._rates = (min(lim, max(-lim, gain * (tf - self._theta_f))),
                               min(lim, max(-lim, gain * (tr - self._theta_r))))
        self.physics_inputs = (belt, *rates)
        self._last_command = cmd

    def command_now(self, cmd: ActuatorCommand, at_s: float) -> None:
        """A command that arrives ``at_s`` seconds into the period the next :meth:`step` completes
        (0 ≤ at_s < dt) takes effect at the first physics step after it, as a motor driver acts on
        a command when it comes, not at the next sensor sample: the physics steps before at_s run
        now under the command in force, the rest at the next ``step`` under ``cmd`` (or a newer
        command given to it). The belts start from the same speeds, limited by the same
        acceleration, as a command given at the period's start; the period's belt travel is added
        up part by part. ``command_now(cmd, 0.0)`` then ``step(cmd)`` is ``step(cmd)`` exactly."""
        self._require_world()
        if not (math.isfinite(at_s) and 0.0 <= at_s < self.dt):
            raise ValueError(f"at_s = {at_s!r} must be within the sensor period [0, {self.dt:g}) s")
        split = self._split
        if split is None:  # the period starts here, under the command in force
            self._v_base = (self._v_left, self._v_right)
            self._take_command(self._last_command)
            self._conveyor.touches = 0
            split = self._split = _Split(cmd)
        steps = min(self.physics_steps - 1, int(at_s / self.physics_dt + 1e-9)) - split.steps_done
        if steps > 0:
            rate_f, rate_r = self._rates
            w = self._world
            assert w is not None
            raw = self._raw
            if raw is not None:
                _cp.cpSimpleMotorSetRate(raw.front_motor, -rate_f)
                _cp.cpSimpleMotorSetRate(raw.rear_motor, rate_r)
                for _ in range(steps):
                    _cp.cpSpaceStep(raw.space_ptr, self.physics_dt)
            else:  # pragma: no cover
                w.update_servos((self._theta_f, self._theta_r))
                w.advance(steps, self.physics_dt)
            part = steps * self.physics_dt
            split.steps_done += steps
            split.belt_m += self._belt * part
            split.left_m += self._v_left * part
            split.right_m += self._v_right * part
        split.command = cmd
        self._take_command(cmd)

    def _next_row(self) -> list[float]:
        i = self._row_i
        if i >= len(self._rows):
            block = self._block = self._rng.standard_normal((NORMAL_BLOCK_STEPS, NORMALS_PER_STEP))
            self._block_bias0 = (list(self._imu.accel_bias), list(self._imu.gyro_bias))
            self._rows = np.column_stack((self._imu.noise_rows(block), block[:, YAW_NORMAL])).tolist()
            i = 0
        self._row_i = i + 1
        return self._rows[i]

    def _skip_row(self) -> None:
        """The sample of the row just taken was never measured (a dropout): its bias walk step
        did not happen, so the biases of the rows after it are recomputed without it."""
        i = self._row_i - 1
        block, rows, imu = self._block, self._rows, self._imu
        assert block is not None
        prev = rows[i - 1] if i > 0 else None
        imu.accel_bias = list(prev[0:3]) if prev else list(self._block_bias0[0])
        imu.gyro_bias = list(prev[3:6]) if prev else list(self._block_bias0[1])
        rows[i][0:6] = imu.accel_bias + imu.gyro_bias  # this row: no walk step
        if i + 1 < len(rows):  # the later rows walk on from there (noise_rows advances the biases)
            for j, r in enumerate(imu.noise_rows(block[i + 1:]).tolist(), start=i + 1):
                rows[j][0:6] = r[0:6]

    def _sense(self, ax: float, ay: float, az: float, row: list[float]) -> SensorFrame:
        """The sensor frame sampled now, from the body's world acceleration at the IMU (m/s²,
        x, y, z) and this sample's noise row; also keeps cos ϕ for the next period's belts."""
        y, pitch = self._yaw, self._pitch
        ch = self._cos_heading = math.cos(y.heading)
        return _frame(self._seq, self.t, ax, ay, az, ch, math.sin(y.heading), math.cos(pitch), math.sin(pitch),
                      self._omega, y.yaw_rate, row, self._enc.sample(self.t, self._theta_f, self._theta_r))

    # ------------------------------------------------------------ truth and failures

    def truth(self) -> Truth:
        """Ground truth now (computed once per sensor period, on demand)."""
        if self._truth is None:
            w = self._require_world()
            y = self._yaw
            pitch, roll = elevation_angles(self._pitch, y.heading)
            ratio = 0.0
            if abs(self._ratio_belt) > 1e-6:
                ratio = 1.0 - self._ratio_prog / self._ratio_belt
            recorded = w.conveyor.recorded_points()
            cog_x = self._cog_x
            self._truth = Truth(
                t_s=self.t,
                x_m=self._ox,
                z_m=self._oz,
                pitch_rad=pitch,
                roll_rad=roll,
                heading_rad=y.heading,
                lateral_m=y.lateral,
                wall_contact=y.wall_contact,
                cog_x_m=cog_x,
                cog_z_m=self._cog_z,
                flipper_front_rad=self._theta_f,
                flipper_rear_rad=self._theta_r,
                belt_speed_mps=self._belt,
                contacts=recorded if recorded is not None else w.contacts(),
                travel_m=self._travel,
                belt_travel_m=self._belt_travel,
                slip_ratio=ratio,
                free_fall_m=self._fall.peak,
                accel_filtered_g=self._shock.value,
                accel_peak_g=self._shock.peak,
                steps_passed=self._edges(cog_x),
                region=region_of(w.layout, cog_x),
            )
            self._truth_wanted = True  # from now on collect contacts during the physics step
        return self._truth

    def roll_and_heading(self) -> tuple[float, float]:
        """``(truth().roll_rad, truth().heading_rad)`` now, without building the rest."""
        self._require_world()
        heading = self._yaw.heading
        return elevation_angles(self._pitch, heading)[1], heading

    @property
    def failure_count(self) -> int:
        """``len(failures())``, without the copy."""
        return len(self._judge.events) if self._world is not None else 0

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
