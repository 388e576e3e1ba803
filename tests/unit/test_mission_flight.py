"""Missions flown in Mission mode (vehicle_sim.autopilot.mission through the autopilot's
carrot and the real tracker and physics, time injected): items reached in order, hold
times, DO_CHANGE_SPEED, DO_JUMP, pause and resume, the end action, Return to the nearest
rally point, the refusals."""

from __future__ import annotations

import math
from dataclasses import replace

from test_autopilot import AP, DT, P, Sim

from protocol import frames
from protocol.mavlink import mavlink2
from vehicle_sim.autopilot import mission
from vehicle_sim.autopilot.mission_items import MISSION, Item
from vehicle_sim.autopilot.modes import (
    AutopilotParams,
    Mode,
    Result,
    arm,
    motors_idle,
    reference,
    return_point,
    set_mode,
    set_plan,
    update,
)
from vehicle_sim.core.vehicle import control_tick

m = mavlink2
HOME = frames.Home()


def _item(
    seq: int,
    cmd: int,
    east: float = 0.0,
    north: float = 0.0,
    z: float = 3.0,
    p1: float = 0.0,
    p2: float = 0.0,
) -> Item:
    lat, lon, _ = frames.enu_to_geodetic(HOME, (east, north, 0.0))
    frame = (
        m.MAV_FRAME_MISSION
        if cmd in (m.MAV_CMD_DO_CHANGE_SPEED, m.MAV_CMD_DO_JUMP)
        else m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    )
    return Item(
        seq, frame, cmd, 0, 1, p1, p2, 0.0, math.nan, round(lat * 1e7), round(lon * 1e7), z, MISSION
    )


def _flying(items: list[Item]) -> tuple[Sim, list[int]]:
    s = Sim()
    plan = mission.flight_plan(items, HOME, s.ap.home_enu_m)
    s.ap = set_plan(s.ap, s.body, plan)
    s.ap, r = arm(s.ap, s.body, True, False)
    assert r is Result.ACCEPTED
    s.ap, r = set_mode(s.ap, s.body, Mode.MISSION, s.t, AP)
    assert r is Result.ACCEPTED
    return s, []


def _run(s: Sim, seconds: float, ap: AutopilotParams, on_tick) -> None:
    """Sim.run with other autopilot parameters."""
    for _ in range(round(seconds / DT)):
        on_tick(s)
        s.ap = update(s.ap, s.body, s.t, DT, ap)
        ref = reference(s.ap, s.body, ap)
        s.vs = control_tick(s.vs, ref, s.t, P, idle=motors_idle(s.ap, s.body))
        s.t += DT


def _collect(reached: list[int]):
    def on_tick(s: Sim) -> None:
        reached.extend(s.ap.mission.reached)

    return on_tick


def test_takeoff_waypoints_speed_and_land_in_order():
    wp = m.MAV_CMD_NAV_WAYPOINT
    items = [
        _item(0, m.MAV_CMD_NAV_TAKEOFF, z=3.0),
        _item(1, wp, 4.0, 0.0, p2=0.3),
        _item(2, m.MAV_CMD_DO_CHANGE_SPEED, p1=1.0, p2=1.0),
        _item(3, wp, 4.0, 4.0, p1=2.0, p2=0.3),
        _item(4, m.MAV_CMD_NAV_LAND, 4.0, 4.0, z=0.0),
    ]
    s, reached = _flying(items)
    s.run(40.0, _collect(reached))
    assert reached == [0, 1, 2, 3, 4]
    assert s.ap.mission.state == mission.COMPLETE and s.ap.speed_mps is None  # disarmed: reset
    assert s.body.landed and not s.ap.armed
    assert math.dist(s.body.pos_enu_m[:2], (4.0, 4.0)) < 0.4


def test_pause_holds_and_mission_resumes_at_the_current_item():
    items = [_item(0, m.MAV_CMD_NAV_TAKEOFF), _item(1, m.MAV_CMD_NAV_WAYPOINT, 8.0, 0.0, p2=0.3)]
    s, reached = _flying(items)
    s.run(6.0, _collect(reached))
    s.run(1.0, _collect(reached))
    assert reached == [0] and s.ap.mission.seq == 1
    s.ap, r = set_mode(s.ap, s.body, Mode.HOLD, s.t, AP)
    assert r is Result.ACCEPTED
    paused_at = s.body.pos_enu_m
    s.run(3.0)
    assert math.dist(s.body.pos_enu_m, paused_at) < 0.5 and s.ap.mission.seq == 1
    s.ap, r = set_mode(s.ap, s.body, Mode.MISSION, s.t, AP)
    assert r is Result.ACCEPTED
    s.run(10.0, _collect(reached))
    assert reached == [0, 1] and math.dist(s.body.pos_enu_m[:2], (8.0, 0.0)) < 0.5
    assert s.ap.mode is Mode.MISSION and s.ap.mission.state == mission.COMPLETE  # MIS_END_ACT 0


def test_do_jump_repeats_and_end_action_return():
    items = [
        _item(0, m.MAV_CMD_NAV_TAKEOFF),
        _item(1, m.MAV_CMD_NAV_WAYPOINT, 2.0, 0.0, p2=0.3),
        _item(2, m.MAV_CMD_NAV_WAYPOINT, 0.0, 2.0, p2=0.3),
        _item(3, m.MAV_CMD_DO_JUMP, p1=1.0, p2=1.0),
    ]
    s = Sim()
    ap = replace(AP, mission_end_action=1)
    s.ap = set_plan(s.ap, s.body, mission.flight_plan(items, HOME, s.ap.home_enu_m))
    s.ap, _ = arm(s.ap, s.body, True, False)
    s.ap, _ = set_mode(s.ap, s.body, Mode.MISSION, s.t, ap)
    reached: list[int] = []
    _run(s, 40.0, ap, _collect(reached))
    assert reached == [0, 1, 2, 1, 2, 3]
    assert s.ap.mode in (Mode.RTL, Mode.LAND, Mode.HOLD)


def test_mission_needs_a_plan_and_return_picks_the_nearest_rally_point():
    s = Sim()
    s.ap, _ = arm(s.ap, s.body, True, False)
    _, r = set_mode(s.ap, s.body, Mode.MISSION, s.t, AP)
    assert r is Result.TEMPORARILY_REJECTED
    ap = s.ap._replace(rally_enu_m=((10.0, 0.0, 0.0), (-3.0, 2.0, 0.0)))
    assert return_point(ap, (-2.0, 2.0, 5.0)) == (-3.0, 2.0, 0.0)
    assert return_point(ap, (1.0, 2.0, 5.0)) == ap.home_enu_m  # home (1, 2) is nearest
