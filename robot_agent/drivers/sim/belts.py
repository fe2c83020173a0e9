"""Track belts: closed loops around the pulleys, driven by the conveyor-belt technique.

Each loop is one convex shape on its body: the main track is a capsule (a
segment of radius r_m between the axles = the hull of the two r_m pulleys);
a flipper is the hull of its pivot pulley (r_m, coaxial with the main axle)
and its tip pulley (r_f or r_r), built as a rounded polygon (Minkowski sum of
a disc and the hull of the pivot point and a small circle at the tip).

The belt surface moves along the loop's tangent. For a convex loop the
tangent at a contact is the contact normal turned by 90°, so a ``pre_solve``
callback sets each arbiter's surface velocity from its normal: right on the
straight runs, on the pulley curves (climbing a nosing) and on top alike, at
the cost of one short Python call per touching shape pair per physics step.
All belts of the robot run at the same speed (the flipper belts are driven
with the main tracks), so the callback needs no per-shape lookup.
"""

from __future__ import annotations

import math
import struct

import pymunk

try:  # pymunk 7.4 internals, used only for speed (see Conveyor); the public API is the fallback
    from pymunk._chipmunk_cffi import ffi as _ffi
    from pymunk._chipmunk_cffi import lib as _cp
except ImportError:  # pragma: no cover - another pymunk build
    _ffi = _cp = None

from robot_agent.drivers.sim.stairs_body import STAIR_COLLISION_TYPE

# cpContactPointSet as bytes (one unpack instead of a cffi object per field): int count, padding,
# the normal, then CP_MAX_CONTACTS_PER_ARBITER = 2 points of (point a, point b, distance)
_POINT_SET = struct.Struct("<i4x2d" + "5d" * 2)
BELT_COLLISION_TYPE = 1
ROBOT_GROUP = 1  # shapes of one robot never collide with each other
TIP_ARC_SEGMENTS = 24  # facets on the flipper tip's small circle; < 0.3 mm off round for Kenaf
PIVOT_INSET_M = 0.002  # the flipper's pivot pulley sits just inside the main track's own pulley,
# so a contact there is taken by the main track alone (no doubled contact)
TRACK_ACCEL_LIMIT_MPS2 = 0.5  # belt acceleration limit: 5 cm/s reached in 0.1 s


def main_track_shape(body: pymunk.Body, l_m: float, r_m: float) -> pymunk.Segment:
    """Capsule from the rear axle (−l_m/2, 0) to the front axle (l_m/2, 0), radius r_m."""
    return pymunk.Segment(body, (-l_m / 2.0, 0.0), (l_m / 2.0, 0.0), r_m)


def flipper_shape(body: pymunk.Body, length: float, r_pivot: float, r_tip: float) -> pymunk.Poly:
    """Hull of the pivot pulley at the body origin and the tip pulley at (length, 0), in the
    flipper body's own frame (x along the flipper toward its tip). Needs r_tip ≥ r_pivot − inset."""
    rounding = r_pivot - PIVOT_INSET_M
    inner = max(r_tip - rounding, 1e-4)
    pts = [(0.0, 0.0)]
    for i in range(TIP_ARC_SEGMENTS):
        a = 2.0 * math.pi * i / TIP_ARC_SEGMENTS
        pts.append((length + inner * math.cos(a), inner * math.sin(a)))
    return pymunk.Poly(body, pts, radius=rounding)


def belt_shape_setup(shape: pymunk.Shape, friction: float) -> None:
    shape.friction = friction
    shape.elasticity = 0.0
    shape.collision_type = BELT_COLLISION_TYPE
    shape.filter = pymunk.ShapeFilter(group=ROBOT_GROUP)


class Conveyor:
    """Belt speed shared by every loop of the robot, applied per contact.

    ``speed`` (m/s, + = the robot is driven forward) is the belt's surface speed
    relative to its body. ``touches`` counts touching belt/stair pairs over the
    physics steps since it was last cleared (free-fall detection). While
    ``record`` is a list, the arbiters the callback sees are appended to it (the
    fast path) or their contact points (the public path); :meth:`recorded_points`
    turns either into world points.

    Speed: pymunk's own pre_solve trampoline wraps every call in Python objects
    (about half the cost of a physics step here). With ``fast`` the same callback is
    installed as a raw cffi callback on pymunk's collision handler; if pymunk's
    internals differ, the public ``on_collision`` callback stays in place.
    """

    def __init__(self, space: pymunk.Space, *, fast: bool = True) -> None:
        self.speed = 0.0
        self.touches = 0
        self.record: list | None = None
        space.on_collision(BELT_COLLISION_TYPE, STAIR_COLLISION_TYPE, pre_solve=self._pre_solve)
        self._raw_callback = self._install_raw(space) if fast else None

    @property
    def fast(self) -> bool:
        return self._raw_callback is not None

    def recorded_points(self) -> list[tuple[float, float]] | None:
        """World points (x, z) where the belts touched the stairs in the recorded physics step,
        in the order the callback saw them; None if none was recorded.

        On the fast path the arbiters are read now, after the step: a point on the stairs'
        side is the static body's position plus the contact's offset, which the solver
        never changes, so it equals the point read inside the callback bit for bit. (Only
        which side is "a" differs: inside the callback chipmunk orders the pair as the
        handler's types, belt first; afterwards as it stores it.)
        """
        rec = self.record
        if rec is None or not self.fast:
            return rec
        get_points, buffer, address = _cp.cpArbiterGetContactPointSet, _ffi.buffer, _ffi.addressof
        unpack, static = _POINT_SET.unpack_from, self._static_body
        pts: list[tuple[float, float]] = []
        for arb in rec:
            v = unpack(buffer(address(get_points(arb))))  # count, normal, 2 x (point a, point b, distance)
            n = v[0]
            if n:
                i = 5 if arb.swapped == (arb.body_a == static) else 3  # the stairs' side: point b, else a
                pts.append((v[i], v[i + 1]))
                if n > 1:
                    pts.append((v[i + 5], v[i + 6]))
        return pts

    def _pre_solve(self, arbiter: pymunk.Arbiter, _space: pymunk.Space, _data: object) -> None:
        # The normal points from the belt (shape a) into the stairs (shape b). Turned by +90°
        # it is the surface velocity that drives the robot forward: verified on the flat floor
        # (tests/test_sim_physics.py), where n = (0, −1) gives (+s, 0) → the robot moves +x.
        s = self.speed
        self.touches += 1
        nx, ny = arbiter.normal
        arbiter.surface_velocity = (-s * ny, s * nx)
        if self.record is not None:
            self.record.extend((p.point_b.x, p.point_b.y) for p in arbiter.contact_point_set.points)

    def _install_raw(self, space: pymunk.Space) -> object | None:
        if _ffi is None or _cp is None:  # pragma: no cover
            return None
        get_normal, set_velocity = _cp.cpArbiterGetNormal, _cp.cpArbiterSetSurfaceVelocity
        conveyor = self
        self._static_body = space.static_body._body
        if _ffi.sizeof("cpContactPointSet") != _POINT_SET.size:  # pragma: no cover - another chipmunk build
            return None

        def raw(arb: object, _space: object, _data: object) -> None:  # same law as _pre_solve
            s = conveyor.speed
            conveyor.touches += 1
            n = get_normal(arb)
            set_velocity(arb, (-s * n.y, s * n.x))
            rec = conveyor.record
            if rec is not None:
                rec.append(arb)  # read after the step (recorded_points)

        try:
            handler = space._handlers[(BELT_COLLISION_TYPE, STAIR_COLLISION_TYPE)]  # type: ignore[attr-defined]
            callback = _ffi.callback("void(cpArbiter *, cpSpace *, cpDataPointer)", raw)
            handler._handler.preSolveFunc = callback
        except Exception:  # pragma: no cover - pymunk internals changed: keep the public path
            return None
        return callback  # kept alive here: the C side holds only a pointer


def ramp(current: float, target: float, max_step: float) -> float:
    """Move ``current`` toward ``target`` by at most ``max_step`` (rate limiter)."""
    if target > current + max_step:
        return current + max_step
    if target < current - max_step:
        return current - max_step
    return target
