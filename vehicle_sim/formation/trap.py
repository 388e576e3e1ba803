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
"""

from __future__ import annotations

import math
from typing import NamedTuple

from vehicle_sim.core.rotation import Vec3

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
ESCAPE_SPEED_MPS = 3.0
"""Speed along the escape path."""
PREDICT_S = 8.0
"""The escape path leads to where the slot will be this far ahead at most [s]."""
ESCAPE_ACCEL_SHARE = 0.5
"""The escape law uses at most this share of the agent's acceleration limit."""
LOOKAHEAD_M = 0.8
"""The carrot runs this far ahead of the agent along the path [m]."""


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


def carrot(path: tuple[Vec3, ...], pos: Vec3, lookahead_m: float) -> tuple[Vec3, tuple[Vec3, ...]]:
    """The point `lookahead_m` ahead along the path from its point nearest pos,
    and the path with the waypoints already passed dropped."""
    if not path:
        return pos, path
    best_k, best_d = 0, math.inf
    for k, w in enumerate(path):
        d = math.dist(w, pos)
        if d < best_d:
            best_k, best_d = k, d
    rest = path[best_k:]
    left = lookahead_m
    here = rest[0]
    for w in rest[1:]:
        seg = math.dist(here, w)
        if seg >= left:
            f = left / seg
            return (
                here[0] + f * (w[0] - here[0]),
                here[1] + f * (w[1] - here[1]),
                here[2] + f * (w[2] - here[2]),
            ), rest
        left -= seg
        here = w
    return rest[-1], rest


def escape_accel(
    pos: Vec3, vel: Vec3, target: Vec3, target_vel: Vec3, accel_max_mps2: float
) -> Vec3:
    """Fly toward `target` at up to ESCAPE_SPEED_MPS (faster by the target's own
    velocity), a velocity loop of gain 2/s, limited to ESCAPE_ACCEL_SHARE of
    accel_max (the carrot jumps when a path is planned again; the tracker
    follows gentler turns more closely, and the filter keeps the rest)."""
    dx, dy, dz = target[0] - pos[0], target[1] - pos[1], target[2] - pos[2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    speed = min(ESCAPE_SPEED_MPS, 1.5 * d)
    k = speed / d if d > 1e-9 else 0.0
    wx, wy, wz = target_vel[0] + k * dx, target_vel[1] + k * dy, target_vel[2] + k * dz
    ux, uy, uz = 2.0 * (wx - vel[0]), 2.0 * (wy - vel[1]), 2.0 * (wz - vel[2])
    n = math.sqrt(ux * ux + uy * uy + uz * uz)
    limit = ESCAPE_ACCEL_SHARE * accel_max_mps2
    if n > limit:
        s = limit / n
        ux, uy, uz = ux * s, uy * s, uz * s
    return (ux, uy, uz)
