"""Issue 17's acceptance with MAVSDK-Python 4 (native binding, no server) on one real
vehicle process (module-scoped): a 10-item mission uploaded and downloaded equal, flown
with every item reached in order, paused and resumed, cleared; a fence polygon and the
breach action when a goto crosses it; `set_current_speed`; manual control in Position
mode moving the vehicle in the stick's direction and holding when centred, and its loss;
Return to the nearest rally point.

What the vehicle did is read independently of MAVSDK by a `Listener` (pymavlink's parser
on a raw socket) on its ground-station link: every MISSION_ITEM_REACHED and STATUSTEXT,
LOCAL_POSITION_NED. Times are wall-clock bounds for a shared, slow machine; what is
checked is what the vehicle reports. The tests run in file order, each first bringing
the vehicle to the state it needs (landed and disarmed between them).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, System
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.geofence import GeofenceAsync
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
from mavsdk.plugins.action import ActionError
from mavsdk.plugins.geofence import FenceType, GeofenceData, Point, Polygon
from mavsdk.plugins.mission import MissionItem, MissionPlan
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from sitl import CLI, Listener, child_process
from test_clients_mavsdk import _until

from protocol import frames
from protocol.mavlink import mavlink2
from protocol.ports import PortPlan, free_port_offset

m = mavlink2
HOME = frames.Home()
STARTUP_S = 90.0
STEP_S = 60.0
ALT_M = 3.0


@dataclass
class Rig:
    plan: PortPlan
    listener: Listener
    proc: Any
    log: Path


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory):
    offset = free_port_offset(1)
    plan = PortPlan(offset)
    listener = Listener(plan.gcs_port, 1, keep=("STATUSTEXT", "MISSION_ITEM_REACHED"))
    log = tmp_path_factory.mktemp("mavsdk-plans") / "vehicle.log"
    try:
        with child_process([*CLI, "vehicle", "--id", "1", f"--port-offset={offset}"], log) as proc:
            yield Rig(plan, listener, proc, log)
            assert proc.poll() is None, log.read_text()[-2000:]
    finally:
        listener.close()


def _ll(east: float, north: float) -> tuple[float, float]:
    lat, lon, _ = frames.enu_to_geodetic(HOME, (east, north, 0.0))
    return lat, lon


def _enu(pos: Any) -> tuple[float, float, float]:
    return frames.geodetic_to_enu(HOME, pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m)


async def _pos(system: System) -> tuple[float, float, float]:
    """The vehicle's position now, ENU about HOME (a new subscription may start empty)."""
    tel = TelemetryAsync(system)
    pos = await _until(tel.position, lambda p: math.isfinite(p.latitude_deg), 10.0, "position")
    return _enu(pos)


@contextlib.asynccontextmanager
async def _system(rig: Rig) -> AsyncIterator[System]:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(rig.plan.mavsdk_url(1))
        system = await sdk.first_autopilot(timeout_s=STARTUP_S)
        assert system is not None
        yield system


def _run(rig: Rig, phase: Callable[[System], Awaitable[None]], timeout_s: float = 400.0) -> None:
    async def main() -> None:
        async with _system(rig) as system:
            await phase(system)

    asyncio.run(asyncio.wait_for(main(), timeout=timeout_s))
    assert rig.proc.poll() is None, rig.log.read_text()[-2000:]


async def _take_off(system: System) -> None:
    tel, action = TelemetryAsync(system), ActionAsync(system)
    await _until(tel.health_all_ok, bool, 30.0, "health_all_ok")
    await _until(tel.landed_state, lambda s: s.name == "ON_GROUND", STEP_S, "on the ground")
    await action.set_takeoff_altitude(ALT_M)
    await action.arm()
    await action.takeoff()
    await _until(tel.flight_mode, lambda f: f == FlightMode.HOLD, STEP_S, "Hold after takeoff")
    await _until(
        tel.position, lambda p: abs(p.relative_altitude_m - ALT_M) < 0.15, STEP_S, "hover"
    )


async def _land(system: System) -> None:
    tel, action = TelemetryAsync(system), ActionAsync(system)
    await action.land()
    await _until(tel.armed, lambda a: not a, STEP_S, "landed and disarmed")


async def _goto(system: System, east: float, north: float) -> None:
    lat, lon = _ll(east, north)
    await ActionAsync(system).goto_location(lat, lon, HOME.alt_m + ALT_M, math.nan)


async def _settled(system: System, what: str, timeout_s: float = STEP_S) -> tuple[float, ...]:
    """Where the vehicle stopped: slower than 5 cm/s for a whole second (a braking
    vehicle is still for an instant at the far end of its overshoot)."""
    tel = TelemetryAsync(system)
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    still_since = None
    while loop.time() < deadline:
        v = await tel.velocity_ned()
        if math.sqrt(v.north_m_s**2 + v.east_m_s**2 + v.down_m_s**2) < 0.05:
            still_since = loop.time() if still_since is None else still_since
            if loop.time() - still_since >= 1.0:
                return await _pos(system)
        else:
            still_since = None
        await asyncio.sleep(0.1)
    raise AssertionError(f"MAVSDK: {what}: not still within {timeout_s} s")


# --------------------------------------------------------------- mission

MISSION_EN = [(3, 0), (6, 0), (6, 3), (6, 6), (3, 6), (0, 6), (-3, 6), (-3, 3), (-3, 0), (0, 2)]


def _mission_items() -> list[MissionItem]:
    out = []
    for k, (e, n) in enumerate(MISSION_EN):
        lat, lon = _ll(e, n)
        stop = k == 4
        out.append(
            MissionItem(
                latitude_deg=lat,
                longitude_deg=lon,
                relative_altitude_m=ALT_M,
                speed_m_s=2.0,
                is_fly_through=not stop,
                loiter_time_s=1.0 if stop else math.nan,
                acceptance_radius_m=0.5,
            )
        )
    return out


def _same_item(a: MissionItem, b: MissionItem) -> bool:
    def eq(x: float, y: float, tol: float) -> bool:
        return (math.isnan(x) and math.isnan(y)) or abs(x - y) <= tol

    return (
        eq(a.latitude_deg, b.latitude_deg, 1e-7)
        and eq(a.longitude_deg, b.longitude_deg, 1e-7)
        and eq(a.relative_altitude_m, b.relative_altitude_m, 1e-3)
        and eq(a.speed_m_s, b.speed_m_s, 1e-3)
        and a.is_fly_through == b.is_fly_through
        and eq(a.acceptance_radius_m, b.acceptance_radius_m, 1e-3)
        and a.vehicle_action == b.vehicle_action
        and a.camera_action == b.camera_action
    )


def test_mission_uploaded_downloaded_flown_in_order_paused_resumed_and_cleared(rig: Rig):
    listener = rig.listener

    async def phase(system: System) -> None:
        tel, action, mission = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
        await _until(tel.health_all_ok, bool, 30.0, "health_all_ok")
        items = _mission_items()
        await mission.set_return_to_launch_after_mission(True)
        await mission.upload_mission(MissionPlan(items))
        down = (await mission.download_mission()).mission_items
        assert len(down) == 10 and all(_same_item(a, b) for a, b in zip(items, down, strict=True))
        raw_total = listener.wait("MISSION_CURRENT", lambda c: c.total < 0xFFFF, 10.0).total
        assert raw_total >= 11  # MAVSDK adds its speed items and the final Return
        reached_before = len(listener.kept["MISSION_ITEM_REACHED"])

        await action.arm()
        await mission.start_mission()
        await _until(tel.flight_mode, lambda f: f == FlightMode.MISSION, 10.0, "Mission")
        progress = await _until(mission.mission_progress, lambda p: p.current >= 4, STEP_S, "item 4")
        await mission.pause_mission()
        await _until(tel.flight_mode, lambda f: f == FlightMode.HOLD, 10.0, "paused in Hold")
        here = await _settled(system, "paused")
        await asyncio.sleep(2.0)
        assert math.dist(here, await _pos(system)) < 0.15  # it holds
        assert (await mission.mission_progress()).current == progress.current  # not advancing
        paused = listener.wait(
            "MISSION_CURRENT", lambda c: c.mission_state == m.MISSION_STATE_PAUSED, 5.0
        )
        await mission.start_mission()  # resumes at the current item
        await _until(mission.is_mission_finished, bool, 2 * STEP_S, "the end of the mission")
        await _until(tel.armed, lambda a: not a, 2 * STEP_S, "returned, landed and disarmed")
        reached = [r.seq for r in listener.kept["MISSION_ITEM_REACHED"][reached_before:]]
        assert reached == list(range(raw_total)), reached  # every item, in order, once
        assert paused.seq >= progress.current
        landed = await _pos(system)
        assert math.hypot(*landed[:2]) < 0.3  # home

        await mission.clear_mission()
        assert (await mission.download_mission()).mission_items == []
        listener.wait("MISSION_CURRENT", lambda c: c.mission_state == m.MISSION_STATE_NO_MISSION, 5.0)

    _run(rig, phase)


# --------------------------------------------------------------- fence


def _points(corners: list[tuple[float, float]]) -> list[Point]:
    return [Point(*_ll(e, n)) for e, n in corners]


def test_fence_polygon_breach_action_when_a_goto_crosses_it(rig: Rig):
    listener = rig.listener

    async def phase(system: System) -> None:
        fence, tel = GeofenceAsync(system), TelemetryAsync(system)
        inclusion = Polygon(_points([(-10, -10), (10, -10), (10, 10), (-10, 10)]), FenceType.INCLUSION)
        strip = Polygon(_points([(3, -4), (4, -4), (4, 4), (3, 4)]), FenceType.EXCLUSION)
        await fence.upload_geofence(GeofenceData([inclusion, strip], []))
        down = await fence.download_geofence()
        assert [p.fence_type for p in down.polygons] == [FenceType.INCLUSION, FenceType.EXCLUSION]
        await _take_off(system)
        with pytest.raises(ActionError):
            await _goto(system, 15.0, 0.0)  # outside the inclusion: denied
        texts_before = len(listener.kept["STATUSTEXT"])
        await _goto(system, 7.0, 0.0)  # inside it, but across the exclusion strip
        here = await _settled(system, "stopped by the breach")
        assert 2.9 < here[0] < 4.0, here  # in the strip, within braking distance of its edge
        assert await tel.flight_mode() == FlightMode.HOLD
        texts = [t.text for t in listener.kept["STATUSTEXT"][texts_before:]]
        assert texts.count("Geofence breached (fence): Hold") == 1, texts
        ss = listener.latest["SYS_STATUS"]
        assert not ss.onboard_control_sensors_health & m.MAV_SYS_STATUS_GEOFENCE
        await _goto(system, 0.0, 0.0)  # the operator flies it back out
        await _settled(system, "back at home")
        await _land(system)
        await fence.clear_geofence()
        assert (await fence.download_geofence()).polygons == []

    _run(rig, phase)


# --------------------------------------------------------------- speed


def test_set_current_speed_is_the_speed_flown(rig: Rig):
    async def phase(system: System) -> None:
        tel, action = TelemetryAsync(system), ActionAsync(system)
        await _take_off(system)
        for speed, east in ((1.0, 8.0), (3.0, 0.0)):
            await action.set_current_speed(speed)
            await _goto(system, east, 0.0)
            fastest = 0.0
            loop = asyncio.get_running_loop()
            end = loop.time() + 20.0
            while loop.time() < end:
                v = await tel.velocity_ned()
                fastest = max(fastest, math.hypot(v.north_m_s, v.east_m_s))
                p = await _pos(system)
                if abs(p[0] - east) < 0.05 and fastest > 0.5:
                    break
                await asyncio.sleep(0.05)
            assert speed * 0.85 < fastest < speed * 1.2, (speed, fastest)
        with pytest.raises(ActionError):
            await action.set_current_speed(100.0)  # over MPC_XY_VEL_MAX
        await _land(system)

    _run(rig, phase)


# --------------------------------------------------------------- manual control


def test_manual_control_in_position_mode_moves_holds_and_returns_when_lost(rig: Rig):
    async def phase(system: System) -> None:
        tel, manual, param = TelemetryAsync(system), ManualControlAsync(system), ParamAsync(system)
        await param.set_param_float("COM_RC_LOSS_T", 2.0)  # a shared machine's pauses are no loss
        await _take_off(system)
        sticks = [0.0, 0.0, 0.5, 0.0]
        sending = [True]

        async def sender() -> None:
            while sending[0]:
                await manual.set_manual_control_input(*sticks)
                await asyncio.sleep(0.05)

        task = asyncio.create_task(sender())
        try:
            await asyncio.sleep(0.5)
            await manual.start_position_control()
            await _until(tel.flight_mode, lambda f: f == FlightMode.POSCTL, 10.0, "Position")
            heading = math.radians((await tel.heading()).heading_deg)  # NED, from north
            for x, y, along in ((0.7, 0.0, (math.cos(heading), math.sin(heading))),
                                (0.0, 0.7, (-math.sin(heading), math.cos(heading)))):  # fmt: skip
                start = await _pos(system)
                sticks[:2] = [x, y]
                await asyncio.sleep(2.5)
                sticks[:2] = [0.0, 0.0]
                held = await _settled(system, "held with centred sticks")
                dn, de = held[1] - start[1], held[0] - start[0]  # north, east
                moved = dn * along[0] + de * along[1]
                across = abs(-dn * along[1] + de * along[0])
                assert moved > 2.0 and across < 0.25 * moved, (x, y, dn, de)
                await asyncio.sleep(2.0)
                assert math.dist(held, await _pos(system)) < 0.1  # it holds
        finally:
            sending[0] = False
            await task
        # the sticks stop: after COM_RC_LOSS_T, NAV_RCL_ACT (PX4's default: Return)
        await _until(tel.flight_mode, lambda f: f == FlightMode.RETURN_TO_LAUNCH, 10.0, "Return")
        await _until(tel.armed, lambda a: not a, 2 * STEP_S, "returned and landed")
        assert math.hypot(*(await _pos(system))[:2]) < 0.3
        await param.set_param_float("COM_RC_LOSS_T", 0.5)

    _run(rig, phase)


# --------------------------------------------------------------- rally


def test_return_lands_at_the_nearest_rally_point(rig: Rig):
    async def phase(system: System) -> None:
        tel, action, raw = TelemetryAsync(system), ActionAsync(system), MissionRawAsync(system)
        rally_en = [(8.0, 6.0), (-20.0, 0.0)]
        items = []
        for seq, (e, n) in enumerate(rally_en):
            lat, lon = _ll(e, n)
            items.append(
                RawItem(seq, 6, 5100, 0, 1, 0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 2.0, 2)
            )
        await raw.upload_rally_points(items)
        await _take_off(system)
        await _goto(system, 6.0, 4.0)  # nearer the first rally point than home
        await _settled(system, "at the goto")
        await action.return_to_launch()
        await _until(tel.flight_mode, lambda f: f == FlightMode.RETURN_TO_LAUNCH, 10.0, "Return")
        await _until(tel.armed, lambda a: not a, 2 * STEP_S, "returned and landed")
        landed = await _pos(system)
        assert math.dist(landed[:2], rally_en[0]) < 0.3, landed

    _run(rig, phase)
