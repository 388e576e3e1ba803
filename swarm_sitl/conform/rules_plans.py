"""Rules: the mission protocol for the three plan types (mission, fence,
rally): download as QGroundControl does at connect, upload and clear (the
vehicle's own plan put back afterwards), the deprecated MISSION_REQUEST, and
MISSION_CURRENT."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from protocol.frames import Home, enu_to_geodetic
from swarm_sitl.conform import mission_client as mc
from swarm_sitl.conform.client import CheckError, Client, m
from swarm_sitl.conform.registry import Check, Context, Result, fail, na, ok, rule
from swarm_sitl.conform.rules_identity import CAP, capabilities

NAN = math.nan
REL = m.MAV_FRAME_GLOBAL_RELATIVE_ALT
CMD_FENCE_CIRCLE_INCLUSION = 5003
CMD_RALLY_POINT = 5100


def home_of(c: Client) -> Home:
    """The vehicle's home (HOME_POSITION), or its position (GLOBAL_POSITION_INT)."""
    _, home = c.request_message(m.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION")
    if home is not None:
        return Home(home.latitude * 1e-7, home.longitude * 1e-7, home.altitude * 1e-3)
    gpi = c.wait("GLOBAL_POSITION_INT", 5.0, what="HOME_POSITION or GLOBAL_POSITION_INT")
    return Home(gpi.lat * 1e-7, gpi.lon * 1e-7, gpi.alt * 1e-3)


def _at(home: Home, east_m: float, north_m: float) -> tuple[int, int]:
    lat, lon, _ = enu_to_geodetic(home, (east_m, north_m, 0.0))
    return round(lat * 1e7), round(lon * 1e7)


def test_plan(mission_type: int, home: Home) -> list[mc.Item]:
    """A small plan of the type around home: a takeoff, two waypoints and a return;
    an inclusion circle of 500 m; two rally points."""
    if mission_type == 0:
        x0, y0 = _at(home, 0.0, 0.0)
        x1, y1 = _at(home, 0.0, 10.0)
        x2, y2 = _at(home, 10.0, 10.0)
        return [
            mc.Item(REL, m.MAV_CMD_NAV_TAKEOFF, 0, 1, 0.0, 0.0, 0.0, NAN, x0, y0, 5.0),
            mc.Item(REL, m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 1.0, 0.0, NAN, x1, y1, 5.0),
            mc.Item(REL, m.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 1.0, 0.0, NAN, x2, y2, 5.0),
            mc.Item(
                m.MAV_FRAME_MISSION,
                m.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                0,
                1,
                0.0,
                0.0,
                0.0,
                0.0,
                0,
                0,
                0.0,
            ),
        ]
    if mission_type == 1:
        x, y = _at(home, 0.0, 0.0)
        return [
            mc.Item(
                m.MAV_FRAME_GLOBAL,
                CMD_FENCE_CIRCLE_INCLUSION,
                0,
                1,
                500.0,
                0.0,
                0.0,
                0.0,
                x,
                y,
                0.0,
            )
        ]
    xa, ya = _at(home, 20.0, 0.0)
    xb, yb = _at(home, -20.0, 0.0)
    return [
        mc.Item(REL, CMD_RALLY_POINT, 0, 1, 0.0, 0.0, 0.0, 0.0, xa, ya, 10.0),
        mc.Item(REL, CMD_RALLY_POINT, 0, 1, 0.0, 0.0, 0.0, 0.0, xb, yb, 10.0),
    ]


def _capable(ctx: Context, mission_type: int) -> bool | None:
    caps = capabilities(ctx)
    if caps is None or mission_type == 0:
        return None
    return bool(caps & CAP["MISSION_FENCE" if mission_type == 1 else "MISSION_RALLY"])


def _for_type(body: Callable[[Context, int], Result], mission_type: int) -> Check:
    """The rule `body` for one plan type."""

    def check(ctx: Context) -> Result:
        return body(ctx, mission_type)

    return check


def plan_download(ctx: Context, mission_type: int) -> mc.Transfer:
    """The vehicle's plan of the type; a type that did not answer a download once
    fails again at once (its timeouts are not waited for again in this run)."""
    key = f"plan-silent:{mission_type}"
    if key in ctx.facts:
        raise CheckError(f"{ctx.facts[key]} (in an earlier rule)")
    try:
        return mc.download(ctx.client, mission_type)
    except CheckError as exc:
        if "no MISSION_COUNT" in str(exc):
            ctx.facts[key] = str(exc)
        raise


def _download_rule(ctx: Context, mission_type: int) -> Result:
    name = mc.TYPE_NAMES[mission_type]
    capable = _capable(ctx, mission_type)
    try:
        t = plan_download(ctx, mission_type)
    except CheckError as exc:
        if capable is False:
            return na(f"no MISSION_{name.upper()} capability, and {exc}")
        raise
    note = "" if capable is not False else f" (yet no MISSION_{name.upper()} capability bit)"
    return ok(f"{len(t.items)} items, {t.tries} retries{note}")


for _t, _name in mc.TYPE_NAMES.items():
    rule(
        f"{_name}.download",
        f"the {_name} plan downloads: REQUEST_LIST -> COUNT, REQUEST_INT -> "
        "ITEM_INT of each, our ACK",
        "mission protocol; QGC connect (PlanManager)",
        timeout_s=40.0,
    )(_for_type(_download_rule, _t))


def _differs(sent: list[mc.Item], got: list[mc.Item]) -> str:
    if len(sent) != len(got):
        return f"{len(got)} items back for {len(sent)} sent"
    for i, (a, b) in enumerate(zip(sent, got, strict=True)):
        if not a.same(b):
            return f"item {i} came back as {tuple(b)} for {tuple(a)}"
    return ""


def _upload_rule(ctx: Context, mission_type: int) -> Result:
    c, name = ctx.client, mc.TYPE_NAMES[mission_type]
    capable = _capable(ctx, mission_type)
    try:
        original = plan_download(ctx, mission_type).items
    except CheckError as exc:
        if capable is False:
            return na(f"no MISSION_{name.upper()} capability, and {exc}")
        raise
    plan = test_plan(mission_type, home_of(c))
    restore = ""
    try:
        up = mc.upload(c, mission_type, plan)
        if up.result != m.MAV_MISSION_ACCEPTED:
            return fail(f"upload of {len(plan)} items answered MISSION_ACK {up.result}")
        back = mc.download(c, mission_type).items
        if diff := _differs(plan, back):
            return fail(diff)
        cleared = mc.clear(c, mission_type)
        count = len(mc.download(c, mission_type).items)
        if cleared != m.MAV_MISSION_ACCEPTED or count:
            return fail(f"MISSION_CLEAR_ALL answered {cleared}, {count} items left")
        seen = (
            f"{len(plan)} items up (requests {', '.join(up.requests)}) and back the same; cleared"
        )
    finally:
        restore = mc.restore(c, mission_type, original)
    return fail(seen + restore) if restore else ok(seen + f"; its {len(original)} items restored")


for _t, _name in mc.TYPE_NAMES.items():
    rule(
        f"{_name}.upload",
        f"a {_name} plan uploads (each item requested, ACK ACCEPTED), "
        "downloads the same, clears; the vehicle's own plan restored",
        "mission protocol (upload, MISSION_CLEAR_ALL); the plan types are stored apart",
        timeout_s=60.0,
    )(_for_type(_upload_rule, _t))


@rule(
    "mission.request-deprecated",
    "MISSION_REQUEST (deprecated) is answered with MISSION_ITEM_INT or MISSION_ITEM",
    "mission protocol: old clients still send it",
    timeout_s=40.0,
)
def mission_request_deprecated(ctx: Context) -> Result:
    c = ctx.client
    original = plan_download(ctx, 0).items
    restore = ""
    try:
        if not original:
            up = mc.upload(c, 0, test_plan(0, home_of(c)))
            if up.result != m.MAV_MISSION_ACCEPTED:
                return na(f"empty mission, and an upload answered {up.result}")
        c.drain()
        c.send(m.MAVLink_mission_request_list_message(*c.target, 0))
        c.wait("MISSION_COUNT", 2.0)
        c.send(m.MAVLink_mission_request_message(*c.target, 0, 0))
        got: Any = c.recv({"MISSION_ITEM_INT", "MISSION_ITEM"}, 2.0, lambda x: x.seq == 0)
        c.send(m.MAVLink_mission_ack_message(*c.target, m.MAV_MISSION_ACCEPTED, 0))
        seen = f"answered with {got.get_type()}" if got is not None else "no answer in 2 s"
    finally:
        if not original:
            restore = mc.restore(c, 0, original)
    if got is None or restore:
        return fail(seen + restore)
    return ok(seen)


@rule(
    "mission.current",
    "MISSION_CURRENT is streamed",
    "QGroundControl's current item; mission protocol (streamed and on change)",
)
def mission_current(ctx: Context) -> Result:
    msg = ctx.client.recv({"MISSION_CURRENT"}, 5.0)
    if msg is None:
        return fail("no MISSION_CURRENT in 5 s")
    total = getattr(msg, "total", None)
    return ok(f"seq {msg.seq}" + (f", total {total}" if total is not None else ""))
