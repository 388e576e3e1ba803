"""Missions flown in Mission mode (pure): the uploaded plan converted to the local ENU
frame, and one control period of its execution moving the autopilot's carrot.

`flight_plan` converts the stored mission items (vehicle_sim.autopilot.mission_items) once
per upload: lat/lon about the fleet's geodetic origin, altitudes AMSL
(GLOBAL(_INT)) or above home (GLOBAL_RELATIVE_ALT(_INT)). `step` advances a `MissionRun`
and returns the carrot's target; the autopilot (vehicle_sim.autopilot.modes) moves the
carrot toward it, so a mission flies through the same reference path as every other mode,
in the in-process runner and in the vehicle process alike.

Items: TAKEOFF climbs (at MPC_Z_V_AUTO_UP) to its altitude; on the ground any other first
position item first climbs to MIS_TAKEOFF_ALT, as PX4 inserts a takeoff. WAYPOINT flies to
its point at the cruise speed (MPC_XY_CRUISE, or DO_CHANGE_SPEED's), is reached within its
acceptance radius p2 (NAV_ACC_RAD when 0/NaN) horizontally and NAV_MC_ALT_RAD vertically,
then holds p1 seconds with yaw p4 (NaN keeps the heading). LOITER_TIME holds p1 s at its
point, LOITER_UNLIM for ever (until the current item is changed). NAV_DELAY holds p1 s
where the vehicle is. DO_CHANGE_SPEED (p2 m/s; -1 keeps, -2 back to the default) and DO_JUMP
(p1 target, p2 repeats, -1 for ever) act at once. RETURN_TO_LAUNCH and LAND end the
mission: the vehicle switches to Return, or flies to the land point (here when lat/lon are
0) and switches to Land; so does the end of the list with MIS_END_ACT 1 (Return) or 2
(Land); MIS_END_ACT 0 (PX4's behaviour) holds at the last point in Mission mode.

`reached` lists the items completed in the last step (MISSION_ITEM_REACHED, in order).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from protocol import frames
from protocol.mavlink import mavlink2
from vehicle_sim.autopilot.mission_items import AMSL_FRAMES, NO_POSITION, Item
from vehicle_sim.core.rotation import Vec3

m = mavlink2

# MISSION_STATE (MISSION_CURRENT.mission_state)
NO_MISSION = int(m.MISSION_STATE_NO_MISSION)
NOT_STARTED = int(m.MISSION_STATE_NOT_STARTED)
ACTIVE = int(m.MISSION_STATE_ACTIVE)
PAUSED = int(m.MISSION_STATE_PAUSED)
COMPLETE = int(m.MISSION_STATE_COMPLETE)

MAX_ITEMS_PER_STEP = 64
"""Instant items (DO_*) executed in one control period at most (a DO_JUMP loop without a
position item cannot stall the tick; it goes on at the next one)."""


class Waypoint(NamedTuple):
    """One mission item, ready to fly."""

    seq: int
    command: int
    pos_enu_m: Vec3 | None
    """Its point; None without one (DO items, NAV_DELAY, RTL)."""
    here_xy: bool
    """TAKEOFF/LAND with lat = lon = 0: at the vehicle's horizontal position."""
    param1: float
    param2: float
    param4: float


class MissionRun(NamedTuple):
    seq: int = 0
    state: int = NO_MISSION
    holding_until_s: float | None = None
    """Reached, holding there until this time (inf: loiter for ever)."""
    climbing: bool = False
    """The takeoff PX4 inserts before a first item flown from the ground."""
    jumps: tuple[int, ...] = ()
    """Per item: DO_JUMP repeats left (-1 for ever), filled at the start."""
    reached: tuple[int, ...] = ()


def flight_plan(
    items: Sequence[Item], origin: frames.Home, home_enu_m: Vec3
) -> tuple[Waypoint, ...]:
    """The mission items in the local ENU frame."""
    home_amsl = frames.enu_to_geodetic(origin, home_enu_m)[2]
    out = []
    for it in items:
        pos: Vec3 | None = None
        here = it.x == 0 and it.y == 0 and it.command in (m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LAND)
        if it.command not in NO_POSITION:
            alt = it.z if it.frame in AMSL_FRAMES else home_amsl + it.z
            if not math.isfinite(alt):
                alt = home_amsl
            lat, lon = (origin.lat_deg, origin.lon_deg) if here else (it.x * 1e-7, it.y * 1e-7)
            pos = frames.geodetic_to_enu(origin, lat, lon, alt)
        out.append(Waypoint(it.seq, it.command, pos, here, it.param1, it.param2, it.param4))
    return tuple(out)


def start(plan: Sequence[Waypoint], run: MissionRun) -> MissionRun:
    """The run a new plan starts with (item 0, not started), or NO_MISSION."""
    if not plan:
        return MissionRun()
    jumps = tuple(int(w.param2) if w.command == m.MAV_CMD_DO_JUMP else 0 for w in plan)
    return MissionRun(0, NOT_STARTED, jumps=jumps)


def set_current(plan: Sequence[Waypoint], run: MissionRun, seq: int, reset: bool) -> MissionRun:
    """DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT: go on from `seq` (-1: the current);
    `reset` also refills the jump counters. A completed mission is ready again."""
    seq = run.seq if seq < 0 else seq
    fresh = start(plan, run)
    jumps = fresh.jumps if reset or not run.jumps else run.jumps
    state = run.state
    if state in (COMPLETE, NO_MISSION):
        state = NOT_STARTED
    return MissionRun(seq, state, None, False, jumps, ())


class Target(NamedTuple):
    pos_enu_m: Vec3
    climb_only: bool
    """A vertical climb (takeoff speed) rather than a cruise."""
    yaw_rad: float | None
    then: str | None
    """"rtl" or "land": the mission hands over to that mode."""


class FlightLimits(NamedTuple):
    """What step needs of the autopilot's parameters."""

    takeoff_alt_m: float
    acceptance_m: float
    alt_acceptance_m: float
    end_action: int


def _yaw(w: Waypoint) -> float | None:
    if not math.isfinite(w.param4):
        return None
    return frames.heading_ned_to_yaw_enu(math.radians(w.param4))


def step(
    plan: Sequence[Waypoint],
    run: MissionRun,
    pos_enu_m: Vec3,
    landed: bool,
    home_enu_m: Vec3,
    held_enu_m: Vec3,
    t_s: float,
    lim: FlightLimits,
    speed_mps: float | None,
) -> tuple[MissionRun, Target, float | None]:
    """One control period in Mission mode: the run after it, the carrot's target, and the
    cruise speed in force (DO_CHANGE_SPEED; None: MPC_XY_CRUISE). `held_enu_m` is where
    the vehicle holds when there is nothing to fly (the carrot's current target)."""
    reached: list[int] = []
    if not plan or run.state == COMPLETE:
        return run._replace(reached=()), Target(held_enu_m, False, None, None), speed_mps
    run = run._replace(state=ACTIVE, reached=())
    jumps = list(run.jumps) or [0] * len(plan)
    for _ in range(MAX_ITEMS_PER_STEP):
        if run.seq >= len(plan):
            return _end(run, reached, held_enu_m, lim, speed_mps)
        w = plan[run.seq]
        cmd = w.command
        if cmd == m.MAV_CMD_DO_CHANGE_SPEED:
            if w.param2 > 0.0:
                speed_mps = w.param2
            elif w.param2 == -2.0:
                speed_mps = None
        elif cmd == m.MAV_CMD_DO_JUMP:
            left = jumps[run.seq]
            if left != 0:
                if left > 0:
                    jumps[run.seq] = left - 1
                run = run._replace(seq=int(w.param1), holding_until_s=None, jumps=tuple(jumps))
                continue
        else:
            run, target, done = _fly(w, run, pos_enu_m, landed, home_enu_m, held_enu_m, t_s, lim)
            if not done:
                run = run._replace(jumps=tuple(jumps), reached=tuple(reached))
                return run, target, speed_mps
            if target.then is not None:
                reached.append(w.seq)
                run = run._replace(seq=run.seq + 1, state=COMPLETE, reached=tuple(reached))
                return run, target, speed_mps
        reached.append(w.seq)
        run = run._replace(seq=run.seq + 1, holding_until_s=None, climbing=False)
    run = run._replace(jumps=tuple(jumps), reached=tuple(reached))
    return run, Target(held_enu_m, False, None, None), speed_mps


def _end(
    run: MissionRun, reached: list[int], held: Vec3, lim: FlightLimits, speed: float | None
) -> tuple[MissionRun, Target, float | None]:
    then = {1: "rtl", 2: "land"}.get(lim.end_action)
    run = run._replace(seq=run.seq, state=COMPLETE, reached=tuple(reached))
    return run, Target(held, False, None, then), speed


def _fly(
    w: Waypoint,
    run: MissionRun,
    pos: Vec3,
    landed: bool,
    home: Vec3,
    held: Vec3,
    t_s: float,
    lim: FlightLimits,
) -> tuple[MissionRun, Target, bool]:
    """A position item (or NAV_DELAY / RTL): its target, and whether it is done."""
    cmd = w.command
    if cmd == m.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return run, Target(held, False, None, "rtl"), True
    if cmd == m.MAV_CMD_NAV_DELAY:
        return _hold(run, Target(held, False, None, None), t_s, max(w.param1, 0.0))
    assert w.pos_enu_m is not None
    x, y, z = w.pos_enu_m
    if w.here_xy:
        x, y = pos[0], pos[1]
    if cmd == m.MAV_CMD_NAV_TAKEOFF:
        target = Target((pos[0], pos[1], z) if w.here_xy else (x, y, z), True, None, None)
        done = abs(pos[2] - z) < lim.alt_acceptance_m * 0.25 and not landed
        return run, target, done
    if landed or run.climbing:  # PX4 inserts a takeoff before flying from the ground
        climb_z = home[2] + lim.takeoff_alt_m
        if pos[2] < climb_z - lim.alt_acceptance_m * 0.25 or landed:
            return (
                run._replace(climbing=True),
                Target((pos[0], pos[1], climb_z), True, None, None),
                False,
            )
        run = run._replace(climbing=False)
    if cmd == m.MAV_CMD_NAV_LAND:
        target = Target((x, y, pos[2]), False, None, None)
        near = math.hypot(pos[0] - x, pos[1] - y) < lim.acceptance_m
        return run, target._replace(then="land" if near else None), near
    target = Target((x, y, z), False, _yaw(w), None)
    if run.holding_until_s is None:
        radius = w.param2 if cmd == m.MAV_CMD_NAV_WAYPOINT and w.param2 > 0.0 else lim.acceptance_m
        inside = (
            math.hypot(pos[0] - x, pos[1] - y) < radius and abs(pos[2] - z) < lim.alt_acceptance_m
        )
        if not inside:
            return run, target, False
    if cmd == m.MAV_CMD_NAV_LOITER_UNLIM:
        return _hold(run, target, t_s, math.inf)
    hold = w.param1 if math.isfinite(w.param1) and w.param1 > 0.0 else 0.0
    return _hold(run, target, t_s, hold)


def _hold(
    run: MissionRun, target: Target, t_s: float, hold_s: float
) -> tuple[MissionRun, Target, bool]:
    until = run.holding_until_s
    if until is None:
        until = t_s + hold_s
        run = run._replace(holding_until_s=until)
    return run, target, t_s >= until
