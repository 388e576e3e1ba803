"""An obstacle's nearest surface point to an ENU point, with the bounding-sphere
and bounding-box tests that prove it out of reach first (pure, compiled).

`world.obstacles.Obstacle.nearest_enu` is this function on the obstacle's pose at
a time; the control tick (`world.contacts.sense`, compiled) calls it directly,
once per vehicle, obstacle and tick, most often to be told "out of reach"
without a mesh query. The mesh query itself is the obstacle's `MeshDistance`
(`BodyQuery` here, so that this module does not import world.obstacles).
"""

from __future__ import annotations

import math
from typing import Protocol

from vehicle_sim.core.rotation import Vec3

Pose = tuple[Vec3, float]
"""(body origin in ENU m, yaw about +z in rad)."""


class BodyQuery(Protocol):
    """The nearest-point query of a mesh in its body frame (world.obstacles.MeshDistance)."""

    box_lo_m: Vec3
    box_hi_m: Vec3

    def nearest(self, x: float, y: float, z: float) -> tuple[Vec3, float]: ...


def nearest_enu(
    query: BodyQuery,
    pose: Pose,
    bounding_radius_m: float,
    x: float,
    y: float,
    z: float,
    max_distance_m: float = math.inf,
) -> tuple[Vec3, float] | None:
    """(nearest surface point in ENU m, signed distance in m) for the ENU point
    (x, y, z), the mesh at `pose`; None when the bounding sphere (radius about
    the body origin) or the body-frame bounding box proves the surface farther
    than max_distance_m (no mesh query then). A result beyond max_distance_m
    can still be returned when neither test can exclude it."""
    (ox, oy, oz), yaw_rad = pose
    dx, dy, dz = x - ox, y - oy, z - oz
    reach_m = bounding_radius_m + max_distance_m
    if dx * dx + dy * dy + dz * dz > reach_m * reach_m:
        return None  # surface distance >= |p - origin| - bounding radius > max
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    bx, by = c * dx + s * dy, c * dy - s * dx
    if max_distance_m < math.inf:
        (x0, y0, z0), (x1, y1, z1) = query.box_lo_m, query.box_hi_m
        ex = x0 - bx if bx < x0 else (bx - x1 if bx > x1 else 0.0)
        ey = y0 - by if by < y0 else (by - y1 if by > y1 else 0.0)
        ez = z0 - dz if dz < z0 else (dz - z1 if dz > z1 else 0.0)
        if math.sqrt(ex * ex + ey * ey + ez * ez) > max_distance_m:
            return None  # the surface is no nearer than the bounding box
    (qx, qy, qz), signed_m = query.nearest(bx, by, dz)
    return (ox + c * qx - s * qy, oy + s * qx + c * qy, oz + qz), signed_m


def centroid_enu(pose: Pose, centroid_body_m: Vec3) -> Vec3:
    """A body-frame point (the mesh centroid) in ENU at `pose`."""
    (px, py, pz), yaw = pose
    cx, cy, cz = centroid_body_m
    c, s = math.cos(yaw), math.sin(yaw)
    return (px + c * cx - s * cy, py + s * cx + c * cy, pz + cz)
