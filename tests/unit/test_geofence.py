"""The geofence (issue 17 item 3): the geometry on the local ENU frame, the breach rule in
every mode (vehicle_sim.autopilot.guards through vehicle_sim.onboard.vehicle_tick), what
follows a breach as PX4 does it (once per breach, a mode change takes over, a Return
breach while returning only warns), its STATUSTEXT, the SYS_STATUS bits, the refusals
(a reposition outside the fence, a fence with home outside), and property tests: any
fence and flight, a breach is reported once per excursion, and a vehicle with the action
Hold, Return or Land stops within its braking distance of the fence."""

from __future__ import annotations

import functools
import itertools
import math
import random

from flight import DT, HOME, Flight, fence_item, fence_of, polygon_items, regular_polygon
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_mission_protocol import Client

from protocol import frames
from protocol.mavlink import mavlink2
from vehicle_sim.autopilot import commands, events, geofence, guards, telemetry
from vehicle_sim.autopilot.geofence import BREACH_ALTITUDE, BREACH_DISTANCE, BREACH_FENCE
from vehicle_sim.autopilot.mission_items import FENCE
from vehicle_sim.autopilot.mission_protocol import MissionServer
from vehicle_sim.autopilot.modes import (
    AutopilotParams,
    Mode,
    OffboardSetpoint,
    arm,
    initial_autopilot,
    offboard_setpoint,
    set_mode,
    takeoff,
)
from vehicle_sim.core import battery
from vehicle_sim.core.dynamics import landed_state
from vehicle_sim.formation.law import LeaderState
from vehicle_sim.onboard import FormationInputs

m = mavlink2
INC_POLY = m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
EXC_POLY = m.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
INC_CIRCLE = m.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
EXC_CIRCLE = m.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
SQUARE = [(-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (-5.0, 5.0)]


# --------------------------------------------------------------- geometry


def test_polygon_inside_outside_edges_and_a_concave_notch():
    sq = geofence.polygon(SQUARE)
    assert geofence.inside_polygon(sq, 0.0, 0.0)
    assert geofence.inside_polygon(sq, 5.0, 0.0) and geofence.inside_polygon(sq, 5.0, 5.0)
    assert not geofence.inside_polygon(sq, 5.01, 0.0) and not geofence.inside_polygon(sq, 0, -6)
    ell = geofence.polygon([(0, 0), (6, 0), (6, 2), (2, 2), (2, 6), (0, 6)])  # an L
    assert geofence.inside_polygon(ell, 1.0, 5.0) and geofence.inside_polygon(ell, 5.0, 1.0)
    assert not geofence.inside_polygon(ell, 4.0, 4.0)  # the notch
    assert not geofence.inside_polygon(ell, -0.1, 3.0)


def test_inclusions_are_a_union_exclusions_cut_holes_and_limits_are_about_home():
    fence = fence_of(
        [
            *polygon_items(INC_POLY, SQUARE),
            fence_item(4, INC_CIRCLE, 10.0, 0.0, 3.0),  # a second inclusion east
            *polygon_items(EXC_POLY, [(1, 1), (3, 1), (3, 3), (1, 3)], 5),
            fence_item(9, EXC_CIRCLE, -3.0, -3.0, 1.0),
        ]
    )
    assert len(fence.include_polygons) == 1 and len(fence.exclude_polygons) == 1
    home = (0.0, 0.0, 0.0)
    assert geofence.breach(fence, (0.0, 0.0, 2.0), home, 0.0, 0.0) == 0
    assert geofence.breach(fence, (12.0, 0.0, 2.0), home, 0.0, 0.0) == 0  # in the circle
    assert geofence.breach(fence, (7.5, 4.0, 2.0), home, 0.0, 0.0) == BREACH_FENCE
    assert geofence.breach(fence, (2.0, 2.0, 2.0), home, 0.0, 0.0) == BREACH_FENCE  # hole
    assert geofence.breach(fence, (-3.2, -3.2, 2.0), home, 0.0, 0.0) == BREACH_FENCE
    got = geofence.breach(fence, (4.0, 0.0, 9.0), home, 3.0, 8.0)
    assert got == BREACH_DISTANCE | BREACH_ALTITUDE
    assert geofence.breach(geofence.Fence(), (40.0, 0.0, 90.0), home, 0.0, 0.0) == 0  # off


def test_fence_items_convert_through_the_geodetic_frame_to_centimetres():
    far = frames.Home(-33.85, 151.2, 20.0)  # another hemisphere
    pts = [(-40.0, -25.0), (60.0, -25.0), (60.0, 35.0), (-40.0, 35.0)]
    items = []
    for i, (e, n) in enumerate(pts):
        lat, lon, _ = frames.enu_to_geodetic(far, (e, n, 0.0))
        items.append(fence_item(i, INC_POLY, 0, 0, 4)._replace(x=round(lat * 1e7), y=round(lon * 1e7)))
    fence = geofence.fence_from_items(items, far)
    for (e, n), (x, y) in zip(pts, fence.include_polygons[0].vertices_enu_m, strict=True):
        assert math.hypot(e - x, n - y) < 0.02


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-50, 50), st.floats(-50, 50), st.floats(1.0, 30.0), st.integers(3, 12),
    st.floats(0, 2 * math.pi), st.floats(-80, 80), st.floats(-80, 80),
)  # fmt: skip
def test_convex_polygon_membership_agrees_with_its_half_planes(cx, cy, r, n, turn, x, y):
    """Even-odd ray casting against an independent rule: a point is inside a convex
    counter-clockwise polygon iff it is left of (or on) every edge."""
    pts = regular_polygon((cx, cy), r, n, turn)
    poly = geofence.polygon(pts)
    left = [
        (bx - ax) * (y - ay) - (by - ay) * (x - ax)
        for (ax, ay), (bx, by) in zip(pts, pts[1:] + pts[:1], strict=True)
    ]
    if min(abs(v) for v in left) < 1e-6 * r * r:
        return  # on an edge to rounding: either answer is right
    assert geofence.inside_polygon(poly, x, y) == all(v > 0 for v in left)


def _winding(pts, x, y) -> int:
    """The winding number of a closed polygon about (x, y), summed turning angles: an
    independent rule (for a simple polygon, inside iff not 0)."""
    total = 0.0
    for (ax, ay), (bx, by) in zip(pts, pts[1:] + pts[:1], strict=True):
        a = math.atan2(ay - y, ax - x)
        b = math.atan2(by - y, bx - x)
        total += math.remainder(b - a, 2 * math.pi)
    return round(total / (2 * math.pi))


def _edge_distance(pts, x, y) -> float:
    best = math.inf
    for (ax, ay), (bx, by) in zip(pts, pts[1:] + pts[:1], strict=True):
        dx, dy = bx - ax, by - ay
        t = max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy or 1.0)))
        best = min(best, math.hypot(x - ax - t * dx, y - ay - t * dy))
    return best


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0, 2 * math.pi), st.floats(0.5, 20.0)), min_size=3, max_size=16),
    st.floats(-25, 25),
    st.floats(-25, 25),
)
def test_concave_polygon_membership_agrees_with_the_winding_number(rays, x, y):
    """Star-shaped (so simple, mostly concave) polygons from random angles and radii."""
    rays = sorted(rays)
    if any(b[0] - a[0] < 1e-3 for a, b in itertools.pairwise(rays)):
        return  # two vertices on one ray: not a simple polygon
    pts = [(r * math.cos(a), r * math.sin(a)) for a, r in rays]
    if _edge_distance(pts, x, y) < 1e-6:
        return  # on an edge to rounding
    assert geofence.inside_polygon(geofence.polygon(pts), x, y) == (_winding(pts, x, y) != 0)


# --------------------------------------------------------------- the rule


def _flying(action: int, fence_items=SQUARE, **params) -> Flight:
    f = Flight(AutopilotParams(fence_action=action, **params))
    f.ap = f.ap._replace(fence=fence_of(polygon_items(INC_POLY, fence_items)))
    f.hover()
    return f


def _goto(f: Flight, target) -> None:
    """Hold at a target (DO_REPOSITION without its checks)."""
    f.ap = f.ap._replace(mode=Mode.HOLD, target_enu_m=target)


def _offboard_velocity(f: Flight, vel) -> None:
    def stream(fl: Flight) -> None:
        fl.ap = offboard_setpoint(fl.ap, OffboardSetpoint(None, vel, None, fl.t))

    stream(f)
    f.ap, _ = set_mode(f.ap, f.body, Mode.OFFBOARD, f.t, f.p)
    return stream


def test_hold_breach_stops_the_vehicle_and_acts_once_until_it_is_back_inside():
    f = _flying(guards.HOLD)
    assert f.ap.fence_watch.enabled and f.ap.fence_watch.breaches == 0
    _goto(f, (9.0, 0.0, 3.0))
    f.run(8.0)
    w = f.ap.fence_watch
    assert f.ap.mode is Mode.HOLD and w.breaches == 1 and w.action == guards.HOLD
    assert w.breached == BREACH_FENCE and w.acted
    assert 4.9 < f.pos[0] < 6.5, f.pos  # stopped about the edge, not at the target
    f.run(5.0)  # hovering on the boundary: latched, no breach after breach
    assert f.ap.fence_watch.breaches == 1 and f.ap.fence_watch.breached == BREACH_FENCE
    _goto(f, (7.0, 0.0, 3.0))  # the operator takes over, farther out: no repeat
    f.run(4.0)
    assert f.ap.mode is Mode.HOLD and f.ap.fence_watch.breaches == 1 and f.pos[0] > 6.5
    f.ap, _ = set_mode(f.ap, f.body, Mode.POSITION, f.t, f.p)
    f.run(1.0)
    assert f.ap.fence_watch.breaches == 1
    _goto(f, (0.0, 0.0, 3.0))
    f.run(5.0)
    assert f.ap.fence_watch.breached == 0 and not f.ap.fence_watch.acted
    _goto(f, (0.0, -9.0, 3.0))  # out again: a new breach
    f.run(8.0)
    assert f.ap.fence_watch.breaches == 2 and f.ap.mode is Mode.HOLD


def test_return_and_land_actions_and_what_a_breach_does_while_returning():
    f = _flying(guards.RETURN)
    _goto(f, (9.0, 0.0, 3.0))
    f.run(4.0)
    assert f.ap.mode is Mode.RTL and f.ap.fence_watch.action == guards.RETURN
    f.run(25.0)
    assert f.body.landed and math.hypot(*f.pos[:2]) < 0.3  # home
    f = _flying(guards.LAND)
    _goto(f, (0.0, 9.0, 3.0))
    f.run(4.0)
    assert f.ap.mode is Mode.LAND and f.ap.fence_watch.action == guards.LAND
    f.run(10.0)
    assert f.body.landed and 5.0 < f.pos[1] < 6.5

    # Return breach while already returning: a warning, the return goes on (PX4)
    f = _flying(guards.RETURN)
    f.ap = f.ap._replace(rally_enu_m=((8.0, 0.0, 0.0),))  # a rally point outside the fence
    _goto(f, (4.5, 0.0, 3.0))
    f.run(4.0)
    f.ap, _ = set_mode(f.ap, f.body, Mode.RTL, f.t, f.p)
    f.run(12.0)
    assert f.ap.fence_watch.breaches == 1 and f.ap.fence_watch.action == guards.WARN
    assert f.ap.mode in (Mode.RTL, Mode.LAND) and f.pos[0] > 7.0  # to the rally point
    # a Hold breach interrupts a return
    f = _flying(guards.HOLD)
    f.ap = f.ap._replace(rally_enu_m=((8.0, 0.0, 0.0),))
    _goto(f, (4.5, 0.0, 3.0))
    f.run(4.0)
    f.ap, _ = set_mode(f.ap, f.body, Mode.RTL, f.t, f.p)
    f.run(12.0)
    assert f.ap.mode is Mode.HOLD and f.ap.fence_watch.action == guards.HOLD
    assert f.pos[0] < 7.0


def test_offboard_and_formation_flight_are_fenced_too():
    f = _flying(guards.HOLD)
    stream = _offboard_velocity(f, (0.0, 1.5, 0.0))
    f.run(10.0, stream)
    assert f.ap.mode is Mode.HOLD and f.ap.fence_watch.breaches == 1 and f.pos[1] < 6.5

    f = _flying(guards.HOLD)
    f.ap = f.ap._replace(mode=Mode.FORMATION)

    def leader(fl: Flight) -> FormationInputs:  # a leader flying east at 1 m/s
        lead = LeaderState((fl.t - 10.0, 0.0, 3.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        return FormationInputs((0.0, 0.0, 0.0), lead, 1.0, [], [])

    f.run(20.0, inputs=leader)
    assert f.ap.mode is Mode.HOLD and f.ap.fence_watch.breaches == 1
    assert 5.0 < f.pos[0] < 6.0


def test_distance_and_altitude_limits_and_the_return_altitude_under_the_ceiling():
    f = Flight(AutopilotParams(fence_action=guards.HOLD, fence_max_ver_m=4.0))
    f.hover()
    _goto(f, (0.0, 0.0, 6.0))
    f.run(5.0)
    w = f.ap.fence_watch
    assert w.breaches == 1 and w.breached == BREACH_ALTITUDE and f.pos[2] < 4.5
    f = Flight(AutopilotParams(fence_action=guards.RETURN, fence_max_hor_m=4.0, rtl_alt_m=10.0))
    f.hover()
    _goto(f, (6.0, 0.0, 3.0))
    f.run(3.0)
    assert f.ap.mode is Mode.RTL and f.ap.fence_watch.breached == BREACH_DISTANCE
    f = Flight(AutopilotParams(fence_max_ver_m=4.0, rtl_alt_m=10.0))
    f.hover(2.0)
    f.ap, _ = set_mode(f.ap, f.body, Mode.RTL, f.t, f.p)
    assert f.ap.target_enu_m[2] == 3.5  # RTL_RETURN_ALT capped 0.5 m under GF_MAX_VER_DIST
    f.run(30.0)
    assert f.ap.fence_watch.breaches == 0 and f.body.landed


def test_warn_and_none_actions_keep_the_mode_and_the_breach_text_is_sent_once():
    f = _flying(guards.WARN)
    _goto(f, (9.0, 0.0, 3.0))
    texts: list[str] = []

    def watch(fl: Flight, before=[None]) -> None:  # noqa: B006 (the previous state)
        if before[0] is not None and events.changed(before[0], fl.ap, False, False):
            texts.extend(e.text for e in events.transition(before[0], fl.ap, False, False, False))
        before[0] = fl.ap

    f.run(8.0, watch)
    assert f.ap.mode is Mode.HOLD and math.dist(f.pos, (9.0, 0.0, 3.0)) < 0.2  # went on
    assert texts == ["Geofence breached (fence)"]
    f = _flying(guards.NONE)
    _goto(f, (9.0, 0.0, 3.0))
    texts.clear()
    f.run(8.0, watch)
    assert f.ap.fence_watch.breaches == 1 and texts == []  # GF_ACTION 0: nothing said


def test_breach_event_names_the_reason_and_the_mode_with_a_critical_severity():
    before = initial_autopilot(landed_state((0.0, 0.0, 0.0)))._replace(armed=True)
    after = before._replace(
        mode=Mode.RTL,
        fence_watch=geofence.FenceWatch(True, BREACH_DISTANCE, True, guards.RETURN, 1),
    )
    evs = events.transition(before, after, False, False, False)
    assert [(e.severity, e.text) for e in evs] == [
        (events.Severity.CRITICAL, "Geofence breached (max distance): Return")
    ]


def test_a_disarmed_vehicle_outside_acts_once_it_flies():
    f = Flight(AutopilotParams(fence_action=guards.HOLD), start=(8.0, 0.0, 0.0))
    f.ap = f.ap._replace(fence=fence_of(polygon_items(INC_POLY, SQUARE)))
    f.run(0.5)
    w = f.ap.fence_watch
    assert w.breached == BREACH_FENCE and w.breaches == 0 and not w.acted
    f.ap, _ = arm(f.ap, f.body, True, False)
    f.ap, _ = takeoff(f.ap, f.body, f.p, 3.0)
    f.run(3.0)
    assert f.ap.fence_watch.breaches == 1 and f.ap.mode is Mode.HOLD and f.pos[2] < 2.0


def test_sys_status_geofence_bits():
    f = Flight()
    bp = battery.BatteryParams()
    bat = battery.initial_battery(bp)
    bit = m.MAV_SYS_STATUS_GEOFENCE
    ss = telemetry.sys_status(f.ap, f.body, bat, bp)
    assert not ss.onboard_control_sensors_present & bit
    f = _flying(guards.HOLD)
    ss = telemetry.sys_status(f.ap, f.body, bat, bp)
    present, enabled, health = (
        ss.onboard_control_sensors_present, ss.onboard_control_sensors_enabled,
        ss.onboard_control_sensors_health,
    )  # fmt: skip
    assert present & bit and enabled & bit and health & bit
    _goto(f, (9.0, 0.0, 3.0))
    f.run(6.0)
    ss = telemetry.sys_status(f.ap, f.body, bat, bp)
    assert ss.onboard_control_sensors_present & bit and not ss.onboard_control_sensors_health & bit


def test_a_reposition_outside_the_fence_is_denied_inside_accepted():
    f = _flying(guards.HOLD)
    view = commands.VehicleView(f.ap, f.body, f.t, f.p, False, HOME, telemetry.MESSAGE_IDS)

    def repos(east: float, north: float) -> int:
        lat, lon, _ = frames.enu_to_geodetic(HOME, (east, north, 0.0))
        c = commands.CommandIn(m.MAV_CMD_DO_REPOSITION, (-1, 0, 0, math.nan), lat, lon, math.nan, None)
        return commands.execute(c, view).result

    assert repos(3.0, 3.0) == m.MAV_RESULT_ACCEPTED
    assert repos(9.0, 0.0) == m.MAV_RESULT_DENIED
    view = view._replace(ap_params=AutopilotParams(fence_action=guards.WARN))
    assert repos(9.0, 0.0) == m.MAV_RESULT_ACCEPTED  # a warning-only fence lets it go


def test_a_fence_leaving_home_outside_is_refused_with_mission_error():
    server = MissionServer()
    server.fence_refusal = lambda items: (
        None if geofence.inside_fence(fence_of(list(items)), 0.0, 0.0) else "home outside"
    )
    client = Client(server, (0, 255, 190))

    def upload(pts):
        msgs = [
            m.MAVLink_mission_item_int_message(1, 1, *it[:12], it.mission_type)
            for it in polygon_items(INC_POLY, pts)
        ]
        return client.upload(msgs, FENCE)

    ack = upload([(10.0, 10.0), (20.0, 10.0), (20.0, 20.0)])
    assert ack.type == m.MAV_MISSION_ERROR and server.plans[FENCE] == ()
    assert server.notices[-1] == "Fence refused: home outside"
    ack = upload(SQUARE)
    assert ack.type == m.MAV_MISSION_ACCEPTED and len(server.plans[FENCE]) == 4


# --------------------------------------------------------------- properties


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(guards.FENCE_ACTIONS))
def test_any_walk_is_reported_once_per_excursion(seed: int, action: int):
    """Positions from a random walk (fed directly, the fence logic alone; each step is an
    operator's reposition, which ends a Hold breach's latch): the breach count and the
    STATUSTEXTs equal the excursions outside (maximal runs of positions outside while
    flying), whatever the action did to the mode."""
    rng = random.Random(seed)
    r = rng.uniform(3.0, 10.0)
    fence = fence_of([fence_item(0, INC_CIRCLE, 0.0, 0.0, r)]) if rng.random() < 0.5 else fence_of(
        polygon_items(INC_POLY, regular_polygon((0.0, 0.0), r, rng.randint(3, 8), rng.random()))
    )
    p = AutopilotParams(fence_action=action)
    body = landed_state((0.0, 0.0, 0.0))._replace(landed=False)
    ap = initial_autopilot(body)._replace(armed=True, fence=fence, mode=Mode.HOLD)
    x = y = 0.0
    runs, outside, texts = 0, False, 0
    for k in range(200):
        x += rng.gauss(0.0, 1.0)
        y += rng.gauss(0.0, 1.0)
        if rng.random() < 0.05:
            x, y = 0.0, 0.0  # back home
        pos = (x, y, 3.0)
        ap = ap._replace(target_enu_m=pos)
        before = ap
        ap = guards.step(ap, body._replace(pos_enu_m=pos), k * DT, p)
        out = geofence.breach(fence, pos, (0.0, 0.0, 0.0), 0.0, 0.0) != 0
        runs += out and not outside
        outside = out
        if events.changed(before, ap, False, False):
            texts += sum(
                e.text.startswith("Geofence")
                for e in events.transition(before, ap, False, False, False)
            )
        assert all(math.isfinite(v) for v in (*ap.ref_enu_m, *ap.target_enu_m))
    assert ap.fence_watch.breaches == runs
    assert texts == (runs if action != guards.NONE else 0)


@functools.cache
def _hovering() -> Flight:
    f = Flight()
    f.hover(2.0)
    return f


@functools.cache
def _braking_m(speed_mps: float, heading_rad: float = 0.0) -> float:
    """How far this vehicle travels after Hold at `speed_mps` along `heading_rad`, far
    from any fence: the reference the fence cannot beat (PX4: the margin to keep is
    the stopping distance). Measured along the same heading: the stop is not quite
    the same in every direction (the vehicle keeps its yaw)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    f = _hovering().copy()
    stream = _offboard_velocity(f, (speed_mps * c, speed_mps * s, 0.0))
    f.run(6.0, stream)
    x0, y0 = f.pos[0], f.pos[1]
    f.ap, _ = set_mode(f.ap, f.body, Mode.HOLD, f.t, f.p)
    far = [0.0]
    f.run(4.0, lambda fl: far.append(math.hypot(fl.pos[0] - x0, fl.pos[1] - y0)))
    return max(far)


def _outside_m(fence_pts, radius, pos) -> float:
    """Distance from a point outside a convex polygon (or circle) to it."""
    x, y = pos[0], pos[1]
    if fence_pts is None:
        return max(0.0, math.hypot(x, y) - radius)
    poly = geofence.polygon(fence_pts)
    if geofence.inside_polygon(poly, x, y):
        return 0.0
    best = math.inf
    for (ax, ay), (bx, by) in zip(fence_pts, fence_pts[1:] + fence_pts[:1], strict=True):
        dx, dy = bx - ax, by - ay
        t = max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)))
        best = min(best, math.hypot(x - ax - t * dx, y - ay - t * dy))
    return best


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.sampled_from([guards.HOLD, guards.RETURN, guards.LAND]),
    st.sampled_from([1.0, 2.5]),
    st.floats(0.0, 2 * math.pi),
    st.booleans(),
    st.floats(7.0, 10.0),
    st.integers(3, 7),
)
def test_hold_return_land_stop_within_the_braking_distance(action, speed, heading, circle, r, n):
    """Any convex fence about home and any heading, crossed in flight: after the
    breach the vehicle is never farther outside than its braking distance at the speed
    it had then (and two periods' travel: the breach is seen at the end of a period)."""
    pts = None if circle else regular_polygon((0.0, 0.0), r, n, heading / 3.0)
    items = [fence_item(0, INC_CIRCLE, 0.0, 0.0, r)] if circle else polygon_items(INC_POLY, pts)
    f = _hovering().copy(AutopilotParams(fence_action=action))
    f.ap = f.ap._replace(fence=fence_of(items))
    stream = _offboard_velocity(f, (speed * math.cos(heading), speed * math.sin(heading), 0.0))
    worst = [0.0]
    still = [0]
    at_breach = [0.0]  # the speed when the breach was seen

    def tick(fl: Flight) -> bool:
        stream(fl)
        out = _outside_m(pts, r, fl.pos)
        worst[0] = max(worst[0], out)
        v = fl.body.vel_enu_mps
        if fl.ap.fence_watch.breaches and not at_breach[0]:
            at_breach[0] = math.hypot(*v[:2])
        still[0] = still[0] + 1 if fl.ap.fence_watch.breaches and math.hypot(*v[:2]) < 0.05 else 0
        return still[0] < 100  # stopped for a second after the breach: done

    f.run(r / speed + 8.0, tick)
    assert f.ap.fence_watch.breaches == 1 and f.ap.mode is not Mode.OFFBOARD
    # at the speed it had (a small fence is met before the velocity loop has settled)
    v_breach = max(speed, at_breach[0])
    braking = _braking_m(v_breach, heading)
    assert worst[0] <= braking + v_breach * 2 * DT + 0.05, (worst[0], braking, v_breach)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from([INC_POLY, EXC_POLY, INC_CIRCLE, EXC_CIRCLE]),
            st.integers(-900_000_000, 900_000_000),
            st.integers(-1_800_000_000, 1_800_000_000),
            st.floats(1e-3, 3.4e38),
        ),
        min_size=1,
        max_size=6,
    ),
    st.tuples(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.floats(-1e3, 1e4)),
)
def test_any_accepted_fence_gives_a_finite_answer_anywhere(raw, pos):
    """Fence items at the edges of what the upload accepts (poles, the date line,
    radii up to FLT_MAX, degenerate triangles): the geometry and the rule never raise."""
    items = []
    for cmd, x, y, p1 in raw:
        n = 3 if cmd in (INC_POLY, EXC_POLY) else 1
        for _ in range(n):
            items.append(
                fence_item(len(items), cmd, 0, 0, 3 if n == 3 else p1)._replace(x=x, y=y)
            )
    fence = fence_of(items)
    assert geofence.breach(fence, pos, (0.0, 0.0, 0.0), 5.0, 5.0) in range(8)
    body = landed_state(pos)._replace(landed=False)
    ap = initial_autopilot(body)._replace(armed=True, fence=fence, mode=Mode.HOLD)
    out = guards.step(ap, body, 0.0, AutopilotParams())
    assert all(math.isfinite(v) for v in (*out.ref_enu_m, *out.target_enu_m))
