"""Geofence geometry on the local ENU frame (pure): the uploaded fence plan as polygons
and circles, and where a point stands against it and the distance limits about home.

`fence_from_items` converts a fence plan (vehicle_sim.autopilot.mission_items, checked at
upload) once, through protocol.frames about the fleet's geodetic origin: polygon vertices
(MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION/EXCLUSION, in consecutive groups of their
count p1) and circles (MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION/EXCLUSION, radius p1 m). The
fence is two-dimensional, as PX4's: vertex altitudes are not used. The return point
(MAV_CMD_NAV_FENCE_RETURN_POINT) is stored and served but not flown (PX4 does not fly it
either; Return goes to the nearest of home and the rally points).

`breach` gives the reasons a point is outside the allowed volume, PX4's rules: outside
every inclusion area when there is at least one (the inclusions are a union), inside any
exclusion area, farther than GF_MAX_HOR_DIST from home horizontally, or higher than
GF_MAX_VER_DIST above home (a limit of 0 is off). Polygons may be concave; a point on
an edge counts as inside (the even-odd rule decides the rest).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from protocol import frames
from protocol.mavlink import mavlink2
from vehicle_sim.autopilot.mission_items import Item
from vehicle_sim.core.rotation import Vec3

m = mavlink2

Vec2 = tuple[float, float]

BREACH_FENCE = 1
"""Outside the inclusion areas, or inside an exclusion area."""
BREACH_DISTANCE = 2
"""Farther from home than GF_MAX_HOR_DIST."""
BREACH_ALTITUDE = 4
"""Higher above home than GF_MAX_VER_DIST."""
REASONS = {BREACH_FENCE: "fence", BREACH_DISTANCE: "max distance", BREACH_ALTITUDE: "max altitude"}


class Circle(NamedTuple):
    centre_enu_m: Vec2
    radius_m: float


class Polygon(NamedTuple):
    vertices_enu_m: tuple[Vec2, ...]
    lo_enu_m: Vec2
    """Corner of the bounding box (x min, y min): a quick rejection."""
    hi_enu_m: Vec2


class Fence(NamedTuple):
    """An uploaded fence plan in the local ENU frame (x east, y north)."""

    include_polygons: tuple[Polygon, ...] = ()
    exclude_polygons: tuple[Polygon, ...] = ()
    include_circles: tuple[Circle, ...] = ()
    exclude_circles: tuple[Circle, ...] = ()

    @property
    def empty(self) -> bool:
        return not (
            self.include_polygons
            or self.exclude_polygons
            or self.include_circles
            or self.exclude_circles
        )


class FenceWatch(NamedTuple):
    """What the autopilot knows of the geofence between control periods."""

    enabled: bool = False
    """A fence plan or a distance limit is set (SYS_STATUS GEOFENCE present)."""
    breached: int = 0
    """The BREACH_* reasons at the last check (0: inside)."""
    acted: bool = False
    """This breach was handled (its action taken, reported): a breach acts once."""
    action: int = 0
    """The GF_ACTION applied at the last breach (1 when only warned)."""
    breaches: int = 0
    """Breaches acted on since start (one per excursion)."""
    latch_enu_m: Vec3 | None = None
    """The target the breach's action set (Hold or Land at the breach point, Return's
    climb there): while the vehicle flies to it in that mode the breach stays latched, so
    a vehicle hovering or descending on the boundary does not breach again and again
    (PX4's post-breach loiter latch); a mode change or a new target unlatches it."""
    latch_mode: str = ""
    """The mode of the latch (its value)."""


def polygon(vertices_enu_m: Sequence[Vec2]) -> Polygon:
    pts = tuple((float(x), float(y)) for x, y in vertices_enu_m)
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    return Polygon(pts, (min(xs), min(ys)), (max(xs), max(ys)))


def _xy(origin: frames.Home, item: Item) -> Vec2:
    e, n, _ = frames.geodetic_to_enu(origin, item.x * 1e-7, item.y * 1e-7, origin.alt_m)
    return (e, n)


def fence_from_items(items: Sequence[Item], origin: frames.Home) -> Fence:
    """The fence of a checked fence plan (vertex groups of their count p1)."""
    inc_p: list[Polygon] = []
    exc_p: list[Polygon] = []
    inc_c: list[Circle] = []
    exc_c: list[Circle] = []
    i = 0
    while i < len(items):
        it = items[i]
        cmd = it.command
        if cmd in (
            m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        ):
            n = max(1, int(it.param1))
            group = polygon([_xy(origin, v) for v in items[i : i + n]])
            (inc_p if cmd == m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION else exc_p).append(group)
            i += n
            continue
        if cmd in (m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, m.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            circle = Circle(_xy(origin, it), float(it.param1))
            (inc_c if cmd == m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION else exc_c).append(circle)
        i += 1
    return Fence(tuple(inc_p), tuple(exc_p), tuple(inc_c), tuple(exc_c))


def inside_circle(c: Circle, x: float, y: float) -> bool:
    return math.hypot(x - c.centre_enu_m[0], y - c.centre_enu_m[1]) <= c.radius_m


def inside_polygon(p: Polygon, x: float, y: float) -> bool:
    """Even-odd rule (a ray towards +x); points on an edge count as inside. One pass
    over the edges with no call per edge: it runs every control period."""
    if not (p.lo_enu_m[0] <= x <= p.hi_enu_m[0] and p.lo_enu_m[1] <= y <= p.hi_enu_m[1]):
        return False
    eps = 1e-9 * max(1.0, p.hi_enu_m[0] - p.lo_enu_m[0], p.hi_enu_m[1] - p.lo_enu_m[1])
    inside = False
    xj, yj = p.vertices_enu_m[-1]
    for xi, yi in p.vertices_enu_m:
        if (yi > y) != (yj > y):  # the edge spans the ray's height: where it crosses it
            xc = (xj - xi) * (y - yi) / (yj - yi) + xi
            if abs(x - xc) <= eps:
                return True  # on the edge (a vertex included)
            if x < xc:
                inside = not inside
        elif yi == y and (xi == x or (yj == y and min(xi, xj) <= x <= max(xi, xj))):
            return True  # on a vertex, or on a horizontal edge
        xj, yj = xi, yi
    return inside


def inside_fence(fence: Fence, x: float, y: float) -> bool:
    """Inside the union of the inclusion areas (or there is none) and outside every
    exclusion area."""
    if any(inside_polygon(p, x, y) for p in fence.exclude_polygons):
        return False
    if any(inside_circle(c, x, y) for c in fence.exclude_circles):
        return False
    if not (fence.include_polygons or fence.include_circles):
        return True
    return any(inside_polygon(p, x, y) for p in fence.include_polygons) or any(
        inside_circle(c, x, y) for c in fence.include_circles
    )


def breach(
    fence: Fence, pos_enu_m: Vec3, home_enu_m: Vec3, max_hor_m: float, max_ver_m: float
) -> int:
    """The BREACH_* reasons of a position (0: allowed). Limits of 0 are off."""
    x, y, z = pos_enu_m
    out = 0
    if not fence.empty and not inside_fence(fence, x, y):
        out |= BREACH_FENCE
    if max_hor_m > 0.0 and math.hypot(x - home_enu_m[0], y - home_enu_m[1]) > max_hor_m:
        out |= BREACH_DISTANCE
    if max_ver_m > 0.0 and z - home_enu_m[2] > max_ver_m:
        out |= BREACH_ALTITUDE
    return out


def reason_text(reasons: int) -> str:
    """The first reason's name (STATUSTEXT is short)."""
    for bit, name in REASONS.items():
        if reasons & bit:
            return name
    return "fence"
