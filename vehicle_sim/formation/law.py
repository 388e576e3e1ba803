"""Distributed formation law: consensus toward a virtual leader plus bounded repulsion.

The law (paper-notes item 1, the consistent form; desired position x0 + l_i):

    u_i = a_i0 b [(x0 + l_i - x_i) + (v0 - v_i)]
        + sum_j a_ij b [((x_j - l_j) - (x_i - l_i)) + (v_j - v_i)]
        + b1_u sum_j rho_u(|x_i - x_j|) n_ij + b1_o sum_b rho_o(d_ib) n_ib
        (+ a_i0 a0 when leader acceleration feed-forward is on)

with n the unit vector pointing from the other vehicle / nearest obstacle point
to vehicle i, and rho a bounded repulsion profile (`repulsion_magnitude`).

Link to the tracker: each vehicle integrates this double integrator as its own
reference agent (x_i, v_i) = (Pd, Pd') with Pd'' = u_i, and the adaptive
backstepping loop makes the rigid body follow it. Agents exchange agent states
(the paper's x_j, v_j). u_i is saturated to `accel_max_mps2` and the agent speed
to `speed_max_mps`, the envelope the tracker can follow.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from vehicle_sim.core.rotation import TUPLE_NEW, Vec3

PROFILES = ("paper_bump", "potential_gradient")


@dataclass(frozen=True)
class Zone:
    """Prohibited radius r and avoidance radius R of a repulsion zone [m]."""

    prohibited_m: float
    avoidance_m: float

    def __post_init__(self) -> None:
        if not 0.0 <= self.prohibited_m < self.avoidance_m:
            raise ValueError("zone radii must satisfy 0 <= prohibited_m < avoidance_m")


def repulsion_magnitude(distance_m: float, zone: Zone, profile: str = "paper_bump") -> float:
    """Dimensionless repulsion strength at `distance_m` (0 beyond R, finite everywhere).

    paper_bump: 4 (R^2 - x^2)(x^2 - r^2) / (R^2 - r^2)^2, the paper's printed
        "gradient" with its sign fixed (paper-notes item 2): 0 at R, peak 1.
    potential_gradient: |dU/dx| = 4 x (R^2 - x^2) / (R^2 - r^2)^2, the exact
        gradient of the printed potential U = ((R^2 - x^2)/(R^2 - r^2))^2.
    At or inside r (the paper's "undefined" region) both return the profile's
    largest value on (r, R]: never NaN or infinite.
    """
    r, big_r = zone.prohibited_m, zone.avoidance_m
    if not distance_m < big_r:  # beyond R, or NaN from a corrupt input: no push
        return 0.0
    if distance_m <= r:
        return repulsion_peak(zone, profile)
    r2, big_r2, x2 = r * r, big_r * big_r, distance_m * distance_m
    den = (big_r2 - r2) ** 2
    if profile == "paper_bump":
        return 4.0 * (big_r2 - x2) * (x2 - r2) / den
    if profile == "potential_gradient":
        return 4.0 * distance_m * (big_r2 - x2) / den
    raise ValueError(f"unknown repulsion profile {profile!r}; use one of {PROFILES}")


def repulsion_peak(zone: Zone, profile: str) -> float:
    """Largest value of the profile on (r, R]."""
    r, big_r = zone.prohibited_m, zone.avoidance_m
    if profile == "paper_bump":
        return 1.0
    if profile == "potential_gradient":
        x = max(big_r / math.sqrt(3.0), r)
        return 4.0 * x * (big_r * big_r - x * x) / (big_r * big_r - r * r) ** 2
    raise ValueError(f"unknown repulsion profile {profile!r}; use one of {PROFILES}")


def apf_magnitude(rho_m: float, influence_m: float, gain: float, rho_min_m: float) -> float:
    """Khatib's APF: -d/drho of 0.5 eta (1/rho - 1/rho0)^2 = eta (1/rho - 1/rho0) / rho^2.

    rho is clipped below at `rho_min_m` so the force stays finite.
    """
    if not rho_m < influence_m:
        return 0.0
    rho = rho_m if rho_m > rho_min_m else rho_min_m
    return gain * (1.0 / rho - 1.0 / influence_m) / (rho * rho)


@dataclass(frozen=True)
class FormationGains:
    beta: float = 1.0
    """Consensus gain b (position and velocity terms)."""
    vehicle_gain_mps2: float = 4.0
    """b1 for inter-vehicle repulsion."""
    obstacle_gain_mps2: float = 6.0
    """b1 for obstacle repulsion (proposed method)."""
    vehicle_zone: Zone = Zone(0.55, 0.95)
    obstacle_zone: Zone = Zone(0.25, 1.2)
    profile: str = "paper_bump"
    accel_max_mps2: float = 5.0
    speed_max_mps: float = 4.0
    leader_feedforward: bool = False
    """Add a_i0 * leader acceleration (off for the paper comparison)."""
    apf_gain: float = 1.0
    """eta of the APF baseline [m^3/s^2]."""
    apf_influence_m: float = 1.2
    """rho0 of the APF baseline, measured from the bounding sphere."""
    apf_rho_min_m: float = 0.05

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ValueError(f"unknown repulsion profile {self.profile!r}; use one of {PROFILES}")


class AgentState(NamedTuple):
    """A formation agent: the reference the vehicle's tracker follows."""

    pos_enu_m: Vec3
    vel_enu_mps: Vec3


class LeaderState(NamedTuple):
    pos_enu_m: Vec3
    vel_enu_mps: Vec3
    acc_enu_mps2: Vec3


class ObstacleContact(NamedTuple):
    """Nearest point on one obstacle, as the formation law needs it."""

    nearest_enu_m: Vec3
    signed_distance_m: float
    centre_enu_m: Vec3
    """Obstacle reference point (used by APF and for a zero-distance direction)."""
    bounding_radius_m: float


class FormationOutput(NamedTuple):
    accel_enu_mps2: Vec3
    avoiding: bool
    """Obstacle repulsion non-zero this tick."""
    prohibited_vehicle: bool
    """Some vehicle within the prohibited radius r_u."""
    prohibited_obstacle: bool


def _unit(dx: float, dy: float, dz: float, fallback: Vec3) -> tuple[Vec3, float]:
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    if n > 1e-9:
        return (dx / n, dy / n, dz / n), n
    return fallback, n


def formation_accel(
    me: AgentState,
    offset_enu_m: Vec3,
    leader: LeaderState | None,
    leader_weight: float,
    neighbours: Sequence[tuple[float, AgentState, Vec3]],
    others_pos_enu_m: Sequence[Vec3],
    obstacles: Sequence[ObstacleContact],
    gains: FormationGains,
    method: str = "proposed",
) -> FormationOutput:
    """u_i of the formation law for one vehicle.

    neighbours: (a_ij, agent state of j, offset l_j) for every in-neighbour j.
    others_pos_enu_m: positions of the vehicles to keep away from.
    obstacles: nearest points (proposed) or bounding spheres (apf) in range.
    """
    b = gains.beta
    px, py, pz = me.pos_enu_m
    vx, vy, vz = me.vel_enu_mps
    lx, ly, lz = offset_enu_m
    ux = uy = uz = 0.0
    if leader is not None and leader_weight > 0.0:
        (x0, y0, z0), (u0, v0, w0) = leader.pos_enu_m, leader.vel_enu_mps
        w = leader_weight * b
        ux += w * ((x0 + lx - px) + (u0 - vx))
        uy += w * ((y0 + ly - py) + (v0 - vy))
        uz += w * ((z0 + lz - pz) + (w0 - vz))
        if gains.leader_feedforward:
            a0 = leader.acc_enu_mps2
            ux += leader_weight * a0[0]
            uy += leader_weight * a0[1]
            uz += leader_weight * a0[2]
    for a_ij, other, (ljx, ljy, ljz) in neighbours:
        (qx, qy, qz), (wx, wy, wz) = other
        w = a_ij * b
        ux += w * ((qx - ljx) - (px - lx) + (wx - vx))
        uy += w * ((qy - ljy) - (py - ly) + (wy - vy))
        uz += w * ((qz - ljz) - (pz - lz) + (wz - vz))
    zone_u = gains.vehicle_zone
    prohibited_u = False
    for ox, oy, oz in others_pos_enu_m:
        dx, dy, dz = px - ox, py - oy, pz - oz
        if abs(dx) >= zone_u.avoidance_m or abs(dy) >= zone_u.avoidance_m:
            continue
        n, dist = _unit(dx, dy, dz, (0.0, 0.0, 1.0))
        mag = gains.vehicle_gain_mps2 * repulsion_magnitude(dist, zone_u, gains.profile)
        if dist <= zone_u.prohibited_m:
            prohibited_u = True
        ux += mag * n[0]
        uy += mag * n[1]
        uz += mag * n[2]
    avoiding = False
    prohibited_o = False
    for ob in obstacles:
        if method == "proposed":
            mag, n, hit = _proposed_obstacle_term(me.pos_enu_m, ob, gains)
        elif method == "apf":
            mag, n, hit = _apf_obstacle_term(me.pos_enu_m, ob, gains)
        else:
            raise ValueError(f"unknown avoidance method {method!r}; use 'proposed' or 'apf'")
        if mag > 0.0:
            avoiding = True
            ux += mag * n[0]
            uy += mag * n[1]
            uz += mag * n[2]
        prohibited_o = prohibited_o or hit
    norm = math.sqrt(ux * ux + uy * uy + uz * uz)
    if not norm <= gains.accel_max_mps2:
        if norm != norm:  # NaN from a corrupt input: command nothing rather than NaN
            ux = uy = uz = 0.0
        else:
            s = gains.accel_max_mps2 / norm
            ux, uy, uz = ux * s, uy * s, uz * s
    out: FormationOutput = TUPLE_NEW(
        FormationOutput, ((ux, uy, uz), avoiding, prohibited_u, prohibited_o)
    )
    return out


def _proposed_obstacle_term(
    pos: Vec3, ob: ObstacleContact, gains: FormationGains
) -> tuple[float, Vec3, bool]:
    """Repulsion from the nearest surface point, along the outward direction."""
    zone = gains.obstacle_zone
    d = ob.signed_distance_m
    if not d < zone.avoidance_m:
        return 0.0, (0.0, 0.0, 0.0), False
    (nx, ny, nz) = ob.nearest_enu_m
    out_from_centre, _ = _unit(
        pos[0] - ob.centre_enu_m[0],
        pos[1] - ob.centre_enu_m[1],
        pos[2] - ob.centre_enu_m[2],
        (0.0, 0.0, 1.0),
    )
    n, _ = _unit(pos[0] - nx, pos[1] - ny, pos[2] - nz, out_from_centre)
    if d < 0.0:  # inside: the surface point is outward of us
        n = (-n[0], -n[1], -n[2])
    mag = gains.obstacle_gain_mps2 * repulsion_magnitude(max(d, 0.0), zone, gains.profile)
    return mag, n, d <= zone.prohibited_m


def _apf_obstacle_term(
    pos: Vec3, ob: ObstacleContact, gains: FormationGains
) -> tuple[float, Vec3, bool]:
    """Khatib APF on the bounding sphere (paper-notes: the classic baseline)."""
    n, dist_c = _unit(
        pos[0] - ob.centre_enu_m[0],
        pos[1] - ob.centre_enu_m[1],
        pos[2] - ob.centre_enu_m[2],
        (0.0, 0.0, 1.0),
    )
    rho = dist_c - ob.bounding_radius_m
    mag = apf_magnitude(rho, gains.apf_influence_m, gains.apf_gain, gains.apf_rho_min_m)
    hit = ob.signed_distance_m <= gains.obstacle_zone.prohibited_m
    return mag, n, hit


def step_agent(
    agent: AgentState, accel_enu_mps2: Vec3, dt_s: float, speed_max_mps: float
) -> AgentState:
    """Exact double-integrator update under a held acceleration, speed-limited."""
    (px, py, pz), (vx, vy, vz) = agent
    ax, ay, az = accel_enu_mps2
    h = 0.5 * dt_s * dt_s
    px, py, pz = px + vx * dt_s + ax * h, py + vy * dt_s + ay * h, pz + vz * dt_s + az * h
    vx, vy, vz = vx + ax * dt_s, vy + ay * dt_s, vz + az * dt_s
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    if s > speed_max_mps:
        k = speed_max_mps / s
        vx, vy, vz = vx * k, vy * k, vz * k
    nxt: AgentState = TUPLE_NEW(AgentState, ((px, py, pz), (vx, vy, vz)))
    return nxt
