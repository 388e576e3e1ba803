"""What a vehicle senses of the obstacles each tick: the nearest point of each one
in range (the formation law's contact) and, for the safety filter, several
surface points of a concave obstacle (pure).

One nearest-point query per obstacle serves both the law and the filter. A
convex obstacle is bounded by its nearest point alone. A concave one (a cup, an
arch, a fence: `Obstacle.convex` is False) can hold the agent between two faces,
where the nearest point flips from one to the other each tick and a single
constraint lets the agent slide into the face it does not see. So the filter
also gets the faces nearest to probe points ahead of the agent along its
motion relative to the obstacle and along the law's command (their components
tangent to the nearest face), `probe_m` beyond the agent's braking distance: each such triangle's closest point to
the agent is an exact distance to part of the surface, hence one more valid
constraint. A probe that went through a thin wall finds that wall's far side
(the agent is behind that face): it is tried again nearer. Probes cost one fcl
query each, only for concave obstacles in reach.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from vehicle_sim.core.barriers import SurfacePoint
from vehicle_sim.core.rotation import TUPLE_NEW, Vec3
from vehicle_sim.formation.law import ObstacleContact
from world.nearest import centroid_enu, nearest_enu
from world.obstacles import Obstacle

PROBE_TRIES = 3
"""A probe that lands beyond a wall is tried again at half the distance, this
many times in all."""


class Sensed(NamedTuple):
    """The nearest point of one obstacle, with what the filter's probes need."""

    obstacle: Obstacle
    nearest_enu_m: Vec3
    signed_distance_m: float
    centre_enu_m: Vec3
    filter_reach_m: float = -1.0
    """Beyond this distance none of this obstacle's constraints can bind
    (barriers.obstacle_reach_m at the closing speed with this obstacle; -1:
    the filter is off)."""


def sense(
    obstacles: Sequence[Obstacle],
    t_s: float,
    pos_enu_m: Vec3,
    law_reach_m: float,
    filter_reach_m: Sequence[float] = (),
    apf_reach_m: float | None = None,
) -> list[Sensed]:
    """Nearest points of the obstacles whose surface may be within `law_reach_m`
    or that obstacle's `filter_reach_m` (empty: the filter is off) or, with
    `apf_reach_m`, whose centroid sphere is within it (the APF baseline's
    sphere about the centroid)."""
    out: list[Sensed] = []
    x, y, z = pos_enu_m
    filtered = len(filter_reach_m) > 0
    for k, ob in enumerate(obstacles):
        hit = None
        own = filter_reach_m[k] if filtered else -1.0
        motion = ob.motion
        still = motion.still_pose  # pose_at's own shortcut, without its Python call
        pose = still if still is not None else motion.pose_at(t_s)
        centre: Vec3 | None = None
        if apf_reach_m is not None:
            centre = centroid_enu(pose, ob.centroid_body_m)
            if math.dist(centre, pos_enu_m) - ob.centroid_radius_m < apf_reach_m:
                hit = nearest_enu(ob.distance, pose, ob.bounding_radius_m, x, y, z)
        reach = max(law_reach_m, own)
        if hit is None and reach > 0.0:
            hit = nearest_enu(ob.distance, pose, ob.bounding_radius_m, x, y, z, reach)
        if hit is not None:
            if centre is None:
                centre = centroid_enu(pose, ob.centroid_body_m)
            out.append(TUPLE_NEW(Sensed, (ob, hit[0], hit[1], centre, own)))
    return out


def law_contacts(sensed: Sequence[Sensed]) -> list[ObstacleContact]:
    return [
        ObstacleContact(
            s.nearest_enu_m, s.signed_distance_m, s.centre_enu_m, s.obstacle.centroid_radius_m
        )
        for s in sensed
    ]


def _surface_velocity(ob: Obstacle, point_enu_m: Vec3, t_s: float) -> Vec3:
    """Velocity of the obstacle's material at a point: translation + yaw rate x r."""
    (ox, oy, _), _ = ob.motion.pose_at(t_s)
    vx, vy, vz = ob.motion.vel_enu_mps
    w = ob.motion.yaw_rate_radps
    return (vx - w * (point_enu_m[1] - oy), vy + w * (point_enu_m[0] - ox), vz)


def _tangent(vec: Vec3, n: Vec3) -> Vec3 | None:
    d = vec[0] * n[0] + vec[1] * n[1] + vec[2] * n[2]
    tx, ty, tz = vec[0] - d * n[0], vec[1] - d * n[1], vec[2] - d * n[2]
    norm = math.sqrt(tx * tx + ty * ty + tz * tz)
    if norm < 1e-3:
        return None
    return (tx / norm, ty / norm, tz / norm)


def surface_points(
    sensed: Sequence[Sensed],
    t_s: float,
    pos_enu_m: Vec3,
    vel_enu_mps: Vec3,
    accel_law_enu_mps2: Vec3,
    probe_m: float,
    brake_mps2: float = 2.5,
) -> list[SurfacePoint]:
    """The filter's surface points: every nearest point within its obstacle's
    `filter_reach_m` and, for concave obstacles, the probed faces' closest
    points within it (a surface point farther than the nearest one, beyond the
    reach, cannot bind either: no probe)."""
    out: list[SurfacePoint] = []
    px, py, pz = pos_enu_m
    for s in sensed:
        reach_m = s.filter_reach_m
        if s.signed_distance_m >= reach_m:
            continue
        ob = s.obstacle
        out.append(
            SurfacePoint(
                s.nearest_enu_m, s.signed_distance_m, _surface_velocity(ob, s.nearest_enu_m, t_s)
            )
        )
        if ob.convex or probe_m <= 0.0:
            continue
        qx, qy, qz = s.nearest_enu_m
        nx, ny, nz = px - qx, py - qy, pz - qz
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if norm < 1e-9:
            continue
        n = (nx / norm, ny / norm, nz / norm)
        vo = ob.motion.vel_enu_mps
        rel = (vel_enu_mps[0] - vo[0], vel_enu_mps[1] - vo[1], vel_enu_mps[2] - vo[2])
        speed2 = rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2]
        (ox, oy, oz), yaw = ob.motion.pose_at(t_s)
        c, sn = math.cos(yaw), math.sin(yaw)
        dx, dy, dz = px - ox, py - oy, pz - oz
        bx, by, bz = c * dx + sn * dy, c * dy - sn * dx, dz  # the agent in the body frame
        md = ob.distance
        seen: set[int] = set()
        for direction in (rel, accel_law_enu_mps2):
            tan = _tangent(direction, n)
            if tan is None:
                continue
            gx, gy, gz = c * tan[0] + sn * tan[1], c * tan[1] - sn * tan[0], tan[2]
            # at least as far ahead as the agent needs to stop (relative speed)
            reach = max(probe_m, min(reach_m, speed2 / (2.0 * brake_mps2) + probe_m))
            for _ in range(PROBE_TRIES):
                face = md.nearest_face(bx + reach * gx, by + reach * gy, bz + reach * gz)
                (fx, fy, fz), d = md.closest_on_face(face, bx, by, bz)
                # a face with the agent behind it lies beyond a wall (the probe
                # went through): the wall's near side is closer, probe nearer
                if (d >= 0.0) == (s.signed_distance_m >= 0.0):
                    break
                reach *= 0.5
            else:
                continue
            if face in seen:
                continue
            seen.add(face)
            q = (ox + c * fx - sn * fy, oy + sn * fx + c * fy, oz + fz)
            if abs(d) < reach_m and math.dist(q, s.nearest_enu_m) > 1e-6:
                out.append(SurfacePoint(q, d, _surface_velocity(ob, q, t_s)))
    return out
