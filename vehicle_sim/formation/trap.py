"""Concave traps: telling that the safety filter holds a vehicle away from a slot it
cannot reach, and the law that flies it out along an escape path (pure).

A CBF filter stops an agent safely in front of a wall whose far side holds its
slot, or in the bottom of a U-shaped cup (arXiv:2104.14895: the filter's own
undesired equilibria), and stays there while the slot moves on. Detection: a
tick is *held* when the filter took at least HELD_MPS2 off the law's command,
or when the law's own obstacle repulsion acted (the paper's bounded repulsion
balances the consensus pull in front of a wide wall, with the filter idle);
over windows of DETECT_S, a vehicle is *trapped* when it was held at least
HELD_SHARE of the window, its slot is more than TRAP_ERROR_M away, and that
distance did not shrink by PROGRESS_M over the window (sliding along a wall
while the slot moves on is no progress). The way out (world.paths) is a coarse path on the
obstacles' signed distance to the slot, or to the reachable point nearest to it;
`escape_accel` flies the agent along it (the filter still guards every tick).
The vehicle leaves the trap when its slot is within EXIT_ERROR_M, or in sight
(the straight segment clear), and reports the reason when no path exists.

A trapped vehicle must not take its neighbours with it: the consensus term
pulls each vehicle toward where its neighbours' slots are shifted to, so one
vehicle held in a cup drags the vehicles that hear it back into the cup (and
those that hear them), none of them held by the filter, so none of them
flagged. With the filter on, `bound_neighbours` takes a trapped neighbour (the
flag travels with its state: VehicleState.trapped, ClockTick.trapped) farther
than NEIGHBOUR_DRAG_M from its own slot (which every vehicle knows: the leader
it hears plus that neighbour's offset) at NEIGHBOUR_DRAG_M from it, in the same
direction: the pull a trapped neighbour exerts is bounded. A neighbour that is
not trapped counts as the paper's law has it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import NamedTuple

from vehicle_sim.core.rotation import Vec3
from vehicle_sim.formation.law import AgentState, LeaderState

HELD_MPS2 = 0.5
"""A tick is held when the filter removed at least this much of the law's
command [m/s^2]."""
TRAP_ERROR_M = 1.5
"""Only a vehicle farther than this from its slot can be trapped [m]."""
DETECT_S = 2.0
"""The monitor's window [s]."""
HELD_SHARE = 0.5
"""Held for at least this share of a window..."""
PROGRESS_M = 0.3
"""...while the slot error did not shrink by this much over it: trapped [m]."""
EXIT_ERROR_M = 0.6
"""Closer than this to the slot: out of the trap [m]."""
REPLAN_S = 3.0
"""An escape path is planned again after this long [s] (the slot moves)."""
REPLAN_MIN_S = 0.5
"""...and never sooner than this, also when the path is used up [s]: a search
that cannot reach the slot leads to the reachable cell nearest it, which may be
where the vehicle already is, and planning again every tick then cost 0.3 s of
CPU per vehicle and tick (a sweep world with 12 vehicles trapped at once ran
for over 25 minutes)."""
ESCAPE_SPEED_MPS = 2.0
"""Speed along the escape path [m/s] (at 3 m/s, vehicles escaping toward each
other found no safe command, and their bodies lagged into zone entries)."""
PREDICT_S = 8.0
"""The escape path leads to where the slot will be this far ahead at most [s]."""
ESCAPE_ACCEL_SHARE = 0.5
"""The escape law uses at most this share of the agent's acceleration limit."""
LOOKAHEAD_M = 0.8
"""The carrot runs this far ahead of the agent along the path [m]."""
NEIGHBOUR_DRAG_M = 1.5
"""A trapped neighbour counts in the consensus at most this far from its own
slot [m] (TRAP_ERROR_M: a vehicle is trapped only beyond it, so the pull does
not jump when the flag is raised)."""


class TrapState(NamedTuple):
    window_t_s: float = 0.0
    """Time the current detection window has run [s]."""
    window_err_m: float = math.inf
    """Slot error when the window began [m]."""
    held_s: float = 0.0
    """Held time within the window [s]."""
    trapped: bool = False
    path_enu_m: tuple[Vec3, ...] = ()
    """Escape waypoints (ENU) while trapped, the first nearest the start; empty
    while trapped: the slot is in sight, straight at it."""
    planned_t_s: float = -math.inf
    reason: str = ""
    """Why no full path was found ("" when it was, or not trapped)."""


NOT_TRAPPED = TrapState()


def update_hold(
    st: TrapState,
    correction_mps2: float,
    slot_error_m: float,
    dt_s: float,
    repelled: bool = False,
) -> TrapState:
    """One tick of the trap monitor (does nothing while trapped): windows of
    DETECT_S; a window ends in a trap when the filter held the vehicle for at
    least HELD_SHARE of it, its slot is farther than TRAP_ERROR_M, and the
    error did not shrink by PROGRESS_M over the window."""
    if st.trapped:
        return st
    start = slot_error_m if st.window_t_s <= 0.0 else st.window_err_m
    held = st.held_s + (dt_s if correction_mps2 >= HELD_MPS2 or repelled else 0.0)
    elapsed = st.window_t_s + dt_s
    if elapsed < DETECT_S - 1e-9:
        return TrapState(elapsed, start, held, False)
    trapped = (
        held >= HELD_SHARE * DETECT_S
        and slot_error_m > TRAP_ERROR_M
        and slot_error_m > start - PROGRESS_M
    )
    return TrapState(0.0, math.inf, 0.0, trapped)


def carrot(
    path: tuple[Vec3, ...], pos: Vec3, lookahead_m: float
) -> tuple[Vec3, tuple[Vec3, ...], float]:
    """The point `lookahead_m` ahead along the path from the path's point nearest
    pos (on its segments, not only its waypoints), the path from the start of
    that segment on (the waypoints passed dropped: one left when pos is past the
    last segment), and the distance still to go: from pos to that nearest
    point and along the path to its end."""
    if not path:
        return pos, path, 0.0
    if len(path) == 1:
        return path[0], path, math.dist(pos, path[0])
    best_k, best_d, best_p = 0, math.inf, path[0]
    for k in range(len(path) - 1):
        q = _nearest_on_segment(path[k], path[k + 1], pos)
        d = math.dist(q, pos)
        if d < best_d:
            best_k, best_d, best_p = k, d, q
    if best_p == path[-1]:
        return path[-1], path[-1:], best_d
    rest = path[best_k:]
    left = best_d + math.dist(best_p, rest[1]) + sum(
        math.dist(a, b) for a, b in itertools.pairwise(rest[1:])
    )
    ahead = lookahead_m
    here = best_p
    for w in rest[1:]:
        seg = math.dist(here, w)
        if seg >= ahead:
            f = ahead / seg
            target = (
                here[0] + f * (w[0] - here[0]),
                here[1] + f * (w[1] - here[1]),
                here[2] + f * (w[2] - here[2]),
            )
            return target, rest, left
        ahead -= seg
        here = w
    return rest[-1], rest, left


def _nearest_on_segment(a: Vec3, b: Vec3, p: Vec3) -> Vec3:
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    n2 = ux * ux + uy * uy + uz * uz
    if n2 <= 0.0:
        return a
    f = ((p[0] - a[0]) * ux + (p[1] - a[1]) * uy + (p[2] - a[2]) * uz) / n2
    if f <= 0.0:
        return a
    if f >= 1.0:
        return b
    return (a[0] + f * ux, a[1] + f * uy, a[2] + f * uz)


def escape_accel(
    pos: Vec3,
    vel: Vec3,
    target: Vec3,
    target_vel: Vec3,
    accel_max_mps2: float,
    left_m: float | None = None,
) -> Vec3:
    """Fly toward `target` at up to ESCAPE_SPEED_MPS (faster by the target's own
    velocity), slowing as the distance still to go (`left_m`, default the
    distance to the target: along a path, what is left of it) shrinks, a
    velocity loop of gain 2/s, limited to ESCAPE_ACCEL_SHARE of accel_max (the
    carrot jumps when a path is planned again; the tracker follows gentler
    turns more closely, and the filter keeps the rest)."""
    dx, dy, dz = target[0] - pos[0], target[1] - pos[1], target[2] - pos[2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    speed = min(ESCAPE_SPEED_MPS, 1.5 * (d if left_m is None else max(d, left_m)))
    k = speed / d if d > 1e-9 else 0.0
    wx, wy, wz = target_vel[0] + k * dx, target_vel[1] + k * dy, target_vel[2] + k * dz
    ux, uy, uz = 2.0 * (wx - vel[0]), 2.0 * (wy - vel[1]), 2.0 * (wz - vel[2])
    n = math.sqrt(ux * ux + uy * uy + uz * uz)
    limit = ESCAPE_ACCEL_SHARE * accel_max_mps2
    if n > limit:
        s = limit / n
        ux, uy, uz = ux * s, uy * s, uz * s
    return (ux, uy, uz)


def bound_neighbours(
    neighbours: Sequence[tuple[float, AgentState, Vec3]],
    leader: LeaderState | None,
    trapped: Sequence[bool],
    max_dev_m: float = NEIGHBOUR_DRAG_M,
) -> Sequence[tuple[float, AgentState, Vec3]]:
    """The neighbours as the consensus takes them with the filter on: a trapped
    one farther than `max_dev_m` from its slot (leader + its offset) is moved
    toward it, to `max_dev_m` away, its velocity's departure from the
    leader's scaled alike (module docstring). Without a leader: unchanged."""
    if leader is None:
        return neighbours
    (x0, y0, z0), (u0, v0, w0) = leader.pos_enu_m, leader.vel_enu_mps
    out = list(neighbours)
    for k, (a_ij, other, off) in enumerate(neighbours):
        if k >= len(trapped) or not trapped[k]:
            continue
        lx, ly, lz = off
        (px, py, pz), (vx, vy, vz) = other
        sx, sy, sz = x0 + lx, y0 + ly, z0 + lz
        dx, dy, dz = px - sx, py - sy, pz - sz
        dev = math.sqrt(dx * dx + dy * dy + dz * dz)
        if dev <= max_dev_m:
            continue
        f = max_dev_m / dev
        out[k] = (
            a_ij,
            AgentState(
                (sx + f * dx, sy + f * dy, sz + f * dz),
                (u0 + f * (vx - u0), v0 + f * (vy - v0), w0 + f * (vz - w0)),
            ),
            off,
        )
    return out
