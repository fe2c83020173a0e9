"""The stairs as static pymunk shapes (world frame: x toward the stairs, y up = our z).

Lower floor z = 0, first riser at x = 0, edge k (k = 1..n) at
((k−1) p cos θs, k p sin θs); edge n is the upper floor's edge (geometry.md).
Each convex edge (nosing) is a small circle with the profile's
``nosing_friction``: Kenaf's grousers hook the nosings, so the effective
friction there is far above the flat-tread μ (paper eq. 2). Treads and floors
keep ``tread_friction``. Solid blocks, not thin segments, so that a belt
pressed hard against a tread can never tunnel through it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import pymunk

from shared.profiles import StairProfile

Point = tuple[float, float]

NOSING_RADIUS_M = 0.02  # the zone where grousers engage an edge (docs/simulator.md): at 8 mm a
# flipper tip meets the flat riser face below the edge and stalls on a 100 mm riser
FLOOR_DEPTH_M = 0.5  # blocks reach this far below the lower floor
LOWER_FLOOR_LENGTH_M = 6.0  # behind the first riser: start gap plus a whole descent run-out
UPPER_FLOOR_LENGTH_M = 6.0  # beyond the top edge: a whole ascent run-out plus a descent start
OPEN_TREAD_THICKNESS_M = 0.04  # tread plate of an open-riser stair
STAIR_COLLISION_TYPE = 2


class StairLayout(NamedTuple):
    """Where things are (world frame, m)."""

    edges: tuple[Point, ...]  # edge k-1 at index k-1; the last is the upper floor's edge
    rise: float  # p sin θs
    going: float  # p cos θs
    upper_floor_z: float
    x_min: float  # far end of the lower floor
    x_max: float  # far end of the upper floor


def stair_edges(stairs: StairProfile) -> tuple[Point, ...]:
    """Edge k at ((k−1) p cos θs, k p sin θs), k = 1..n (m)."""
    going = stairs.pitch * math.cos(stairs.incline)
    rise = stairs.pitch * math.sin(stairs.incline)
    return tuple(((k - 1) * going, k * rise) for k in range(1, stairs.steps + 1))


def layout(stairs: StairProfile) -> StairLayout:
    edges = stair_edges(stairs)
    going = stairs.pitch * math.cos(stairs.incline)
    rise = stairs.pitch * math.sin(stairs.incline)
    return StairLayout(
        edges=edges,
        rise=rise,
        going=going,
        upper_floor_z=edges[-1][1],
        x_min=-LOWER_FLOOR_LENGTH_M,
        x_max=edges[-1][0] + UPPER_FLOOR_LENGTH_M,
    )


def _block(x0: float, x1: float, z0: float, z1: float, rounded_front: bool) -> list[Point]:
    """A box with its front-top corner cut back by the nosing radius (the circle fills it)."""
    if not rounded_front:
        return [(x0, z0), (x1, z0), (x1, z1), (x0, z1)]
    r = NOSING_RADIUS_M
    return [(x0, z0), (x1, z0), (x1, z1), (x0 + r, z1), (x0, z1 - r)]


def add_stairs(space: pymunk.Space, stairs: StairProfile) -> StairLayout:
    """Add the floors, steps and nosings to ``space`` as static shapes; return the layout."""
    lay = layout(stairs)
    body = space.static_body
    shapes: list[pymunk.Shape] = []
    treads: list[pymunk.Shape] = []
    # Lower floor, running under the whole flight (what an open riser shows through).
    treads.append(pymunk.Poly(body, _block(lay.x_min, lay.x_max, -FLOOR_DEPTH_M, 0.0, False)))
    r = NOSING_RADIUS_M
    n = len(lay.edges)
    for k, (ex, ez) in enumerate(lay.edges, start=1):
        x_end = ex + lay.going if k < n else lay.x_max
        top_is_floor = k == n
        if stairs.riser == "vertical" or top_is_floor:
            z_bottom = -FLOOR_DEPTH_M
        else:
            z_bottom = ez - min(OPEN_TREAD_THICKNESS_M, 0.5 * lay.rise)
        treads.append(pymunk.Poly(body, _block(ex, x_end, z_bottom, ez, True)))
        nosing = pymunk.Circle(body, r, (ex + r, ez - r))
        nosing.friction = stairs.nosing_friction
        shapes.append(nosing)
    for s in treads:
        s.friction = stairs.tread_friction
    for s in treads + shapes:
        s.collision_type = STAIR_COLLISION_TYPE
        s.elasticity = 0.0
    space.add(*treads, *shapes)
    return lay
