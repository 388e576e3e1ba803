"""Rules that move the vehicle (only with --allow-flight): arming, takeoff and
landing, a reposition, a mission. Each starts landed and disarmed and ends
landed and disarmed whatever happened (best effort, said in the result)."""

from __future__ import annotations

import math
import time

from protocol.frames import enu_to_geodetic
from swarm_sitl.conform import mission_client as mc
from swarm_sitl.conform.client import CheckError, Client, m
from swarm_sitl.conform.registry import Context, Result, fail, ok, rule
from swarm_sitl.conform.rules_identity import result_name
from swarm_sitl.conform.rules_plans import home_of, test_plan

NAN = math.nan
ON_GROUND = m.MAV_LANDED_STATE_ON_GROUND
IN_AIR = m.MAV_LANDED_STATE_IN_AIR
TAKEOFF_M = 2.5


def landed_state(c: Client) -> int:
    return int(c.wait("EXTENDED_SYS_STATE", 5.0).landed_state)


def start_on_ground(c: Client) -> None:
    if c.armed() or landed_state(c) != ON_GROUND:
        raise CheckError("the vehicle is not landed and disarmed: not started")


def end_on_ground(c: Client) -> str:
    """Land if flying, disarm; '' when landed and disarmed, else what is not."""
    c.deadline = None if c.deadline is None else max(c.deadline, time.monotonic() + 60.0)
    try:
        if landed_state(c) != ON_GROUND:
            c.command(m.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN)
            c.wait(
                "EXTENDED_SYS_STATE", 45.0, lambda e: e.landed_state == ON_GROUND, what="landing"
            )
        if c.armed():
            c.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            c.heartbeat(lambda h: not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, 10.0)
    except CheckError as exc:
        return f"; NOT back on the ground disarmed: {exc}"
    return ""


def takeoff(c: Client) -> None:
    hb = c.heartbeat()
    r = c.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    if r != m.MAV_RESULT_ACCEPTED:
        raise CheckError(f"arm answered {result_name(r)}")
    if hb.autopilot == m.MAV_AUTOPILOT_PX4:
        params = (NAN,) * 7  # PX4 (MAVSDK): its own MIS_TAKEOFF_ALT
    else:
        home = home_of(c)
        params = (0, 0, 0, NAN, NAN, NAN, home.alt_m + TAKEOFF_M)
    r = c.command(m.MAV_CMD_NAV_TAKEOFF, *params)
    if r != m.MAV_RESULT_ACCEPTED:
        raise CheckError(f"takeoff answered {result_name(r)}")
    c.wait("GLOBAL_POSITION_INT", 30.0, lambda g: g.relative_alt > 1000, what="a climb over 1 m")


def _flight(ctx: Context, body: str) -> Result:
    c = ctx.client
    start_on_ground(c)
    seen = ""
    try:
        seen = FLIGHTS[body](c, ctx)
    except CheckError as exc:
        return fail(str(exc) + end_on_ground(c))
    back = end_on_ground(c)
    return fail(seen + back) if back else ok(seen + "; landed and disarmed")


def _arm_disarm(c: Client, ctx: Context) -> str:
    if (r := c.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)) != m.MAV_RESULT_ACCEPTED:
        raise CheckError(f"arm answered {result_name(r)}")
    c.heartbeat(lambda h: bool(h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED), 5.0)
    if (r := c.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 0)) != m.MAV_RESULT_ACCEPTED:
        raise CheckError(f"disarm answered {result_name(r)}")
    c.heartbeat(lambda h: not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, 5.0)
    return "armed and disarmed, both ACCEPTED and shown in HEARTBEAT"


def _takeoff_land(c: Client, ctx: Context) -> str:
    takeoff(c)
    c.wait("EXTENDED_SYS_STATE", 20.0, lambda e: e.landed_state == IN_AIR, what="IN_AIR")
    lpn = c.wait("LOCAL_POSITION_NED", 5.0)
    gpi = c.wait("GLOBAL_POSITION_INT", 5.0)
    if not (lpn.z < -1.0 and gpi.relative_alt > 1000):
        raise CheckError(
            f"in the air with z {lpn.z:.2f} m (NED: negative up) and relative_alt "
            f"{gpi.relative_alt} mm"
        )
    r = c.command(m.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN)
    if r != m.MAV_RESULT_ACCEPTED:
        raise CheckError(f"land answered {result_name(r)}")
    c.wait("EXTENDED_SYS_STATE", 45.0, lambda e: e.landed_state == ON_GROUND, what="landing")
    return f"took off (z {lpn.z:.2f} m, relative_alt {gpi.relative_alt} mm, IN_AIR), landed"


def _reposition(c: Client, ctx: Context) -> str:
    takeoff(c)
    c.wait("EXTENDED_SYS_STATE", 20.0, lambda e: e.landed_state == IN_AIR, what="IN_AIR")
    gpi = c.wait("GLOBAL_POSITION_INT", 5.0)
    lpn = c.wait("LOCAL_POSITION_NED", 5.0)
    home = home_of(c)
    here_e, here_n = lpn.y, lpn.x
    lat, lon, _ = enu_to_geodetic(home, (here_e, here_n + 3.0, 0.0))
    alt = max(gpi.relative_alt * 1e-3, 2.0)
    c.drain()
    c.command_int(
        m.MAV_CMD_DO_REPOSITION,
        m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        p=(-1, 1, 0, NAN),  # p2: MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, as MAVSDK sends
        x=round(lat * 1e7),
        y=round(lon * 1e7),
        z=alt,
    )
    r = c.one_ack(m.MAV_CMD_DO_REPOSITION)
    if r != m.MAV_RESULT_ACCEPTED:
        raise CheckError(f"DO_REPOSITION (COMMAND_INT) answered {result_name(r)}")
    goal = (lpn.x + 3.0, lpn.y)
    tol = ctx.limits.arrive_m
    got = c.wait(
        "LOCAL_POSITION_NED",
        30.0,
        lambda p: math.dist((p.x, p.y), goal) < tol and abs(p.vx) + abs(p.vy) < 0.2,
        what=f"arrival within {tol} m of 3 m north",
    )
    return f"DO_REPOSITION 3 m north: arrived at x {got.x:.2f}, y {got.y:.2f}"


def _mission(c: Client, ctx: Context) -> str:
    original = mc.download(c, 0).items
    restore = ""
    try:
        plan = test_plan(0, home_of(c))
        up = mc.upload(c, 0, plan)
        if up.result != m.MAV_MISSION_ACCEPTED:
            raise CheckError(f"mission upload answered {up.result}")
        if (r := c.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)) != m.MAV_RESULT_ACCEPTED:
            raise CheckError(f"arm answered {result_name(r)}")
        if (r := c.command(m.MAV_CMD_MISSION_START, 0, len(plan) - 1)) != m.MAV_RESULT_ACCEPTED:
            raise CheckError(f"MISSION_START answered {result_name(r)}")
        reached: list[int] = []
        end = time.monotonic() + 120.0
        while time.monotonic() < end and len(reached) < len(plan) - 1:
            msg = c.recv({"MISSION_ITEM_REACHED"}, 1.0)
            if msg is not None and msg.seq not in reached:
                reached.append(int(msg.seq))
        if reached[: len(plan) - 1] != list(range(len(plan) - 1)):
            raise CheckError(f"MISSION_ITEM_REACHED {reached} for items 0..{len(plan) - 2}")
        c.wait(
            "EXTENDED_SYS_STATE",
            90.0,
            lambda e: e.landed_state == ON_GROUND,
            what="the landing at the mission's end (return)",
        )
        seen = f"{len(plan)} items flown, reached {reached}, landed"
    finally:
        restore = mc.restore(c, 0, original)
    if restore:
        raise CheckError(seen + restore)
    return seen + "; the vehicle's mission restored"


FLIGHTS = {
    "arm": _arm_disarm,
    "takeoff": _takeoff_land,
    "reposition": _reposition,
    "mission": _mission,
}

rule(
    "flight.arm-disarm",
    "arm and disarm: ACCEPTED, shown in HEARTBEAT",
    "COMPONENT_ARM_DISARM (MAVSDK, QGC)",
    timeout_s=30.0,
    moves=True,
)(lambda ctx: _flight(ctx, "arm"))
rule(
    "flight.takeoff-land",
    "takeoff: IN_AIR, up is z < 0 and relative_alt > 0; land: ON_GROUND",
    "NAV_TAKEOFF (PX4: NaN params), NAV_LAND; NED signs",
    timeout_s=120.0,
    moves=True,
)(lambda ctx: _flight(ctx, "takeoff"))
rule(
    "flight.reposition",
    "DO_REPOSITION as COMMAND_INT (GLOBAL_RELATIVE_ALT_INT) 3 m north: arrives",
    "COMMAND_INT for positions; MAVSDK goto_location, QGC 'go to location'",
    timeout_s=120.0,
    moves=True,
)(lambda ctx: _flight(ctx, "reposition"))
rule(
    "flight.mission",
    "an uploaded mission flies: MISSION_ITEM_REACHED of each item, lands",
    "mission protocol (MISSION_START, MISSION_ITEM_REACHED); QGC Plan view",
    timeout_s=240.0,
    moves=True,
)(lambda ctx: _flight(ctx, "mission"))
