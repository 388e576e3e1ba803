"""Safety filter: the formation law's acceleration, changed as little as possible so
that the agent never enters a prohibited zone (pure; one QP per vehicle per tick).
In the flight core, so that `pip install .` compiles it with the rest: it runs
for every vehicle and control tick.

The agent is a double integrator p' = v, v' = u with |u| <= accel_max (the
formation law's limits). For every obstacle surface point q within reach, with
distance d, outward normal n (from q to the agent) and surface velocity v_q,
the braking-distance barrier of Wang, Ames and Egerstedt (IEEE T-RO 33(3),
2017) is

    h = sqrt(2 a_b (d - D)) + n . (v - v_q)

(h >= 0: braking at a_b stops the approach before the distance D), and the
filter asks h' >= -gamma h, which is linear in u:

    -n . u <= gamma h + a_b n.(v - v_q) / sqrt(2 a_b (d - D))

For a neighbour j (positions and velocities from the links) the pair barrier
uses a_b + a_b = 2 a_b, its exact derivative adds the tangential term
(|dv|^2 - (n.dv)^2) / |dp|, and each vehicle takes half of the pair
constraint (identical vehicles), so the pair is safe when both filter and
conservative when only one does. A concave obstacle yields several surface
points (world.contacts: the nearest one and the nearest faces found from
probes along the agent's motion), each its own constraint. A floor barrier
keeps agents above `floor_m` once they are there.

D = prohibited radius + margin: the margin is for the tracker's error (rigid
body vs agent) toward the zone, so that the body, not only the agent, stays
out of the zones (it covers the loss measured in 548 of 550 sweep worlds,
not in two: README, Measured margins). The filter's correction of the law's
acceleration turns at most at `jerk_mps3` (`limit_jerk`, applied by
vehicle_sim.onboard): a quadrotor's tracker cannot follow a command that
swings across the ball in a fraction of a second (it tilts through tens of
degrees with rotors at their limits, its attitude loop's disturbance
estimate winds up to its bound, and the body fell 0.3 to 0.5 m behind its
agent). A command therefore takes up
to a tick plus 2 accel_max / jerk to act (`hold_time_s`), and `d - D` is
reduced by the travel over that time (|v| hold). Inside D the same formula
with a negative root pushes out.

The QP (vehicle_sim.core.qp) minimises |u - u_law|^2. When no u meets every
constraint within |u| <= accel_max, the agent brakes as hard as allowed,
obstacles first: the command that meets every obstacle constraint and the
pair constraints relaxed by the same smallest slack, or, when the obstacles
alone cannot be met, every constraint relaxed alike (`least_violating`); the
tick reports `infeasible`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from vehicle_sim.core.qp import Row, project
from vehicle_sim.core.rotation import TUPLE_NEW, Vec3

ROOT_MIN_M = 1e-3
"""Smallest |d - D| under the barrier's square root [m] (keeps it finite at d = D)."""


@dataclass(frozen=True)
class SafetyParams:
    enabled: bool = True
    """Off: the formation law's acceleration goes to the agent unchanged (the paper)."""
    brake_mps2: float = 2.5
    """a_b: braking the barrier assumes of each vehicle [m/s^2]. Half of the
    5 m/s^2 limit, so up to four orthogonal constraints at their limit at once
    still leave a feasible u (a_b sqrt(k) <= accel_max)."""
    gamma_per_s: float = 5.0
    """Class-K gain of h' >= -gamma h [1/s]: how late, inside the barrier's
    safe set, braking begins."""
    obstacle_margin_m: float = 0.1
    """Added to r_o, for the clearance a body loses to its tracker near a zone
    (results.metrics `max_clearance_lost_m`: p95 0.04 m over a 200-world
    sweep; above 0.10 m in 1 of 550 worlds, 0.115 m: README)."""
    vehicle_margin_m: float = 0.12
    """Added to r_u, for the separation both bodies lose to their trackers
    (`max_separation_lost_m`: p95 0.06 m; above 0.12 m in 1 of 550 worlds,
    0.217 m, where the law's own command chattered)."""
    probe_m: float = 0.8
    """How far ahead along the agent's motion a concave obstacle is probed for
    more surface points [m]."""
    floor_m: float = 0.2
    """Height above which an agent is kept [m] (the barrier acts from half this
    height up: below, the agent is on the ground or taking off)."""
    jerk_mps3: float = 30.0
    """The fastest the filter's correction of the law's acceleration may turn
    [m/s^3] (the law's own command goes through unchanged). A full reversal
    across the 5 m/s^2 ball takes 0.33 s. At 60 (0.17 s), a correction that
    chattered between constraints and then let go swung the command by
    9 m/s^2 in 0.2 s; the body, its rotors at their limits, lost up to 0.29 m
    of clearance or separation to its tracker in a 200-world sweep. At 30 the
    same sweep's worst is 0.09 / 0.12 m (README, Measured margins)."""


def hold_time_s(accel_max_mps2: float, dt_s: float, p: SafetyParams) -> float:
    """Longest time a command takes to act on the agent [s]: a control tick plus
    the jerk ramp across the whole ball (a correction from +accel_max to
    -accel_max)."""
    return dt_s + 2.0 * accel_max_mps2 / p.jerk_mps3


def ramped(
    law: Vec3, filtered: Vec3, prev_correction: Vec3, max_step_mps2: float, accel_max_mps2: float
) -> tuple[Vec3, Vec3]:
    """(acceleration, correction): the law's acceleration plus the filter's
    correction (`filtered - law`), reached from the last tick's correction by a
    step of at most `max_step_mps2` (jerk x dt), within accel_max. The tracker
    cannot follow a command that reverses within a tick; the barriers allow for
    the ramp (`hold_time_s`). Nothing near (no correction, none last tick): the
    law's acceleration exactly."""
    cx, cy, cz = limit_jerk(
        prev_correction,
        (filtered[0] - law[0], filtered[1] - law[1], filtered[2] - law[2]),
        max_step_mps2,
    )
    if cx == 0.0 and cy == 0.0 and cz == 0.0:
        return law, (0.0, 0.0, 0.0)
    ux, uy, uz = law[0] + cx, law[1] + cy, law[2] + cz
    n = math.sqrt(ux * ux + uy * uy + uz * uz)
    if n > accel_max_mps2:
        s = accel_max_mps2 / n
        ux, uy, uz = ux * s, uy * s, uz * s
    return (ux, uy, uz), (ux - law[0], uy - law[1], uz - law[2])


def limit_jerk(prev: Vec3, u: Vec3, max_step_mps2: float) -> Vec3:
    """`u`, reached from `prev` by a step of at most `max_step_mps2` (jerk x dt).
    On the segment between the two, so within any ball holding both."""
    dx, dy, dz = u[0] - prev[0], u[1] - prev[1], u[2] - prev[2]
    step = math.sqrt(dx * dx + dy * dy + dz * dz)
    if step <= max_step_mps2:
        return u
    s = max_step_mps2 / step
    return (prev[0] + s * dx, prev[1] + s * dy, prev[2] + s * dz)


class SurfacePoint(NamedTuple):
    """A point of an obstacle surface as the filter needs it."""

    point_enu_m: Vec3
    distance_m: float
    """Signed distance from the agent (negative: the agent is inside)."""
    vel_enu_mps: Vec3
    """Velocity of the surface at that point."""


class SafetyOutput(NamedTuple):
    accel_enu_mps2: Vec3
    active: bool
    """The filter changed the law's acceleration this tick."""
    infeasible: bool
    """No acceleration met every constraint: the agent braked."""


def _row(
    nx: float, ny: float, nz: float, dist_m: float, rv: Vec3, brake: float, gamma: float
) -> Row:
    """-n.u <= b for a barrier at `dist_m` beyond D along n, closing with n.rv."""
    nv = nx * rv[0] + ny * rv[1] + nz * rv[2]
    root = math.sqrt(2.0 * brake * max(abs(dist_m), ROOT_MIN_M))
    h = (root if dist_m >= 0.0 else -root) + nv
    return (-nx, -ny, -nz, gamma * h + brake * nv / root)


def obstacle_row(
    pos: Vec3, vel: Vec3, sp: SurfacePoint, clearance_m: float, p: SafetyParams, hold_s: float
) -> Row | None:
    dx = pos[0] - sp.point_enu_m[0]
    dy = pos[1] - sp.point_enu_m[1]
    dz = pos[2] - sp.point_enu_m[2]
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    if n < 1e-9:
        return None  # on the surface: no direction (the other points still act)
    nx, ny, nz = dx / n, dy / n, dz / n
    if sp.distance_m < 0.0:  # inside: the surface point is outward of the agent
        nx, ny, nz = -nx, -ny, -nz
    rv = (vel[0] - sp.vel_enu_mps[0], vel[1] - sp.vel_enu_mps[1], vel[2] - sp.vel_enu_mps[2])
    speed = math.sqrt(rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2])
    return _row(
        nx, ny, nz, sp.distance_m - clearance_m - speed * hold_s, rv, p.brake_mps2, p.gamma_per_s
    )


def pair_row(
    pos: Vec3,
    vel: Vec3,
    other_pos: Vec3,
    other_vel: Vec3,
    sep_m: float,
    p: SafetyParams,
    hold_s: float,
) -> Row | None:
    """This vehicle's half of the pair barrier with a neighbour."""
    dx, dy, dz = pos[0] - other_pos[0], pos[1] - other_pos[1], pos[2] - other_pos[2]
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    if n < 1e-9:
        return None
    nx, ny, nz = dx / n, dy / n, dz / n
    rv = (vel[0] - other_vel[0], vel[1] - other_vel[1], vel[2] - other_vel[2])
    s2 = rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2]
    nv = nx * rv[0] + ny * rv[1] + nz * rv[2]
    ax, ay, az, b = _row(
        nx, ny, nz, n - sep_m - math.sqrt(s2) * hold_s, rv, 2.0 * p.brake_mps2, p.gamma_per_s
    )
    return (ax, ay, az, 0.5 * (b + (s2 - nv * nv) / n))


def _reach(
    closing_mps: float, clearance_m: float, b_max: float, brake: float, g: float, hold_s: float
) -> float:
    """Distance beyond which b > b_max at any closing speed <= closing_mps: with
    x = sqrt(2 a (d - D)), b >= g (x - s) - a s / x, whose root at b_max is taken
    (plus the travel over the hold time and 5 cm)."""
    s = closing_mps
    k = g * s + b_max
    x = (k + math.sqrt(k * k + 4.0 * g * brake * s)) / (2.0 * g)
    return clearance_m + x * x / (2.0 * brake) + 0.05 + hold_s * s


def obstacle_reach_m(
    closing_mps: float,
    clearance_m: float,
    accel_max_mps2: float,
    p: SafetyParams,
    hold_s: float,
) -> float:
    """Beyond this distance an obstacle's constraint cannot bind: its b exceeds
    accel_max, the most any |u| <= accel_max can ask of it (closing speed at
    most `closing_mps`: the agent's speed plus the obstacle's)."""
    return _reach(closing_mps, clearance_m, accel_max_mps2, p.brake_mps2, p.gamma_per_s, hold_s)


def safe_accel(
    u_law: Vec3,
    pos: Vec3,
    vel: Vec3,
    surface: Sequence[SurfacePoint],
    others: Sequence[tuple[Vec3, Vec3]],
    obstacle_clearance_m: float,
    vehicle_separation_m: float,
    accel_max_mps2: float,
    p: SafetyParams,
    hold_s: float,
) -> SafetyOutput:
    """The filtered acceleration. `others`: (position, velocity) of the vehicles
    heard; the caller may leave out those beyond `pair_reach_m`. `hold_s`: how
    long a command takes to act (`hold_time_s`)."""
    rows: list[Row] = []
    pairs: list[Row] = []
    for sp in surface:
        r = obstacle_row(pos, vel, sp, obstacle_clearance_m, p, hold_s)
        if r is not None:
            rows.append(r)
    for q, w in others:
        r = pair_row(pos, vel, q, w, vehicle_separation_m, p, hold_s)
        if r is not None:
            pairs.append(r)
    # the floor binds only within its reach (below half of it: on the ground or
    # taking off, no floor)
    above = pos[2] - p.floor_m
    if above > -0.5 * p.floor_m and above < _reach(
        abs(vel[2]), 0.0, accel_max_mps2, p.brake_mps2, p.gamma_per_s, hold_s
    ):
        rows.append(
            _row(
                0.0,
                0.0,
                1.0,
                pos[2] - p.floor_m - abs(vel[2]) * hold_s,
                vel,
                p.brake_mps2,
                p.gamma_per_s,
            )
        )
    if not rows and not pairs:
        none: SafetyOutput = TUPLE_NEW(SafetyOutput, (u_law, False, False))
        return none
    u = project(u_law, rows + pairs, accel_max_mps2)
    if u is None:
        return SafetyOutput(least_violating(u_law, rows, pairs, accel_max_mps2), True, True)
    changed = (u[0] - u_law[0]) ** 2 + (u[1] - u_law[1]) ** 2 + (u[2] - u_law[2]) ** 2 > 1e-12
    out: SafetyOutput = TUPLE_NEW(SafetyOutput, (u, changed, False))
    return out


def least_violating(u_law: Vec3, hard: list[Row], pairs: list[Row], accel_max_mps2: float) -> Vec3:
    """When no |u| <= accel_max meets every row: obstacles (and the floor)
    first. If some u meets every obstacle row, the u nearest the law's that
    meets them and the pair rows relaxed by the same smallest slack (the
    neighbour still holds its own half of each pair constraint, and an
    obstacle does not give way); else the u that meets all rows relaxed by
    the same smallest slack. Bisection to 1 % of accel_max: braking as hard as
    allowed against the tightest constraints, continuous in the data (a
    bang-bang fallback would shake the tracker)."""
    if hard and pairs and project(u_law, hard, accel_max_mps2) is not None:
        return _relaxed(u_law, hard, pairs, accel_max_mps2)
    return _relaxed(u_law, [], hard + pairs, accel_max_mps2)


def _relaxed(u_law: Vec3, hard: list[Row], soft: list[Row], accel_max_mps2: float) -> Vec3:
    """The u nearest u_law meeting `hard` and `soft` relaxed by the smallest
    common slack (`hard` is known to be feasible alone)."""
    lo, hi = 0.0, 2.0 * accel_max_mps2 + max(0.0, -min(r[3] for r in soft))
    best: Vec3 | None = None
    while hi - lo > 0.01 * accel_max_mps2:
        mid = 0.5 * (lo + hi)
        u = project(u_law, hard + [(a, b, c, d + mid) for a, b, c, d in soft], accel_max_mps2)
        if u is None:
            lo = mid
        else:
            hi, best = mid, u
    if best is None:
        best = project(u_law, hard + [(a, b, c, d + hi) for a, b, c, d in soft], accel_max_mps2)
    return best if best is not None else (0.0, 0.0, 0.0)


def pair_reach_m(
    closing_mps: float,
    separation_m: float,
    accel_max_mps2: float,
    p: SafetyParams,
    hold_s: float,
) -> float:
    """Beyond this distance a neighbour's half of the pair constraint cannot bind
    (closing speed at most `closing_mps`: the sum of both speeds)."""
    return _reach(
        closing_mps,
        separation_m,
        2.0 * accel_max_mps2,
        2.0 * p.brake_mps2,
        p.gamma_per_s,
        hold_s,
    )
