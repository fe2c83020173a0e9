"""Geometry of a straight flight of stairs in the world's sagittal plane (docs/conventions.md).

World frame (m): x horizontal toward the stairs (uphill), z up. The lower floor
is z = 0 and the first riser stands at x = 0. Edge k (k = 1..n) — the nosing
at the top of riser k — is at ((k−1) p cos θs, k p sin θs); edge n is the upper
floor's edge. Tread k runs forward from edge k to riser k + 1. The *stair line*
is the line through the edges; it meets the lower floor at the virtual edge 0,
(−p cos θs, 0), and positions along it are measured from there (s = k p at edge k).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from shared.profiles import StairProfile

Point = tuple[float, float]
Chain = tuple[Point, ...]

DEFAULT_FLOOR_LENGTH_M = 2.0  # how much floor the profile shows before and after the flight


def tread_depth(stairs: StairProfile) -> float:
    """Horizontal depth (m) of one tread, p cos θs."""
    return stairs.pitch * math.cos(stairs.incline)


def riser_height(stairs: StairProfile) -> float:
    """Height (m) of one riser, p sin θs."""
    return stairs.pitch * math.sin(stairs.incline)


def edge(stairs: StairProfile, k: int) -> Point:
    """Edge k (m); k = 0 is the virtual edge where the stair line meets the lower floor."""
    if not 0 <= k <= stairs.steps:
        raise ValueError(f"edge index {k} outside 0..{stairs.steps}")
    return ((k - 1) * tread_depth(stairs), k * riser_height(stairs))


def edges(stairs: StairProfile) -> list[Point]:
    """Edges 1..n (m), lowest first."""
    return [edge(stairs, k) for k in range(1, stairs.steps + 1)]


def top_edge(stairs: StairProfile) -> Point:
    """Edge n (m), the upper floor's edge."""
    return edge(stairs, stairs.steps)


def upper_floor_height(stairs: StairProfile) -> float:
    """Height (m) of the upper floor, n p sin θs."""
    return stairs.steps * riser_height(stairs)


def stair_line_point(stairs: StairProfile, s: float) -> Point:
    """The point (m) at distance s (m) along the stair line from the virtual edge 0."""
    x0, z0 = edge(stairs, 0)
    return (x0 + s * math.cos(stairs.incline), z0 + s * math.sin(stairs.incline))


def ground_height(stairs: StairProfile, x: float) -> float:
    """Height (m) of the highest walkable surface under a horizontal position x (m).

    At a riser's own x the higher side counts (the nosing). Open risers have the
    same walkable surfaces, so this does not depend on the riser kind.
    """
    if x < 0.0:
        return 0.0
    k = min(stairs.steps, math.floor(x / tread_depth(stairs) + 1e-12) + 1)
    return k * riser_height(stairs)


def ground_heights(stairs: StairProfile, xs: np.ndarray) -> np.ndarray:
    """:func:`ground_height` of every x in ``xs`` (m), the same arithmetic in one array pass."""
    k = np.minimum(stairs.steps, np.floor(xs / tread_depth(stairs) + 1e-12) + 1)
    return np.where(xs < 0.0, 0.0, k * riser_height(stairs))


def profile(
    stairs: StairProfile,
    floor_before: float = DEFAULT_FLOOR_LENGTH_M,
    floor_after: float = DEFAULT_FLOOR_LENGTH_M,
) -> tuple[Chain, ...]:
    """The stairs' side profile as polylines (m), for the simulator and for rerun.

    Vertical risers: one chain — lower floor, then riser, tread, riser, ... and
    the upper floor. Open risers: the lower floor (running on under the flight),
    one segment per tread (k = 1..n−1), and the upper floor from edge n on.
    ``floor_before``/``floor_after`` (m) are how far the floors run beyond the flight.
    """
    t, r, n = tread_depth(stairs), riser_height(stairs), stairs.steps
    x_top = (n - 1) * t
    if stairs.riser == "vertical":
        pts: list[Point] = [(-floor_before, 0.0), (0.0, 0.0)]
        for k in range(1, n + 1):
            x = (k - 1) * t
            pts.append((x, k * r))
            if k < n:
                pts.append((k * t, k * r))
        pts.append((x_top + floor_after, n * r))
        return (tuple(pts),)
    chains: list[Chain] = [((-floor_before, 0.0), (x_top + floor_after, 0.0))]
    for k in range(1, n):
        chains.append((((k - 1) * t, k * r), (k * t, k * r)))
    chains.append(((x_top, n * r), (x_top + floor_after, n * r)))
    return tuple(chains)


def _distance_to_segment(p: Point, a: Point, b: Point) -> float:
    ax, az = a
    dx, dz = b[0] - ax, b[1] - az
    length2 = dx * dx + dz * dz
    u = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - az) * dz) / length2))
    return math.hypot(p[0] - ax - u * dx, p[1] - az - u * dz)


_FAR_M = 1000.0  # floors this long never show their ends to a robot-sized query


@functools.lru_cache(maxsize=64)
def _segments(stairs: StairProfile) -> tuple[tuple[Point, Point], ...]:
    return tuple((a, b) for chain in profile(stairs, _FAR_M, _FAR_M) for a, b in zip(chain, chain[1:]))


def distance_to_profile(stairs: StairProfile, p: Point) -> float:
    """Shortest distance (m) from a point (m) to the stairs' walkable surfaces and risers."""
    return min(_distance_to_segment(p, a, b) for a, b in _segments(stairs))


def signed_clearance(stairs: StairProfile, p: Point) -> float:
    """Distance (m) from a point to the stairs, negative when the point is inside the solid
    (below :func:`ground_height`; under an open tread counts as inside, as the robot
    cannot get there anyway)."""
    d = distance_to_profile(stairs, p)
    return d if p[1] >= ground_height(stairs, p[0]) else -d


class Disc(NamedTuple):
    centre: Point
    radius: float


def disc_clearance(stairs: StairProfile, disc: Disc) -> float:
    """Gap (m) between a disc and the stairs; negative when it overlaps them."""
    return signed_clearance(stairs, disc.centre) - disc.radius


def tapered_clearance(stairs: StairProfile, a: Disc, b: Disc, samples: int = 200) -> float:
    """Gap (m) between the stairs and the convex hull of two discs (a flipper's side outline).

    That hull is exactly the union of the discs interpolated between a and b
    (centre and radius both linear), so its gap is the least gap of those discs.
    """
    u = np.linspace(0.0, 1.0, samples + 1)
    cx = a.centre[0] + u * (b.centre[0] - a.centre[0])
    cz = a.centre[1] + u * (b.centre[1] - a.centre[1])
    radius = a.radius + u * (b.radius - a.radius)
    seg = np.asarray(_segments(stairs))  # (M, 2 ends, 2 coords)
    ax, az = seg[:, 0, 0], seg[:, 0, 1]
    dx, dz = seg[:, 1, 0] - ax, seg[:, 1, 1] - az
    length2 = np.where(dx * dx + dz * dz == 0.0, 1.0, dx * dx + dz * dz)
    px, pz = cx[:, None] - ax, cz[:, None] - az
    t = np.clip((px * dx + pz * dz) / length2, 0.0, 1.0)
    dist = np.hypot(px - t * dx, pz - t * dz).min(axis=1)
    below = cz < ground_heights(stairs, cx)
    return float((np.where(below, -dist, dist) - radius).min())
