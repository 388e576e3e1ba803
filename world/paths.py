"""A coarse path around the obstacles, for a vehicle out of a concave trap (pure).

Weighted A* on a grid of `cell_m` cells anchored at the start, over the
obstacles' signed distance at the planning time: a cell is free when its
centre is at least `clearance_m + free_extra_m` from every surface. The search
runs first in the start's horizontal plane (eight neighbours: around a wall or
out of a cup), then, when that does not reach the goal, in 3-D (plus straight
up and down: over it), inside a box around start and goal, never below
`z_min_m`. The signed distance is 1-Lipschitz, so a cell whose neighbour is known to
be d from the surface is at least d - step from it: free space far from every
obstacle costs no distance query at all, and only cells near a surface ask
fcl. When the goal (the slot) cannot be reached within `max_expansions`, or is
enclosed, the path leads to the expanded cell nearest the goal (the reachable
point nearest the slot) and says why.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

from vehicle_sim.core.rotation import Vec3
from world.obstacles import Obstacle


@dataclass(frozen=True)
class PathParams:
    cell_m: float = 0.4
    max_expansions_flat: int = 3000
    """Budget of the horizontal search [cells]."""
    max_expansions: int = 8000
    """Budget of the 3-D search [cells] (2000 left a vehicle behind a wall longer
    than the search box's margin stuck: climbing over it took more)."""
    free_extra_m: float = 0.1
    """A cell is free when its centre is clearance + this from every surface [m]
    (narrow gates stay open; the safety filter, not the path, keeps the distance)."""
    z_min_m: float = 0.6
    """Lowest cell centre [m] (the ground is not an obstacle mesh)."""
    climb_m: float = 3.0
    """How far above the higher of start and goal the search may go [m]."""
    box_margin_m: float = 8.0
    """How far beyond start and goal, horizontally, the search may go [m]."""
    weight: float = 1.5
    """A* heuristic weight (> 1: fewer expansions, paths within 1.5x the shortest)."""


class PathResult(NamedTuple):
    waypoints_enu_m: tuple[Vec3, ...]
    reached: bool
    """The path ends at the goal."""
    reason: str
    """Why not, when it does not."""
    expansions: int


_MOVES = tuple(
    (dx, dy, dz, math.sqrt(dx * dx + dy * dy + dz * dz))
    for dx, dy, dz in (
        (1, 0, 0),
        (-1, 0, 0),
        (0, 1, 0),
        (0, -1, 0),
        (1, 1, 0),
        (1, -1, 0),
        (-1, 1, 0),
        (-1, -1, 0),
        (0, 0, 1),
        (0, 0, -1),
    )
)


def signed_distance_lb(obstacles: Sequence[Obstacle], t_s: float, p: Vec3, need_m: float) -> float:
    """A lower bound of the distance from p to the nearest surface, exact where
    it is below `need_m` (an obstacle whose bounding sphere is farther than that
    contributes its sphere distance, without an fcl query)."""
    best = math.inf
    x, y, z = p
    for ob in obstacles:
        (ox, oy, oz), _ = ob.motion.pose_at(t_s)
        sphere = math.sqrt((x - ox) ** 2 + (y - oy) ** 2 + (z - oz) ** 2) - ob.bounding_radius_m
        if sphere >= need_m:
            best = min(best, sphere)
            continue
        hit = ob.nearest_enu(t_s, x, y, z)
        if hit is not None:
            best = min(best, hit[1])
    return best


def plan_path(
    obstacles: Sequence[Obstacle],
    t_s: float,
    start_enu_m: Vec3,
    goal_enu_m: Vec3,
    clearance_m: float,
    params: PathParams = PathParams(),
) -> PathResult:
    """A path from start toward goal keeping `clearance_m`: first in the
    horizontal plane of the start (cheap: around walls and cups), then, if that
    does not reach the goal, in 3-D (over them). The better of the two when
    neither reaches it (see the module docstring)."""
    flat = _search(obstacles, t_s, start_enu_m, goal_enu_m, clearance_m, params, vertical=False)
    if flat.reached:
        return flat
    full = _search(obstacles, t_s, start_enu_m, goal_enu_m, clearance_m, params, vertical=True)
    if full.reached:
        return full._replace(expansions=flat.expansions + full.expansions)
    best = min(
        (flat, full),
        key=lambda r: math.dist(r.waypoints_enu_m[-1], goal_enu_m) if r.waypoints_enu_m else 1e9,
    )
    return best._replace(expansions=flat.expansions + full.expansions)


def _search(
    obstacles: Sequence[Obstacle],
    t_s: float,
    start_enu_m: Vec3,
    goal_enu_m: Vec3,
    clearance_m: float,
    params: PathParams,
    vertical: bool,
) -> PathResult:
    h = params.cell_m
    sx, sy, sz = start_enu_m
    gx, gy, gz = goal_enu_m
    if not vertical:
        goal_enu_m = (gx, gy, sz)  # the plane's point under or over the goal
        gz = sz
    free_m = clearance_m + params.free_extra_m
    lo_x = min(sx, gx) - params.box_margin_m
    hi_x = max(sx, gx) + params.box_margin_m
    lo_y = min(sy, gy) - params.box_margin_m
    hi_y = max(sy, gy) + params.box_margin_m
    lo_z = max(params.z_min_m, min(sz, gz) - params.climb_m)
    hi_z = max(sz, gz) + params.climb_m
    moves = _MOVES if vertical else _MOVES[:8]
    budget = params.max_expansions if vertical else params.max_expansions_flat

    def where(c: tuple[int, int, int]) -> Vec3:
        return (sx + h * c[0], sy + h * c[1], sz + h * c[2])

    def heuristic(p: Vec3) -> float:
        return math.dist(p, goal_enu_m)

    start = (0, 0, 0)
    lower: dict[tuple[int, int, int], float] = {
        start: signed_distance_lb(obstacles, t_s, start_enu_m, free_m + 2.0 * h)
    }
    # a vehicle the filter holds nearer a surface than free_m (at D, in a
    # corner) would find no free cell next to it: a cell is free when it is at
    # least as clear as the start, so the path never leads nearer a surface
    # than the vehicle already is
    free_m = max(0.0, min(free_m, lower[start]))
    # a goal inside or near a surface: no free cell is nearer to it than its
    # deficit (1-Lipschitz), so the first cell that near it counts as arriving
    goal_sd = signed_distance_lb(obstacles, t_s, goal_enu_m, free_m + 2.0 * h)
    arrive_m = h + max(0.0, free_m - goal_sd)
    cost = {start: 0.0}
    parent: dict[tuple[int, int, int], tuple[int, int, int]] = {}
    heap = [(params.weight * heuristic(start_enu_m), 0, start)]
    counter = 0
    closed: set[tuple[int, int, int]] = set()
    best, best_h = start, heuristic(start_enu_m)
    expansions = 0
    end: tuple[int, int, int] | None = None
    while heap and expansions < budget:
        _, _, c = heapq.heappop(heap)
        if c in closed:
            continue
        closed.add(c)
        expansions += 1
        pc = where(c)
        hc = heuristic(pc)
        if hc < best_h:
            best, best_h = c, hc
        if hc <= arrive_m:
            end = c
            break
        lb_c = lower[c]
        for dx, dy, dz, step in moves:
            n = (c[0] + dx, c[1] + dy, c[2] + dz)
            if n in closed:
                continue
            pn = where(n)
            if not (lo_x <= pn[0] <= hi_x and lo_y <= pn[1] <= hi_y and lo_z <= pn[2] <= hi_z):
                continue
            lb = lower.get(n)
            if lb is None:
                chained = lb_c - step * h
                lb = (
                    chained
                    if chained >= free_m
                    else signed_distance_lb(obstacles, t_s, pn, free_m + 2.0 * h)
                )
                lower[n] = lb
            if lb < free_m:
                continue
            g = cost[c] + step * h
            if g < cost.get(n, math.inf):
                cost[n] = g
                parent[n] = c
                counter += 1
                heapq.heappush(heap, (g + params.weight * heuristic(pn), counter, n))
    reached = end is not None
    last = end if end is not None else best
    cells = [last]
    while cells[-1] in parent:
        cells.append(parent[cells[-1]])
    cells.reverse()
    points = [where(c) for c in cells]
    if reached:
        if arrive_m <= h:
            points.append(goal_enu_m)
        reason = ""
    elif not heap and last == start:
        reason = "no free cell nearer the slot: boxed in"
    elif not heap:
        reason = "slot unreachable (enclosed): heading for the reachable point nearest it"
    else:
        reason = f"no path within {budget} cells: heading for the reachable point nearest the slot"
    return PathResult(tuple(points), reached, reason, expansions)


def in_sight(
    obstacles: Sequence[Obstacle],
    t_s: float,
    a: Vec3,
    b: Vec3,
    clearance_m: float,
    step_m: float = 0.3,
) -> bool:
    """The straight segment a-b keeps `clearance_m` from every surface: sampled at
    most `step_m` apart, and farther apart where the surface is far (the signed
    distance is 1-Lipschitz, so a sample d from it clears d - clearance ahead)."""
    length = math.dist(a, b)
    along = 0.0
    while True:
        f = min(along / length, 1.0) if length > 0.0 else 1.0
        p = (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]))
        d = signed_distance_lb(obstacles, t_s, p, clearance_m + step_m)
        if d < clearance_m:
            return False
        if f >= 1.0:
            return True
        along += max(step_m, d - clearance_m)
