"""Pymunk model of the robot on the stairs (sagittal plane; pymunk y is our z).

Three bodies: the main body (with its main tracks) and the front and rear
flipper pairs, with Table 1's masses and centroids. Moments of inertia are
those of uniform rectangles the size of each part's outline (main: length
l_m + 2 r_m, height 2 r_m; flipper: length l + r_m + r_tip, height 2 r_tip),
about the part's centroid — Table 1 gives none, and the result is only
sensitive to them during fast rotations (tipping over an edge).

Body angles: main = pitch θp (nose-up positive = counter-clockwise);
front flipper = θp + θf (its x axis points to the tip); rear flipper =
θp + π − θr (its x axis points backward to its tip, so its own y axis points
*down* at θr = 0 and the Table 1 centroid (x_r, y_r) sits at (x_r, −y_r)).

Flipper joints: a PivotJoint at each main axle and a SimpleMotor whose rate is
a P law on the joint angle, clamped to ``max_rate`` and applied with at most
``max_torque``: a bounded-torque, rate-limited position servo. The rate is
updated once per sensor period (``update_servos``), not per physics step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import pymunk

from robot_agent.drivers.sim.belts import (
    _cp,
    Conveyor,
    belt_shape_setup,
    flipper_shape,
    main_track_shape,
)
from robot_agent.drivers.sim.stairs_body import StairLayout, add_stairs
from shared.profiles import RobotProfile, StairProfile
from shared.robot_geometry import pulley_centres
from shared.units import G_MPS2

SOLVER_ITERATIONS = 15  # a 22.8 kg body on 2 kg flippers needs a few more than pymunk's 10
COLLISION_SLOP_M = 0.0005  # pymunk's default 0.1 is meant for pixels, not metres
DROP_CLEARANCE_M = 0.003  # start this far above the floor: touching thin shapes must not overlap


class BodyState(NamedTuple):
    """The robot's state in the fall-line plane (world frame, SI), read once per sensor period."""

    pitch: float  # θp, rad, + = nose up
    pitch_rate: float  # rad/s
    origin: tuple[float, float]  # body origin (midway between the main axles; the IMU), m
    origin_velocity: tuple[float, float]  # m/s
    along: float  # origin velocity along the body x axis, m/s
    main_cog_velocity: tuple[float, float]  # of the main body's centre of gravity, m/s
    theta_f: float  # joint angles, rad
    theta_r: float
    cog: tuple[float, float]  # the whole robot's centre of gravity, m


class RawHandles(NamedTuple):
    """Chipmunk pointers of one world (pymunk's cffi internals; see :attr:`World.raw`)."""

    space: pymunk.Space
    space_ptr: object
    main: object
    front: object
    rear: object
    front_motor: object
    rear_motor: object


class Extent(NamedTuple):
    """Outline extremes of the robot in its body frame at given flipper angles (m)."""

    front: float
    rear: float
    bottom: float


def outline_extent(robot: RobotProfile, theta_f: float, theta_r: float) -> Extent:
    g = robot.geometry
    fx, rx = g.l_m / 2.0, -g.l_m / 2.0
    _, _, tf, tr = pulley_centres(robot, theta_f, theta_r)
    return Extent(
        front=max(fx + g.r_m, tf[0] + g.r_f),
        rear=min(rx - g.r_m, tr[0] - g.r_r),
        bottom=min(-g.r_m, tf[1] - g.r_f, tr[1] - g.r_r),
    )


def _box_moment(mass: float, length: float, height: float) -> float:
    return mass * (length * length + height * height) / 12.0


class World:
    """The pymunk space with the stairs and one robot, built at a pose (x, z of the body
    origin, pitch, all SI) with the flippers at (θf, θr)."""

    def __init__(
        self,
        robot: RobotProfile,
        stairs: StairProfile,
        origin: tuple[float, float],
        pitch: float,
        flippers: tuple[float, float],
        *,
        fast_callbacks: bool = True,
    ) -> None:
        g, m, c = robot.geometry, robot.masses, robot.centroids
        self.robot = robot
        space = pymunk.Space()
        space.gravity = (0.0, -G_MPS2)
        space.iterations = SOLVER_ITERATIONS
        space.collision_slop = COLLISION_SLOP_M
        self.space = space
        self.layout: StairLayout = add_stairs(space, stairs)
        self.conveyor = Conveyor(space, fast=fast_callbacks)
        belt_mu = robot.sim.belt_friction

        main = pymunk.Body(m.m_m, _box_moment(m.m_m, g.l_m + 2 * g.r_m, 2 * g.r_m))
        main.center_of_gravity = (c.x_m, c.y_m)  # before position (ecosystem notes)
        main.position = origin
        main.angle = pitch
        space.add(main)
        main_shape = main_track_shape(main, g.l_m, g.r_m)
        belt_shape_setup(main_shape, belt_mu)
        space.add(main_shape)

        theta_f, theta_r = flippers
        front = self._flipper_body(m.m_f, g.l_f, g.r_m, g.r_f, (c.x_f, c.y_f))
        rear = self._flipper_body(m.m_r, g.l_r, g.r_m, g.r_r, (c.x_r, -c.y_r))
        front.position = main.local_to_world((g.l_m / 2.0, 0.0))
        front.angle = pitch + theta_f
        rear.position = main.local_to_world((-g.l_m / 2.0, 0.0))
        rear.angle = pitch + math.pi - theta_r
        for body, length, r_tip in ((front, g.l_f, g.r_f), (rear, g.l_r, g.r_r)):
            space.add(body)
            shape = flipper_shape(body, length, g.r_m, r_tip)
            belt_shape_setup(shape, belt_mu)
            space.add(shape)

        fl = robot.flippers
        self.front_motor = pymunk.SimpleMotor(main, front, 0.0)
        self.rear_motor = pymunk.SimpleMotor(main, rear, 0.0)
        for motor in (self.front_motor, self.rear_motor):
            motor.max_force = fl.max_torque
        space.add(
            pymunk.PivotJoint(main, front, (g.l_m / 2.0, 0.0), (0.0, 0.0)),
            pymunk.PivotJoint(main, rear, (-g.l_m / 2.0, 0.0), (0.0, 0.0)),
            self.front_motor,
            self.rear_motor,
        )
        self.main, self.front, self.rear = main, front, rear
        self._cog_local = (c.x_m, c.y_m)
        total = m.m_f + m.m_m + m.m_r
        # Mass-weighted part centroids for the whole-robot CoG (body frame; flipper frames
        # as the bodies above: the rear one's y axis points down at θr = 0).
        self._w_main = (m.m_m * c.x_m / total, m.m_m * c.y_m / total)
        self._w_f = (m.m_f / total, g.l_m / 2.0, c.x_f, c.y_f)
        self._w_r = (m.m_r / total, -g.l_m / 2.0, c.x_r, -c.y_r)
        self.target_f, self.target_r = theta_f, theta_r
        self._checked = False  # pymunk's own Space.step has run once (its body checks)
        self._gain = robot.sim.flipper_servo_gain
        self._max_rate = fl.max_rate
        # Whole-robot CoG constants (body frame) as one tuple, for the simulator's read-out.
        self.cog_terms = (*self._w_main, *self._w_f, *self._w_r)

    @staticmethod
    def _flipper_body(
        mass: float, length: float, r_pivot: float, r_tip: float, centroid: tuple[float, float]
    ) -> pymunk.Body:
        body = pymunk.Body(mass, _box_moment(mass, length + r_pivot + r_tip, 2 * r_tip))
        body.center_of_gravity = centroid
        return body

    # ------------------------------------------------------------ actuators

    def flipper_angles(self) -> tuple[float, float]:
        """Joint angles (θf, θr) in rad, 0 = straight out, + = up."""
        a = self.main.angle
        return self.front.angle - a, math.pi - (self.rear.angle - a)

    def update_servos(self, angles: tuple[float, float] | None = None) -> None:
        """P law on each joint angle (measured now, or as given), clamped to the rate limit;
        the motor bounds the torque."""
        theta_f, theta_r = self.flipper_angles() if angles is None else angles
        lim = self._max_rate
        rate_f = min(lim, max(-lim, self._gain * (self.target_f - theta_f)))
        rate_r = min(lim, max(-lim, self._gain * (self.target_r - theta_r)))
        # SimpleMotor drives (b.w − a.w) to −rate. Front joint = b − a; rear joint = π − (b − a).
        if _cp is not None:  # pymunk's property setter costs ~1 µs through its __setattr__ mixin
            _cp.cpSimpleMotorSetRate(self.front_motor._constraint, -rate_f)
            _cp.cpSimpleMotorSetRate(self.rear_motor._constraint, rate_r)
        else:  # pragma: no cover
            self.front_motor.rate = -rate_f
            self.rear_motor.rate = rate_r

    def advance(self, steps: int, dt: float, *, record_contacts: bool = False) -> None:
        """``steps`` physics steps of ``dt`` s. record_contacts: collect the contact points of
        the last step into ``conveyor.record`` (cheaper than :meth:`contacts` afterwards)."""
        conveyor = self.conveyor
        conveyor.record = None
        space = self.space
        if _cp is None or not self._checked:  # first step: pymunk's own checks run once
            for i in range(steps):
                if record_contacts and i == steps - 1:
                    conveyor.record = []
                space.step(dt)
            self._checked = True
            return
        # pymunk's Space.step adds only bookkeeping for objects added or removed during a
        # step (there are none here) around cpSpaceStep; calling it directly saves ~2 µs a step.
        raw, step = space._space, _cp.cpSpaceStep
        space._locked = True
        try:
            for i in range(steps - 1):
                step(raw, dt)
            if record_contacts:
                conveyor.record = []
            step(raw, dt)
        finally:
            space._locked = False

    @property
    def raw(self) -> RawHandles | None:
        """Chipmunk handles for the simulator's per-period path (None without pymunk's cffi
        internals: then use :meth:`update_servos`, :meth:`advance` and :meth:`body_state`)."""
        if _cp is None or not self._checked:
            return None
        return RawHandles(self.space, self.space._space, self.main._body, self.front._body, self.rear._body,
                          self.front_motor._constraint, self.rear_motor._constraint)

    def replay(self, inputs: list[tuple[float, float, float]], steps: int, dt: float) -> None:
        """The bare physics: per period, the belt speed (m/s) and the flipper servos' joint rates
        (rad/s, front, rear) as :attr:`Simulator.physics_inputs` recorded them, then ``steps``
        pymunk steps of ``dt`` s; nothing else. Replayed on a world reset like the recorded
        one, it retraces the simulator's physics bit for bit (the floor of ``bench sim``)."""
        conveyor = self.conveyor
        if _cp is None or not self._checked:  # pragma: no cover
            for belt, rate_f, rate_r in inputs:
                conveyor.speed = belt
                self.front_motor.rate, self.rear_motor.rate = -rate_f, rate_r
                for _ in range(steps):
                    self.space.step(dt)
            return
        space_step, space = _cp.cpSpaceStep, self.space._space
        set_rate, front, rear = _cp.cpSimpleMotorSetRate, self.front_motor._constraint, self.rear_motor._constraint
        for belt, rate_f, rate_r in inputs:
            conveyor.speed = belt
            set_rate(front, -rate_f)
            set_rate(rear, rate_r)
            for _ in range(steps):
                space_step(space, dt)

    # ------------------------------------------------------------ state

    def body_state(self) -> BodyState:
        main = self.main
        if _cp is not None:  # the same reads without a Vec2d per call
            raw = main._body
            pitch = _cp.cpBodyGetAngle(raw)
            omega = _cp.cpBodyGetAngularVelocity(raw)
            v = _cp.cpBodyGetVelocity(raw)
            o = _cp.cpBodyGetPosition(raw)
            theta_f = _cp.cpBodyGetAngle(self.front._body) - pitch
            theta_r = math.pi - (_cp.cpBodyGetAngle(self.rear._body) - pitch)
        else:  # pragma: no cover
            pitch = main.angle
            omega = main.angular_velocity
            v = main.velocity  # pymunk: the velocity of the body's centre of gravity
            o = main.position  # pymunk: the body's origin
            theta_f = self.front.angle - pitch
            theta_r = math.pi - (self.rear.angle - pitch)
        c, s = math.cos(pitch), math.sin(pitch)
        cx, cz = self._cog_local
        rx, rz = -(c * cx - s * cz), -(s * cx + c * cz)  # origin − CoG, world frame
        vox, voz = v.x - omega * rz, v.y + omega * rx
        # Whole-robot CoG in the body frame, then in the world.
        bx, bz = self._w_main
        w, px, lx, lz = self._w_f
        ca, sa = math.cos(theta_f), math.sin(theta_f)
        bx += w * (px + ca * lx - sa * lz)
        bz += w * (ca * lz + sa * lx)
        w, px, lx, lz = self._w_r
        ca, sa = -math.cos(theta_r), math.sin(theta_r)  # the rear frame is turned by π − θr
        bx += w * (px + ca * lx - sa * lz)
        bz += w * (ca * lz + sa * lx)
        cog = (o.x + c * bx - s * bz, o.y + s * bx + c * bz)
        return BodyState(
            pitch, omega, (o.x, o.y), (vox, voz), vox * c + voz * s, (v.x, v.y), theta_f, theta_r, cog
        )

    def cog_world(self) -> tuple[float, float]:
        """The whole robot's centre of gravity from pymunk's bodies, world frame (m)."""
        mx = mz = mass = 0.0
        for b in (self.main, self.front, self.rear):
            p = b.local_to_world(b.center_of_gravity)
            mx += b.mass * p.x
            mz += b.mass * p.y
            mass += b.mass
        return mx / mass, mz / mass

    def contacts(self) -> list[tuple[float, float]]:
        """World points where the robot touches the stairs (from the last physics step)."""
        pts: list[tuple[float, float]] = []

        def collect(arbiter: pymunk.Arbiter) -> None:
            if _cp is not None:
                cs = _cp.cpArbiterGetContactPointSet(arbiter._arbiter)
                for i in range(cs.count):
                    p = cs.points[i].pointB
                    pts.append((p.x, p.y))
            else:  # pragma: no cover
                for cp in arbiter.contact_point_set.points:
                    pts.append((cp.point_b.x, cp.point_b.y))

        for b in (self.main, self.front, self.rear):
            b.each_arbiter(collect)
        return pts
